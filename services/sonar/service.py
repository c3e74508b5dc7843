"""sonar: publishes sonar pings. Source "sim" renders them from the simulated world's
truth (the only instrument adapter that reads it); a real sonar's adapter publishes the
same SonarPing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...schemas import messages as m
from ..runtime import Service
from .core import SonarParams, render_ping


@dataclass(frozen=True)
class SonarServiceParams:
    source: str = "sim"
    rate_hz: float = 10.0
    seed: int = 2
    sonar: SonarParams = SonarParams()

    def __post_init__(self):
        if self.source != "sim":
            raise ValueError(f"source must be 'sim' (the only one so far), not {self.source!r}")
        limit = self.sonar.max_ping_rate_hz
        if not (0 < self.rate_hz <= limit):
            raise ValueError(f"rate_hz must be in (0, {limit:.1f}]: at {self.sonar.max_range_m:g} m range an echo "
                             f"takes {2 * self.sonar.max_range_m / self.sonar.sound_speed_m_s * 1e3:.0f} ms to return")


class Sonar(Service):
    name = "sonar"
    Params = SonarServiceParams
    subscribes = ("sim/truth",)
    publishes = ("sensors/sonar/ping",)

    def __init__(self, params: SonarServiceParams, bus):
        super().__init__(params, bus)
        self.period_s = 1.0 / params.rate_hz
        self.rng = np.random.default_rng(params.seed)
        self.truth: m.Truth | None = None
        self.ping_number = 0

    def on_message(self, suffix, msg, now):
        self.truth = msg

    def iterate(self, now):
        t = self.truth
        if t is None:
            return
        sp = self.params.sonar
        image = render_ping(sp, np.array([t.x_m, t.y_m]), t.heading_rad,
                            [(o.x_m, o.y_m, o.radius_m) for o in t.obstacles], self.rng)
        self.bus.publish("sensors/sonar/ping", m.SonarPing(
            stamp_s=t.stamp_s, ping_number=self.ping_number, intensities=image,
            beam_angles_rad=sp.beam_angles_rad, range_resolution_m=sp.range_resolution_m,
            sound_speed_m_s=sp.sound_speed_m_s, frequency_hz=sp.frequency_hz))
        self.ping_number += 1

    def detail(self):
        return {"pings": self.ping_number}
