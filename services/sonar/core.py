"""A simulated multi-beam forward-looking sonar (the paper's DeltaT, §4.1): 120 beams over
a 120 degree sector, 500 range bins to 30 m.

Two models:
- "clean", the paper's simple images: a range cell whose centre lies inside an obstacle
  echoes at `echo_level` (times speckle), every cell gets a Rayleigh noise floor.
- "realistic" (the default), rendered beam by beam: each of many fine rays meets the
  nearest obstacle's front face (an echo one pulse long, weaker at oblique incidence) and
  leaves an acoustic shadow behind it; the seabed echoes where the vertical beam (tilted
  down) meets it; a surface-seabed multipath ghost follows each echo; two-way absorption
  weakens far echoes that time-varied gain (TVG) restores only for spreading, and TVG
  raises the receiver noise with range. The beams are formed by weighting the rays with
  the horizontal beam pattern (main lobe and side lobes), then speckle multiplies each
  cell. Every effect has its own parameter and is off at 0 (or false).

Obstacles are vertical cylinders (piles, buoys, hulls) and walls (quays, pontoons:
services/shared/walls.py) that fill the vertical beam.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ..shared import walls as walls_mod
from ..shared.fan import even_beams
from ..shared.geometry import world_to_vehicle
from ..shared.walls import WallSpec

MODELS = ("clean", "realistic")


@dataclass(frozen=True)
class SonarParams:
    model: str = "realistic"
    n_beams: int = 120
    n_bins: int = 500
    sector_rad: float = math.radians(120.0)
    max_range_m: float = 30.0
    sound_speed_m_s: float = 1500.0
    frequency_hz: float = 260e3
    echo_level: float = 200.0  # an obstacle's echo at normal incidence, after TVG, before absorption
    speckle_looks: float = 4.0  # the echo's amplitude is that of an L-look intensity; 0: no speckle
    noise_floor: float = 12.0  # Rayleigh scale of the background (reverberation); 0: none
    # realistic model only
    beam_width_deg: float = 1.0  # horizontal -3 dB width of each beam
    side_lobes: bool = True  # the uniform array's sinc^2 pattern (-13 dB side lobes); false: main lobe only
    vertical_beam_width_deg: float = 3.0  # the DeltaT's vertical -3 dB width
    tilt_deg: float = 3.0  # the beam axis below the horizontal
    transducer_depth_m: float = 0.3
    water_depth_m: float = 0.0  # 0: deep water, no seabed in view
    seabed_level: float = 120.0  # seabed echo on the beam axis, after TVG
    pulse_length_m: float = 0.3  # range extent of an echo (c × pulse duration / 2 plus the receiver's smoothing)
    absorption_db_per_m: float = 0.06  # one-way, sea water at 260 kHz; TVG does not make it up
    receiver_noise: float = 10.0  # Rayleigh scale of receiver noise at full range (TVG grows it as r^2)
    shadows: bool = True  # no reverberation or seabed behind an obstacle
    # what multipath, side lobes and volume reverberation still put into a shadow, as a share of
    # the seabed's echo there (real shadows are rarely black); 0: none
    shadow_fill: float = 0.0
    ghost_level: float = 0.3  # the surface-seabed multipath ghost, relative to its echo; 0: none
    ray_step_deg: float = 0.25  # angular step of the rays the beams are formed from
    # clutter that real water makes and the paper's scenes do not (each 0: none, as before)
    seabed_texture: float = 0.0  # the seabed's echo varies over it: log-normal sigma of a texture fixed in the world
    seabed_texture_cell_m: float = 0.5  # the texture's grain
    streak_level: float = 0.0  # a tail down the beam behind each echo (multipath, reverberation), relative to it
    streak_length_m: float = 2.0  # the tail's e-folding length
    ringing_level: float = 0.0  # near-field ringing at the start of the window, across every beam
    ringing_range_m: float = 1.0  # its e-folding range
    surface_level: float = 0.0  # returns from a rough surface where the vertical beam reaches it, on its axis
    fish_rate_hz: float = 0.0  # fish or bubbles appearing in the view, per second (small, moving, short-lived)
    fish_life_s: float = 1.5  # their mean life
    fish_radius_m: float = 0.08
    fish_level: float = 0.5  # their echo, relative to an obstacle's

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, not {self.model!r}")
        if self.n_beams < 2 or self.n_bins < 2:
            raise ValueError("n_beams and n_bins must be at least 2")
        for name in ("max_range_m", "sound_speed_m_s", "beam_width_deg", "vertical_beam_width_deg",
                     "pulse_length_m", "ray_step_deg", "seabed_texture_cell_m", "streak_length_m", "ringing_range_m",
                     "fish_life_s", "fish_radius_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)}")
        for name in ("echo_level", "speckle_looks", "noise_floor", "seabed_level", "absorption_db_per_m",
                     "receiver_noise", "ghost_level", "water_depth_m", "transducer_depth_m", "seabed_texture",
                     "streak_level", "ringing_level", "surface_level", "fish_rate_hz", "fish_level"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")
        if not 0 <= self.shadow_fill <= 1:
            raise ValueError(f"shadow_fill must be in [0, 1], not {self.shadow_fill}")
        if self.water_depth_m and self.water_depth_m <= self.transducer_depth_m:
            raise ValueError(f"water_depth_m ({self.water_depth_m}) must exceed transducer_depth_m "
                             f"({self.transducer_depth_m}), or be 0 for deep water")

    @property
    def range_resolution_m(self) -> float:
        return self.max_range_m / self.n_bins

    @property
    def max_ping_rate_hz(self) -> float:
        """The echo of the farthest bin must be home before the next ping goes out."""
        return self.sound_speed_m_s / (2 * self.max_range_m)

    @cached_property
    def beam_angles_rad(self) -> np.ndarray:
        return even_beams(self.sector_rad, self.n_beams)

    @cached_property
    def bin_ranges_m(self) -> np.ndarray:
        return (np.arange(self.n_bins) + 0.5) * self.range_resolution_m

    @cached_property
    def cell_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame centres of every (beam, bin) cell."""
        r = self.bin_ranges_m
        a = self.beam_angles_rad.astype(float)[:, None]
        return r[None, :] * np.sin(a), r[None, :] * np.cos(a)

    @cached_property
    def receiver_noise_var(self) -> np.ndarray:
        """Per bin: the variance of the receiver's noise, raised by the TVG as r^2."""
        r = self.bin_ranges_m.astype(np.float32)
        return np.square(np.float32(self.receiver_noise) * (r / np.float32(self.max_range_m)) ** 2)[None, :]

    @cached_property
    def ray_angles_rad(self) -> np.ndarray:
        """The fine rays, over the sector plus the reach of the side lobes beyond it."""
        margin = math.radians(8 * self.beam_width_deg if self.side_lobes else 2 * self.beam_width_deg)
        half = self.sector_rad / 2 + margin
        step = math.radians(self.ray_step_deg)
        n = int(math.ceil(2 * half / step))
        return (-half + (np.arange(n) + 0.5) * step).astype(np.float64)

    @cached_property
    def beam_pattern(self) -> np.ndarray:
        """(beams, rays) weights: each beam's two-way horizontal pattern sampled at the rays,
        scaled so a scene that echoes the same everywhere gives that echo in every beam."""
        d = np.degrees(self.ray_angles_rad[None, :] - self.beam_angles_rad.astype(float)[:, None])
        if self.side_lobes:
            w = np.sinc(0.886 * d / self.beam_width_deg) ** 2  # -3 dB full width = beam_width_deg
        else:
            w = np.exp(-4 * math.log(2) * (d / self.beam_width_deg) ** 2)
        return (w / w.sum(axis=1, keepdims=True)).astype(np.float32)

    @cached_property
    def seabed_profile(self) -> np.ndarray:
        """Seabed echo by range bin (after TVG), from where the tilted vertical beam meets a
        flat bottom; zero in deep water."""
        if self.water_depth_m <= 0 or self.seabed_level <= 0:
            return np.zeros(self.n_bins, np.float32)
        h = self.water_depth_m - self.transducer_depth_m
        r = self.bin_ranges_m
        depression = np.degrees(np.arcsin(np.clip(h / np.maximum(r, 1e-6), 0.0, 1.0)))
        off = (depression - self.tilt_deg) / self.vertical_beam_width_deg
        pattern = np.exp(-4 * math.log(2) * off ** 2)
        pattern = np.maximum(pattern, 0.03 * np.sin(np.radians(depression)))  # vertical side lobes near nadir
        profile = self.seabed_level * pattern * self.absorption(r)
        profile[r < h] = 0.0  # nothing before the echo of the bottom right below
        return profile.astype(np.float32)

    @cached_property
    def surface_profile(self) -> np.ndarray:
        """Surface returns by range bin (after TVG) on the beam's axis, where the vertical beam's
        upper side (or its side lobes) reaches the surface; zero when surface_level is 0."""
        if self.surface_level <= 0:
            return np.zeros(self.n_bins, np.float32)
        r = self.bin_ranges_m
        elevation = np.degrees(np.arcsin(np.clip(self.transducer_depth_m / np.maximum(r, 1e-6), 0.0, 1.0)))
        off = (elevation + self.tilt_deg) / self.vertical_beam_width_deg
        pattern = np.maximum(np.exp(-4 * math.log(2) * off ** 2), 0.03)  # the vertical side lobes
        return (self.surface_level * pattern * self.absorption(r)).astype(np.float32)

    @cached_property
    def ringing_profile(self) -> np.ndarray:
        """Near-field ringing by range bin: bands a few pulse lengths apart, dying out."""
        if self.ringing_level <= 0:
            return np.zeros(self.n_bins, np.float32)
        r = self.bin_ranges_m
        bands = 0.6 + 0.4 * np.cos(2 * math.pi * r / (2 * self.pulse_length_m))
        return (self.ringing_level * np.exp(-r / self.ringing_range_m) * bands).astype(np.float32)

    @cached_property
    def texture_cells_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame centres of the coarse cells the seabed texture is computed on: every
        TEXTURE_STEP bins, at the middle of their group (so that interpolating puts them back)."""
        groups = -(-self.n_bins // TEXTURE_STEP)
        r = (np.arange(groups) * TEXTURE_STEP + TEXTURE_STEP / 2) * self.range_resolution_m
        a = self.beam_angles_rad.astype(float)[:, None]
        return r[None, :] * np.sin(a), r[None, :] * np.cos(a)

    @cached_property
    def texture_table(self) -> np.ndarray:
        """The seabed's texture, one normal value per cell of a 256 x 256 tiling of the world
        (a fixed seed: the same seabed on every run and every ping)."""
        return np.random.default_rng(20261215).standard_normal((256, 256)).astype(np.float32)

    def absorption(self, r_m: np.ndarray | float) -> np.ndarray:
        """Amplitude factor of two-way absorption over range r."""
        return 10.0 ** (-2 * self.absorption_db_per_m * np.asarray(r_m) / 20.0)

    @cached_property
    def ghost_delay_m(self) -> np.ndarray:
        """Extra range of the surface-seabed multipath ghost, by range bin (the bounce path
        is longer by twice the water depth, squared, over the range)."""
        depth = self.water_depth_m if self.water_depth_m > 0 else 10.0
        r = self.bin_ranges_m
        return np.sqrt(r ** 2 + (2 * depth) ** 2) - r


def render_ping(params: SonarParams, position: np.ndarray, heading_rad: float,
                obstacles: list[tuple[float, float, float]], rng: np.random.Generator,
                transients: list[tuple[float, float, float, float]] = (), walls: Sequence[WallSpec] = ()) -> np.ndarray:
    """Intensities (beams × bins, uint8) for a sonar at `position`/`heading` among
    obstacles given as world (x, y, radius), walls (quays, pontoons), and transient targets
    (fish, bubbles: the realistic model only) as world (x, y, radius, echo relative to an
    obstacle's)."""
    local = _in_view(params, obstacles, position, heading_rad)
    local_walls = _walls_in_view(params, walls, position, heading_rad)
    if params.model == "clean":  # the paper's scenes: obstacles only
        return _render_clean(params, local, rng, local_walls)
    fish = _in_view(params, transients, position, heading_rad)
    texture = seabed_texture(params, np.asarray(position, float), heading_rad) if params.seabed_texture > 0 else None
    return _render_realistic(params, local, rng, fish, texture, local_walls)


def _walls_in_view(params: SonarParams, walls: Sequence[WallSpec], position, heading_rad) -> list[tuple]:
    """(wall, its vertices in the vehicle frame) of the walls that come within range."""
    out = []
    for w in walls:
        pts = world_to_vehicle(w.array(), position, heading_rad)
        if walls_mod.distance_to_line(np.zeros(2), pts, w.closed) - w.half_width_m <= params.max_range_m:
            out.append((w, pts))
    return out


def _in_view(params: SonarParams, targets, position, heading_rad) -> list[tuple]:
    """World (x, y, radius, ...) carried to the vehicle frame, those that can be in view."""
    local = []
    for x, y, radius, *rest in targets:
        ox, oy = world_to_vehicle(np.array([x, y]), position, heading_rad)
        if math.hypot(ox, oy) - radius <= params.max_range_m and oy + radius >= 0:
            local.append((float(ox), float(oy), float(radius), *rest))
    return local


TEXTURE_STEP = 4  # the texture is computed on every 4th bin (0.24 m at 6 cm: finer than its grain) and interpolated


def seabed_texture(params: SonarParams, position: np.ndarray, heading_rad: float) -> np.ndarray:
    """(beams, bins) gains of the seabed's echo: log-normal of mean 1, the texture fixed in
    the world (it stays where it is as the boat moves), interpolated between its cells."""
    cx, cy = params.texture_cells_xy
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    # vehicle x starboard, y ahead; the world's heading is clockwise from north (y)
    wx = (position[0] + cx * c + cy * s) / params.seabed_texture_cell_m
    wy = (position[1] - cx * s + cy * c) / params.seabed_texture_cell_m
    i0, j0 = np.floor(wx), np.floor(wy)
    fx, fy = (wx - i0).astype(np.float32), (wy - j0).astype(np.float32)
    i0, j0 = i0.astype(np.int64) & 255, j0.astype(np.int64) & 255
    i1, j1 = (i0 + 1) & 255, (j0 + 1) & 255
    t = params.texture_table
    n = ((t[i0, j0] * (1 - fx) + t[i1, j0] * fx) * (1 - fy) + (t[i0, j1] * (1 - fx) + t[i1, j1] * fx) * fy)
    # bilinear blending narrows the spread (by ~0.6 at the cells' centres): the sigma is of the blend
    sigma = np.float32(params.seabed_texture)
    coarse = np.exp(sigma * n / np.float32(0.667) - sigma * sigma / 2).astype(np.float32)
    return cv2.resize(coarse, (params.n_bins, params.n_beams), interpolation=cv2.INTER_LINEAR)


@dataclass
class Transient:
    x_m: float
    y_m: float
    vx_m_s: float
    vy_m_s: float
    dies_s: float
    level: float


class Shoal:
    """Fish and bubbles: small targets that appear in the sonar's view at random (a Poisson
    rate), drift or swim, and are gone after a while. The sonar keeps them between pings; the
    world's truth does not know them (they are clutter, never obstacles)."""

    def __init__(self, params: SonarParams, rng: np.random.Generator):
        self.params = params
        self.rng = rng
        self.members: list[Transient] = []
        self.t: float | None = None

    def step(self, t: float, position: np.ndarray, heading_rad: float) -> list[tuple[float, float, float, float]]:
        p = self.params
        dt = 0.0 if self.t is None else max(0.0, t - self.t)
        self.t = t
        for f in self.members:
            f.x_m += f.vx_m_s * dt
            f.y_m += f.vy_m_s * dt
        self.members = [f for f in self.members if f.dies_s > t]
        # births: the rate is over the first life's worth at the start, so the view is not empty
        expected = p.fish_rate_hz * (dt if dt > 0 else p.fish_life_s)
        for _ in range(self.rng.poisson(expected)):
            rng_m = self.rng.uniform(1.0, p.max_range_m)
            brg = heading_rad + self.rng.uniform(-p.sector_rad / 2, p.sector_rad / 2)
            speed, course = self.rng.uniform(0.1, 0.8), self.rng.uniform(0, 2 * math.pi)
            self.members.append(Transient(position[0] + rng_m * math.sin(brg), position[1] + rng_m * math.cos(brg),
                                          speed * math.sin(course), speed * math.cos(course),
                                          t + self.rng.exponential(p.fish_life_s),
                                          p.fish_level * self.rng.uniform(0.3, 1.0)))
        return [(f.x_m, f.y_m, p.fish_radius_m, f.level) for f in self.members]


@functools.lru_cache(maxsize=8)
def speckle_quantiles(looks: float, levels: int = 1 << 16) -> np.ndarray:
    """sqrt(x / L) at the mid-quantiles (k + 1/2) / levels of x ~ Gamma(L, 1). For whole L the
    gamma CDF has a closed form, inverted by bisection; otherwise the quantiles of a large
    fixed sample."""
    q = (np.arange(levels) + 0.5) / levels
    if looks == int(looks):
        n = int(looks)
        lo, hi = np.zeros(levels), np.full(levels, 10.0 * n + 50.0)
        for _ in range(60):
            x = (lo + hi) / 2
            term, total = np.ones(levels), np.ones(levels)
            for k in range(1, n):
                term = term * x / k
                total += term
            cdf = 1.0 - np.exp(-x) * total
            below = cdf < q
            lo, hi = np.where(below, x, lo), np.where(below, hi, x)
        x = (lo + hi) / 2
    else:
        x = np.quantile(np.random.default_rng(0).standard_gamma(looks, 1 << 22), q)
    return np.sqrt(x / looks).astype(np.float32)


def _render_clean(params: SonarParams, local, rng, walls=()) -> np.ndarray:
    cx, cy = params.cell_xy
    echo = np.zeros(cx.shape, dtype=bool)
    for ox, oy, radius in local:
        echo |= (cx - ox) ** 2 + (cy - oy) ** 2 <= radius * radius
    for wall, pts in walls:  # filled, like the discs: the paper's model has no shadows
        echo |= walls_mod.solid(np.stack([cx, cy], axis=-1), wall, pts)
    image = np.zeros(cx.shape, dtype=np.float32)
    if params.noise_floor > 0:
        image += rng.rayleigh(params.noise_floor, cx.shape).astype(np.float32)
    if echo.any():
        # not the realistic model's quantile draw: this float64 draw keeps the paper scenarios'
        # random stream, so their runs stay identical to the figures reported for them
        n = int(echo.sum())
        looks = params.speckle_looks
        speckle = np.sqrt(rng.gamma(looks, 1.0 / looks, n)) if looks > 0 else np.ones(n)
        image[echo] += params.echo_level * speckle.astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)


# for the compiled loops (services/sonar/beams.py): an effect that is off, no disc indices wanted
NO_ARRAY, NO_TABLE, NO_WHICH = np.zeros((0, 0), np.float32), np.zeros(0, np.float32), np.zeros(0, np.int64)


def first_hits(ray_angles_rad: np.ndarray, local, which: np.ndarray | None = None,
               walls=()) -> tuple[np.ndarray, np.ndarray]:
    """Range to the nearest obstacle along each ray (inf: none) and the cosine of the
    incidence there; `which`, if given, gets the index of the obstacle each ray hit (the
    walls, (wall, vertices in the vehicle frame), count on after the discs)."""
    ux, uy = np.sin(ray_angles_rad), np.cos(ray_angles_rad)
    hit = np.full(ray_angles_rad.shape, np.inf)
    cos_inc = np.zeros(ray_angles_rad.shape)
    for k, (wall, pts) in enumerate(walls, start=len(local)):
        t, c = walls_mod.ray_hits(ray_angles_rad, pts, wall.half_width_m, wall.closed)
        nearer = t < hit
        cos_inc, hit = np.where(nearer, c, cos_inc), np.where(nearer, t, hit)
        if which is not None:
            which[nearer] = k
    if not len(local):
        return hit, cos_inc
    from . import beams as beams_mod  # (numba: see _render_realistic)

    ox, oy, radius = (np.array(column, dtype=float) for column in list(zip(*local))[:3])
    c = np.array([r * r - (x * x + y * y) for x, y, r, *_ in local], dtype=float)  # (as it was computed disc by disc)
    beams_mod.nearest_discs(ux, uy, ox, oy, radius, c, hit, cos_inc, which if which is not None else NO_WHICH)
    return hit, cos_inc


def _envelope(u: np.ndarray) -> np.ndarray:
    """A pulse's echo over its length (u from 0 to 1): a half sine, flattened on top."""
    return np.where((u >= 0) & (u <= 1), np.minimum(1.0, 1.5 * np.sin(np.pi * np.clip(u, 0, 1))), 0.0)


def _pulse_samples(r: np.ndarray, start: np.ndarray, amp: np.ndarray, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(bins, echoes), one row per ray: amp[i] * envelope((r - start[i]) / length) on the few
    bins a pulse covers (it is zero elsewhere; bins past the last are the last, at 0)."""
    n_bins = len(r)
    step = float(r[1] - r[0]) if len(r) > 1 else length_m
    width = int(math.ceil(length_m / step)) + 2
    first = np.clip(np.searchsorted(r, start[:, 0]) - 1, 0, n_bins)[:, None]
    cols = first + np.arange(width)[None, :]
    inside = cols < n_bins
    cols = np.minimum(cols, n_bins - 1)
    values = amp * _envelope((r[cols] - start) / length_m) * inside
    return cols, values.astype(np.float32)


def _add_pulse(echo: np.ndarray, r: np.ndarray, start: np.ndarray, amp: np.ndarray, length_m: float) -> None:
    """echo[i] += amp[i] * envelope((r - start[i]) / length)."""
    cols, values = _pulse_samples(r, start, amp, length_m)
    np.add.at(echo, (np.arange(len(echo))[:, None], cols), values)


def _fish_echoes(params: SonarParams, fish, obstacle_hit: np.ndarray, pattern: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(beams, bins) echoes of fish and bubbles (vehicle-frame x, y, radius, relative level)
    where they are nearer than the obstacles on a ray. They cast no shadow: a fish or a cloud
    of bubbles lets most of the sound through."""
    which = np.zeros(params.ray_angles_rad.shape, np.int64)
    hit, cos_inc = first_hits(params.ray_angles_rad, [f[:3] for f in fish], which)
    rays = np.nonzero(np.isfinite(hit) & (hit < obstacle_hit) & (hit < params.max_range_m))[0]
    if not len(rays):
        return np.zeros((params.n_beams, params.n_bins), np.float32)
    levels = np.array([f[3] for f in fish], np.float32)
    amp = (params.echo_level * levels[which[rays]] * np.sqrt(cos_inc[rays]) * params.absorption(hit[rays]))[:, None]
    echo = np.zeros((len(rays), params.n_bins), np.float32)
    _add_pulse(echo, r, hit[rays][:, None].astype(np.float32), amp, params.pulse_length_m)
    return pattern[:, rays] @ echo


def _surface_patches(params: SonarParams, rng) -> np.ndarray:
    """(beams, bins) gains of a rough surface this ping: coarse random patches (wave faces
    turned to the sonar), interpolated, spiky, mean about 1."""
    coarse = rng.random((params.n_beams // 8 + 2, params.n_bins // 25 + 2)).astype(np.float32) ** 3 * 4.0
    a, b = _interpolation(params.n_beams, coarse.shape[0]), _interpolation(params.n_bins, coarse.shape[1])
    return a @ coarse @ b.T


@functools.lru_cache(maxsize=8)
def _interpolation(n: int, k: int) -> np.ndarray:
    """(n, k) linear interpolation from k evenly spread knots to n samples."""
    pos = np.linspace(0, k - 1, n)
    lo = np.minimum(np.floor(pos).astype(int), k - 2)
    w = (pos - lo).astype(np.float32)
    m = np.zeros((n, k), np.float32)
    m[np.arange(n), lo] = 1 - w
    m[np.arange(n), lo + 1] = w
    return m


def _render_realistic(params: SonarParams, local, rng, fish=(), texture: np.ndarray | None = None,
                      walls=()) -> np.ndarray:
    # numba's compiler (some 70 MB) is loaded where pings are simulated, not by a real head's adapter
    from . import beams as beams_mod

    r = params.bin_ranges_m.astype(np.float32)
    hit, cos_inc = first_hits(params.ray_angles_rad, local, walls=walls)
    hit_rays = np.nonzero(np.isfinite(hit) & (hit < params.max_range_m))[0]
    pattern = params.beam_pattern
    # Only the rays that meet an obstacle differ from the open scene (seabed everywhere,
    # nothing shadowed), so the beams are formed from those rays alone: the open scene's
    # beams are the seabed profile itself (each pattern sums to 1).
    texture = texture if texture is not None else NO_ARRAY
    if len(hit_rays):
        t = hit[hit_rays][:, None].astype(np.float32)
        amp = (params.echo_level * np.sqrt(cos_inc[hit_rays]) * params.absorption(hit[hit_rays]))[:, None]
        # the echo starts at the front face and lasts one pulse
        cols, values = _pulse_samples(r, t, amp, params.pulse_length_m)
        if params.ghost_level > 0:
            bins = np.clip(np.searchsorted(r, hit[hit_rays]), 0, params.n_bins - 1)
            tg = t + params.ghost_delay_m[bins][:, None]
            ghost_cols, ghost_values = _pulse_samples(r, tg, params.ghost_level * amp, params.pulse_length_m)
            cols, values = np.hstack([cols, ghost_cols]), np.hstack([values, ghost_values])
        # the shadow starts a pulse behind the front face, at the first bin that far
        shadow_start = np.searchsorted(r, (t + params.pulse_length_m)[:, 0]) if params.shadows \
            else np.full(len(hit_rays), -1)
    else:
        cols, values, shadow_start = np.zeros((0, 1), np.int64), np.zeros((0, 1), np.float32), np.zeros(0, np.int64)
    beams, lit = beams_mod.form_beams(pattern, hit_rays, cols, values, shadow_start, params.seabed_profile, texture)
    if params.shadow_fill > 0 and len(hit_rays):
        seabed = params.seabed_profile[None, :] * texture if texture.shape[0] else params.seabed_profile[None, :]
        beams += np.float32(params.shadow_fill) * (np.float32(1.0) - lit) * seabed
    if len(hit_rays) and params.streak_level > 0:
        behind = np.maximum(r[None, :] - t - params.pulse_length_m, 0.0)
        streaks = (params.streak_level * amp * np.exp(-behind / params.streak_length_m)
                   * (r[None, :] >= t + params.pulse_length_m)).astype(np.float32)
        beams += pattern[:, hit_rays] @ streaks
    if fish:
        beams += _fish_echoes(params, fish, hit, pattern, r)
    if params.surface_level > 0:
        beams += params.surface_profile[None, :] * _surface_patches(params, rng)
    if params.ringing_level > 0:
        beams += params.ringing_profile[None, :] * np.float32(max(0.0, rng.normal(1.0, 0.2)))
    # speckle, the amplitude of an L-look intensity of mean 1, sqrt(Gamma(L, 1/L)), drawn by its
    # quantile table (a uniform draw and a lookup: a fifth of the cost of numpy's gamma)
    speckle_u = rng.random(beams.shape, dtype=np.float32) if params.speckle_looks > 0 else NO_ARRAY
    table = speckle_quantiles(float(params.speckle_looks)) if params.speckle_looks > 0 else NO_TABLE
    # reverberation (shadowed with the seabed) and TVG-raised receiver noise add as powers
    log_u = NO_ARRAY
    if params.noise_floor > 0 or params.receiver_noise > 0:
        log_u = rng.random(beams.shape, dtype=np.float32)
        # ln(1 - u): 1 - u is exact in float32 (u is a multiple of 2**-24), and numpy's
        # float32 log is vectorised where its log1p is not (0.1 against 0.6 ms a ping)
        np.subtract(np.float32(1.0), log_u, out=log_u)
        np.log(log_u, out=log_u)
    return beams_mod.finish(beams, speckle_u, table, lit, params.noise_floor, params.receiver_noise_var[0], log_u)
