"""Where the actuator's thrust commands go: the driver interface, and the simulator's.

A driver is told the left/right commands (0-255) at the actuator's refresh rate. It must
leave the thrusters neutral when it starts, when it stops, when its link is lost and when
anything fails, and reopen a lost link by itself (with backoff). `send` answers whether
the command reached the thrusters; `not_ready` says why not. A driver that is also the
vehicle's position and heading source (a flight controller) hands its readings to the
actuator through `readings()`.
"""

from __future__ import annotations

from typing import Any


class ThrusterDriver:
    publishes: tuple[str, ...] = ()  # the readings it may produce, besides control/thrust

    def send(self, left: int, right: int, now: float) -> bool:
        """Command the thrusters; False when the command could not be delivered."""
        return True

    def poll(self, now: float) -> None:
        """Runs on every pass of the actuator's main loop: replies, link checks."""

    def readings(self) -> list[tuple[str, Any]]:
        """(key suffix, message) pairs to publish, drained."""
        return []

    @property
    def not_ready(self) -> str:
        """Why commands are not delivered now ("" when they are)."""
        return ""

    def detail(self) -> dict[str, float]:
        return {}

    def close(self) -> None:
        """Leave the thrusters neutral and release the device."""


class SimDriver(ThrusterDriver):
    """In simulation the plant listens to the control/thrust messages the actuator
    publishes anyway: nothing more to do."""
