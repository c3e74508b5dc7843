"""Every Zenoh key expression of the system, in one table.

Keys carry the vehicle's name, ``sonarnav/<vehicle>/<topic>``, so one shore station can
watch a fleet, two boats never hear each other's commands, and access-control rules can be
written per vehicle.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from . import messages as m

PREFIX = "sonarnav"
VEHICLE_NAME = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


@dataclass(frozen=True)
class Topic:
    suffix: str
    message: type
    reliable: bool = True  # CongestionControl.BLOCK; False: drop under congestion (bulky, latest-only data)
    doc: str = ""


TOPICS: dict[str, Topic] = {
    t.suffix: t
    for t in (
        Topic("sensors/sonar/ping", m.SonarPing, reliable=False, doc="sonar pings"),
        Topic("sensors/ahrs/heading", m.Heading, doc="AHRS heading"),
        Topic("sensors/gps/fix", m.GpsFix, doc="GPS fixes"),
        Topic("sensors/ais/report", m.AisReport, doc="other vessels' AIS position reports"),
        Topic("telemetry/sonar/fan", m.CompressedFan, reliable=False, doc="JPEG fan images for the shore"),
        Topic("perception/obstacles", m.Obstacles, doc="segmented obstacles per ping"),
        Topic("perception/tracks", m.Tracks, doc="obstacles tracked in the world frame, with velocities"),
        Topic("nav/pose", m.PoseEstimate, doc="pose estimate"),
        Topic("planning/path", m.Path, doc="A* path and world waypoints"),
        Topic("control/guidance", m.GuidanceCommand, doc="SurgeRef/HeadRef"),
        Topic("control/thrust", m.ThrustCommand, doc="thruster commands 0-255"),
        Topic("mission/current", m.Mission, doc="the mission being run"),
        Topic("mission/command", m.MissionCommand, doc="goal / stop / resume, from the shore"),
        Topic("mission/ack", m.MissionAck, doc="the answer to each mission command"),
        Topic("sim/clock", m.SimClock, doc="simulated time (simulation only)"),
        Topic("sim/truth", m.Truth, doc="ground truth (simulation only; no control service reads it)"),
        Topic("sim/control", m.SimControl, doc="simulation start"),
    )
}
STATUS = "status"  # sonarnav/<vehicle>/status/<service>
ALIVE = "alive"  # liveliness tokens: sonarnav/<vehicle>/alive/<service>


def check_vehicle(vehicle: str) -> str:
    if not VEHICLE_NAME.match(vehicle):
        raise ValueError(f"vehicle name {vehicle!r} must be 1-64 letters, digits, '-' or '_'")
    return vehicle


def key(vehicle: str, suffix: str) -> str:
    if suffix not in TOPICS:
        raise KeyError(f"unknown topic {suffix!r}; known: {', '.join(TOPICS)}")
    return f"{PREFIX}/{check_vehicle(vehicle)}/{suffix}"


def status_key(vehicle: str, service: str) -> str:
    return f"{PREFIX}/{check_vehicle(vehicle)}/{STATUS}/{service}"


def alive_key(vehicle: str, service: str) -> str:
    return f"{PREFIX}/{check_vehicle(vehicle)}/{ALIVE}/{service}"


def suffix_of(vehicle: str, full_key: str) -> str | None:
    """The topic suffix of a full key of this vehicle, or None."""
    head = f"{PREFIX}/{vehicle}/"
    if full_key.startswith(head) and full_key[len(head):] in TOPICS:
        return full_key[len(head):]
    return None
