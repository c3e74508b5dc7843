"""A simulated multi-beam forward-looking sonar (the paper's DeltaT thread, §4.1).

120 beams over a 120 degree sector, 500 range bins to 30 m. A range cell whose centre lies
inside an obstacle echoes at `echo_level`, scaled by speckle (the amplitude of an L-look
intensity, mean 1); every cell gets a Rayleigh noise floor. This reproduces the paper's
simple images with the grain of a real one; a fuller physical model comes later.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..geometry import world_to_vehicle


@dataclass(frozen=True)
class SonarParams:
    n_beams: int = 120
    n_bins: int = 500
    sector_rad: float = math.radians(120.0)
    max_range_m: float = 30.0
    sound_speed_m_s: float = 1500.0
    frequency_hz: float = 260e3
    echo_level: float = 200.0
    speckle_looks: float = 4.0  # 0 switches speckle off
    noise_floor: float = 12.0  # Rayleigh scale of the background, 0 for none

    @property
    def range_resolution_m(self) -> float:
        return self.max_range_m / self.n_bins

    @cached_property
    def beam_angles_rad(self) -> np.ndarray:
        half = self.sector_rad / 2
        step = self.sector_rad / self.n_beams
        return np.linspace(-half + step / 2, half - step / 2, self.n_beams).astype(np.float32)

    @cached_property
    def cell_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame centres of every (beam, bin) cell."""
        r = (np.arange(self.n_bins) + 0.5) * self.range_resolution_m
        a = self.beam_angles_rad.astype(float)[:, None]
        return r[None, :] * np.sin(a), r[None, :] * np.cos(a)


def render_ping(params: SonarParams, position: np.ndarray, heading_rad: float,
                obstacles: list[tuple[float, float, float]], rng: np.random.Generator) -> np.ndarray:
    """Intensities (beams × bins, uint8) for a sonar at `position`/`heading` among
    obstacles given as world (x, y, radius)."""
    cx, cy = params.cell_xy
    echo = np.zeros(cx.shape, dtype=bool)
    reach = params.max_range_m
    for x, y, radius in obstacles:
        ox, oy = world_to_vehicle(np.array([x, y]), position, heading_rad)
        if math.hypot(ox, oy) - radius > reach or oy + radius < 0:
            continue
        echo |= (cx - ox) ** 2 + (cy - oy) ** 2 <= radius * radius
    image = np.zeros(cx.shape, dtype=np.float32)
    if params.noise_floor > 0:
        image += rng.rayleigh(params.noise_floor, cx.shape).astype(np.float32)
    if echo.any():
        n = int(echo.sum())
        if params.speckle_looks > 0:
            speckle = np.sqrt(rng.gamma(params.speckle_looks, 1.0 / params.speckle_looks, n))
        else:
            speckle = np.ones(n)
        image[echo] += params.echo_level * speckle.astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)
