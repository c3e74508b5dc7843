"""actuator: SurgeRef/HeadRef -> left/right thrust commands (eq. 13-14), sent to the
thrusters through a driver; neutral thrust when commands go stale, when the driver cannot
deliver, on any failure and on shutdown.

Drivers: "sim" (the plant listens to control/thrust), "maestro" (a Pololu Maestro driving
the ESCs' PWM, services/actuator/maestro.py), "mavlink" (an ArduPilot flight controller
in Guided mode, services/actuator/mavlink.py, which is then also the GPS and heading).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from ...schemas import messages as m
from ..shell.runtime import Service
from .core import NEUTRAL, ActuatorParams, actuate
from .drivers import SimDriver, ThrusterDriver
from .maestro import MaestroDriver, MaestroParams
from .mavlink import MavlinkDriver, MavlinkParams

log = logging.getLogger("sonarnav")
DRIVERS = ("sim", "maestro", "mavlink")


@dataclass(frozen=True)
class ActuatorServiceParams:
    driver: str = "sim"  # "sim", "maestro" or "mavlink"
    refresh_hz: float = 20.0  # commands are re-sent at this rate (the thruster box has its own timeout)
    actuator: ActuatorParams = ActuatorParams()
    maestro: MaestroParams = MaestroParams()
    mavlink: MavlinkParams = MavlinkParams()

    def __post_init__(self):
        if self.driver not in DRIVERS:
            raise ValueError(f"driver must be one of {', '.join(DRIVERS)}, not {self.driver!r}")
        if not (1.0 <= self.refresh_hz <= 200.0):
            raise ValueError("refresh_hz must be in [1, 200]")


def make_driver(params: ActuatorServiceParams, wake=lambda: None) -> ThrusterDriver:
    if params.driver == "maestro":
        return MaestroDriver(params.maestro, wake)
    if params.driver == "mavlink":
        return MavlinkDriver(params.mavlink, wake)
    return SimDriver()


class Actuator(Service):
    name = "actuator"
    Params = ActuatorServiceParams
    subscribes = ("control/guidance",)
    publishes = ("control/thrust", "sensors/gps/fix", "sensors/ahrs/heading")

    @classmethod
    def publishes_for(cls, params):
        if params.driver == "mavlink" and params.mavlink.telemetry:
            return cls.publishes  # the flight controller is the GPS and the heading sensor too
        return ("control/thrust",)

    def __init__(self, params: ActuatorServiceParams, bus):
        super().__init__(params, bus)
        self.period_s = 1.0 / params.refresh_hz
        self.driver = make_driver(params, wake=lambda: self.wake())
        self.command: m.GuidanceCommand | None = None
        self.command_at: float | None = None
        self.neutral_events = 0
        self.driver_errors = 0
        self._was_neutral_for = ""

    def on_message(self, suffix, msg, now):
        self.command = msg
        self.command_at = now
        self.iterate(now)  # act on a fresh command at once

    def poll(self, now):
        try:
            self.driver.poll(now)
            for suffix, reading in self.driver.readings():
                self.bus.publish(suffix, reading)
        except Exception as exc:
            self._driver_failed(exc)

    def iterate(self, now):
        c = self.command
        left, right, reason = actuate(now, self.command_at, c.surge_ref if c else 0, c.head_ref if c else 0,
                                      self.params.actuator)
        not_ready = self.driver.not_ready
        if not_ready:
            left, right, reason = NEUTRAL, NEUTRAL, f"driver_{not_ready}"
        if reason and reason != self._was_neutral_for:
            self.neutral_events += 1
        self._was_neutral_for = reason
        self._send(now, left, right, reason, c.ping_number if c else -1)

    def _driver_failed(self, exc: Exception) -> None:
        self.driver_errors += 1
        if self.driver_errors <= 5 or self.driver_errors % 100 == 0:
            log.warning("actuator: the %s driver failed (%d so far): %s", self.params.driver, self.driver_errors, exc)

    def _send(self, now, left, right, reason, ping_number):
        delivered = False
        try:
            delivered = self.driver.send(left, right, now)
        except Exception as exc:  # whatever the driver did, neutral is what it must be told next
            self._driver_failed(exc)
            try:
                self.driver.send(NEUTRAL, NEUTRAL, now)
            except Exception:
                pass
        if not delivered and not reason:
            left, right, reason = NEUTRAL, NEUTRAL, "driver_failed"
        self.bus.publish("control/thrust", m.ThrustCommand(stamp_s=max(0.0, now), left=left, right=right,
                                                           neutral_reason=reason, ping_number=ping_number))

    def shutdown(self, now):
        self._send(now or 0.0, NEUTRAL, NEUTRAL, "shutdown", -1)
        self.driver.close()

    def detail(self):
        d = {"neutral_events": self.neutral_events, "driver_errors": self.driver_errors}
        d.update(self.driver.detail())
        return d
