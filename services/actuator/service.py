"""actuator: SurgeRef/HeadRef -> left/right thrust commands (eq. 13-14), sent to the
thrusters; neutral thrust when commands go stale and on shutdown."""

from __future__ import annotations

from dataclasses import dataclass

from ...schemas import messages as m
from ..runtime import Service
from .core import NEUTRAL, ActuatorParams, actuate


class ThrusterDriver:
    """Where thrust commands go. In simulation the plant listens to the control/thrust
    messages the actuator publishes anyway, so the driver has nothing more to do; a serial
    thruster controller implements `send` (and `close`, which must leave it neutral)."""

    def send(self, left: int, right: int) -> None:
        pass

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class ActuatorServiceParams:
    driver: str = "sim"
    refresh_hz: float = 20.0  # commands are re-sent at this rate (the thruster box has its own timeout)
    actuator: ActuatorParams = ActuatorParams()

    def __post_init__(self):
        if self.driver != "sim":
            raise ValueError(f"driver must be 'sim' (the only one so far), not {self.driver!r}")
        if not (1.0 <= self.refresh_hz <= 200.0):
            raise ValueError("refresh_hz must be in [1, 200]")


class Actuator(Service):
    name = "actuator"
    Params = ActuatorServiceParams
    subscribes = ("control/guidance",)
    publishes = ("control/thrust",)

    def __init__(self, params: ActuatorServiceParams, bus):
        super().__init__(params, bus)
        self.period_s = 1.0 / params.refresh_hz
        self.driver = ThrusterDriver()
        self.command: m.GuidanceCommand | None = None
        self.command_at: float | None = None
        self.neutral_events = 0
        self._was_neutral_for = ""

    def on_message(self, suffix, msg, now):
        self.command = msg
        self.command_at = now
        self.iterate(now)  # act on a fresh command at once

    def iterate(self, now):
        c = self.command
        left, right, reason = actuate(now, self.command_at, c.surge_ref if c else 0, c.head_ref if c else 0,
                                      self.params.actuator)
        if reason and reason != self._was_neutral_for:
            self.neutral_events += 1
        self._was_neutral_for = reason
        self._send(now, left, right, reason, c.ping_number if c else -1)

    def _send(self, now, left, right, reason, ping_number):
        self.driver.send(left, right)
        self.bus.publish("control/thrust", m.ThrustCommand(stamp_s=max(0.0, now), left=left, right=right,
                                                           neutral_reason=reason, ping_number=ping_number))

    def shutdown(self, now):
        self._send(now or 0.0, NEUTRAL, NEUTRAL, "shutdown", -1)
        self.driver.close()

    def detail(self):
        return {"neutral_events": self.neutral_events}
