"""What the tests share: buses for a shell fed directly, one example of every message, the
real recordings beside the repository, free ports, two network namespaces on one link, and
vessels crossing from our port."""

import math
import os
import shutil
import socket
import subprocess
import uuid
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.services.shell.runtime import Bus
from sonarnav.tools.running import scenario


# --- buses: a shell's publications, kept or dropped -----------------------------------------

class RecordingBus(Bus):
    def __init__(self):
        self.published = 0
        self.sent: list[tuple[str, object]] = []

    def publish(self, suffix, msg):
        self.sent.append((suffix, msg))
        self.published += 1


class NoBus:
    """A bus that drops what is published (a shell tested for what it does, not what it sends)."""

    published = 0

    def publish(self, suffix, msg):
        pass


# --- messages: one valid example of every bus message (tests and golden fixtures) -----------

def samples() -> dict[str, object]:
    ping = np.arange(120 * 500, dtype=np.uint32).reshape(120, 500).astype(np.uint8)
    return {
        "SonarPing": m.SonarPing(stamp_s=12.5, ping_number=125, intensities=ping,
                                 beam_angles_rad=np.linspace(-1.0385, 1.0385, 120).astype("<f4"),
                                 range_resolution_m=0.06, sound_speed_m_s=1500.0),
        "Heading": m.Heading(stamp_s=1.0, heading_rad=0.25),
        "GpsFix": m.GpsFix(stamp_s=1.0, latitude_deg=7.2, longitude_deg=100.6),
        "AisReport": m.AisReport(stamp_s=3.0, mmsi=235000123, latitude_deg=7.2001, longitude_deg=100.6003,
                                 speed_m_s=1.0, course_rad=-1.5708, length_m=2.0, beam_m=2.0),
        "Obstacles": m.Obstacles(stamp_s=2.0, ping_number=20, obstacles=[m.Obstacle(
            shape="circle", center_m=(0.1, 9.9), semi_axes_m=(0.5, 0.5), protection_semi_axes_m=(3.5, 3.5))]),
        "Tracks": m.Tracks(stamp_s=2.1, ping_number=21, tracks=[m.Track(
            id=4, x_m=0.0, y_m=12.0, vx_m_s=0.0, vy_m_s=-0.11, covariance=np.diag([0.01, 0.01, 0.001, 0.001]),
            semi_axes_m=(0.5, 0.5), protection_semi_axes_m=(2.5, 2.5), hits=30, moving=True, last_seen_s=2.1)]),
        "PoseEstimate": m.PoseEstimate(stamp_s=3.0, x_m=1.0, y_m=2.0, heading_rad=0.1, source="gps"),
        "Path": m.Path(stamp_s=4.0, ping_number=40, plan_id=3, path_found=True,
                       sonar_path_px=np.array([[499, 433], [498, 433]], dtype="<i4"),
                       waypoints_world_m=np.array([[0.0, 1.3], [0.0, 2.6]])),
        "GuidanceCommand": m.GuidanceCommand(stamp_s=5.0, surge_ref=22, head_ref=-30, state="tracking"),
        "ThrustCommand": m.ThrustCommand(stamp_s=6.0, left=150, right=190),
        "Mission": m.Mission(mission_id="m1", start_m=(0.0, 0.0), goal_m=(0.0, 20.0)),
        "CompressedFan": m.CompressedFan(stamp_s=2.5, ping_number=25, jpeg=b"\xff\xd8\xff\xe0fake"),
        "MissionCommand": m.MissionCommand(command_id="c7", command="goal", goal_m=(3.0, 25.0)),
        "MissionAck": m.MissionAck(stamp_s=6.5, command_id="c7", accepted=True, mission_id="m1#1"),
        "Status": m.Status(service="planner", stamp_s=7.0, state="running", received={"nav/pose": 3}),
        "SimClock": m.SimClock(stamp_s=8.0),
        "Truth": m.Truth(stamp_s=9.0, x_m=0.0, y_m=1.0, heading_rad=0.0, surge_m_s=0.2, yaw_rate_rad_s=0.0,
                         vehicle_radius_m=0.5, obstacles=[m.TruthObstacle(x_m=0.0, y_m=10.0, radius_m=0.5)]),
        "SimControl": m.SimControl(command="start"),
    }


# --- the real sonar recordings in ../shared/data (beside the repository; a user's fresh clone
# has none): tests that read them skip, saying so, where they are absent ----------------------

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def real(*parts: str) -> Path:
    path = DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is absent: the real recordings live beside the repository, in shared/data")
    return path


# --- ports ---------------------------------------------------------------------------------

def udp_port() -> int:
    """A UDP port free on loopback now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- two network namespaces joined by a veth pair, for tests of two machines on one link (the
# boat and the shore, the shore and a laptop). Needs root and iproute2; skips, saying why,
# where the machine forbids them --------------------------------------------------------------

def sh(*args, check=True):
    return subprocess.run(args, capture_output=True, text=True, check=check)


@contextmanager
def linked(prefix: str, ip_a: str, ip_b: str):
    """(namespace a, namespace b, a's device, b's device), each end up with its address /24."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2 (ip)")
    tag = uuid.uuid4().hex[:6]
    a, b = f"{prefix}a{tag}", f"{prefix}b{tag}"
    dev_a, dev_b = f"{prefix}va{tag}", f"{prefix}vb{tag}"
    probe = sh("ip", "netns", "add", a, check=False)
    if probe.returncode != 0:
        pytest.skip(f"this machine forbids network namespaces: {probe.stderr.strip()}")
    try:
        sh("ip", "netns", "add", b)
        sh("ip", "link", "add", dev_a, "type", "veth", "peer", "name", dev_b)
        for ns, dev, ip in ((a, dev_a, ip_a), (b, dev_b, ip_b)):
            sh("ip", "link", "set", dev, "netns", ns)
            sh("ip", "-n", ns, "addr", "add", f"{ip}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        yield a, b, dev_a, dev_b
    finally:
        sh("ip", "netns", "del", a, check=False)
        sh("ip", "netns", "del", b, check=False)


# --- encounters: a vessel crossing from our port (COLREGs rule 17) --------------------------

def crossing_from_port(speed_m_s, course_deg, ais, crossing_y_m=16.0, own_m_s=0.5):
    """colregs-stand-on with the vessel at `speed_m_s` on `course_deg` (east is 90), placed to
    be where we cross its track when we do (our 0.5 m/s at surge 50, after 4 s of getting
    under way): a collision course."""
    v = speed_m_s * np.array([math.sin(math.radians(course_deg)), math.cos(math.radians(course_deg))])
    x, y = np.array([0.0, crossing_y_m]) - v * (crossing_y_m / own_m_s + 4.0)
    text = scenario.builtin_text("colregs-stand-on")
    text = text.replace("x_m = -13.0\ny_m = 16.0\n", f"x_m = {x:.3f}\ny_m = {y:.3f}\n")
    text = text.replace("vx_m_s = 0.55\n", f"vx_m_s = {v[0]:.4f}\nvy_m_s = {v[1]:.4f}\n"
                        + ("ais_mmsi = 235000123\n" if ais else ""))
    return text


def assert_stood_on(r):
    """The targets of standing on: arrived, no collision, the path at most 1.5 straight
    lines, and no turn to port for the vessel on our port side."""
    assert r["reached_goal"] and not r["collided"], r["ended"]
    (enc,) = r["encounters"]
    assert enc["situation"] == "crossing_stand_on"
    assert r["path_over_straight"] <= 1.5, r["path_over_straight"]
    assert enc["turned_to_port_deg"] <= 5.0 and enc["penalties"] == [], enc
    assert enc["cpa_id_m"] > 1.0, enc
