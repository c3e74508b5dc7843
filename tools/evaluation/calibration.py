"""`sonarnav eval calibration`: the simulator's seabed beside a real head's, in the statistics
that matter for detection, so that what the simulator's studies say holds for real water.

Both are measured the same way, on pings as beams x samples (polar), over the seabed (the range
bins whose seabed level, the 75th percentile across beams, is over the segmentation's
`seabed_min`), objects and the shadows behind them left out:

- how the seabed's level varies over the ranges where it is seen (its 90th over its 10th
  percentile: a head's gain and its vertical beam shape it);
- the seabed's intensity over its level at that range: its quantiles and coefficient of variation
  (speckle and texture together);
- the texture's correlation length along range and across the beams (in metres at the seabed's
  median range): where the autocorrelation of that intensity, each beam's own mean level taken
  out too, falls to 1/e;
- the share of the seabed over the detector's threshold (the segmentation's candidates with the
  shadow test off) and what is left of it with the test on;
- an object's echo (the 95th percentile over it) and its shadow (the mean of the metre behind it),
  each on the middle half of its beams and over the seabed's level there.

The real frames are labelled (YOLO boxes or masks): the objects are their boxes. The simulated
pings come from a scenario run in one process, the objects from its truth.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from ...services.shared.geometry import world_to_vehicle
from ...services.segmentation.core import SegmentationParams, Segmenter
from ...services.segmentation.frames import PolarFrame
from ...services.segmentation.seabed import SeabedReference
from . import frames as frames_mod

QUANTILES = (10, 25, 50, 75, 90)
ACF_LAGS_M = 3.0  # the autocorrelation is followed this far
SHADOW_M = 1.0
# (statistic, how it is compared, the bound): "diff" |sim - real| <= bound, "ratio" sim / real within [1/b, b]
BOUNDS = (("level_spread", "ratio", 1.33), ("p10", "diff", 0.05), ("p25", "diff", 0.05), ("p75", "diff", 0.05), ("p90", "diff", 0.05),
          ("cv", "ratio", 1.25), ("corr_range_m", "ratio", 1.5), ("corr_across_m", "ratio", 2.0),
          ("above_threshold", "ratio", 2.0), ("echo_ratio", "ratio", 1.33), ("shadow_ratio", "diff", 0.15))
NAMES = {"level_spread": "the seabed's level over range: 90th / 10th percentile",
         "p10": "seabed / its level: 10th percentile", "p25": "25th percentile", "p75": "75th percentile",
         "p90": "90th percentile", "cv": "coefficient of variation", "corr_range_m": "correlation length along range",
         "corr_across_m": "correlation length across beams", "above_threshold": "share of the seabed over the threshold",
         "left_by_shadow_test": "what the shadow test leaves of it", "echo_ratio": "an object's echo / the seabed",
         "shadow_ratio": "its shadow / the seabed"}


@dataclass
class Ping:
    """One ping to measure: beams x samples, its geometry, and its objects as (beam0, beam1,
    bin0, bin1) boxes."""

    intensities: np.ndarray
    beam_angles_rad: np.ndarray
    start_range_m: float
    range_resolution_m: float
    objects: list = field(default_factory=list)


@dataclass
class Tally:
    normalised: list = field(default_factory=list)
    acf_range: list = field(default_factory=list)  # (lag in m, value) pairs, per ping
    acf_across: list = field(default_factory=list)
    seabed_ranges: list = field(default_factory=list)
    above: list = field(default_factory=list)
    left: list = field(default_factory=list)
    echo: list = field(default_factory=list)
    shadow: list = field(default_factory=list)
    levels: list = field(default_factory=list)  # (range m, level) per ping
    pings: int = 0
    example: np.ndarray | None = None


def _acf(z: np.ndarray, m: np.ndarray, axis: int, lags: int) -> np.ndarray:
    out = np.zeros(lags)
    for k in range(lags):
        if axis == 1:
            a, b, w = z[:, :z.shape[1] - k], z[:, k:], m[:, :m.shape[1] - k] * m[:, k:]
        else:
            a, b, w = z[:z.shape[0] - k], z[k:], m[:m.shape[0] - k] * m[k:]
        total = w.sum()
        out[k] = (a * b * w).sum() / total if total else np.nan
    return out / out[0] if out[0] else out


def measure(pings: Iterator[Ping], seabed_min: float = SegmentationParams.seabed_min,
            say: Callable[[str], None] = print) -> Tally:
    t = Tally()
    segmenters: dict[tuple, tuple] = {}
    for ping in pings:
        image = ping.intensities.astype(np.float32)
        res = ping.range_resolution_m
        level = SeabedReference(image, res).level
        on_seabed = level >= seabed_min
        if not on_seabed.any():
            continue
        left_out = np.zeros(image.shape, bool)
        for b0, b1, j0, j1 in ping.objects:
            left_out[max(0, b0):b1, max(0, j0):] = True  # the object and all behind it on its beams
        use = on_seabed[None, :] & ~left_out
        if use.sum() < 100:
            continue
        normalised = image / np.maximum(level, 1.0)[None, :]
        t.normalised.append(normalised[use][::4])
        # the texture: what is left once each beam's own mean level is taken out too (a head's beam
        # pattern, a seabed sloping across the fan)
        beam_level = np.array([np.median(row[u]) if u.sum() >= 10 else 1.0 for row, u in zip(normalised, use)])
        normalised = normalised / np.maximum(beam_level, 1e-3)[:, None]
        z, m = np.where(use, normalised - 1.0, 0.0), use.astype(np.float64)
        lags = max(2, min(image.shape[1] - 1, int(ACF_LAGS_M / res)))
        t.acf_range.append((np.arange(lags) * res, _acf(z, m, 1, lags)))
        ranges = ping.start_range_m + (np.nonzero(on_seabed)[0] + 0.5) * res
        median_range = float(np.median(ranges))
        spacing = float(np.mean(np.diff(ping.beam_angles_rad))) * median_range  # m between beams there
        lags_b = max(2, min(image.shape[0] - 1, int(ACF_LAGS_M / spacing) + 1))
        t.acf_across.append((np.arange(lags_b) * spacing, _acf(z, m, 0, lags_b)))
        t.seabed_ranges.append(median_range)
        t.levels.append((ping.start_range_m + (np.arange(image.shape[1]) + 0.5) * res, level))
        # the detector: its candidates with the shadow test off, and on
        n_beams, n_bins = image.shape
        key = (image.shape, ping.beam_angles_rad.tobytes(), ping.start_range_m, res)
        if key not in segmenters:
            geometry = PolarFrame(image.shape, np.asarray(ping.beam_angles_rad, float),
                                  ping.start_range_m + n_bins * res, ping.start_range_m, res)
            segmenters[key] = tuple(Segmenter(geometry.fan, SegmentationParams(shadow_ratio_max=s))
                                    for s in (0.0, SegmentationParams.shadow_ratio_max))
        plain, tested = segmenters[key]
        angles = np.asarray(ping.beam_angles_rad, np.float32)
        u8 = ping.intensities.astype(np.uint8)
        _, without = plain.segment_ping(u8, angles, ping.start_range_m, res, 1.0)
        _, with_test = tested.segment_ping(u8, angles, ping.start_range_m, res, 1.0)
        seabed_only = on_seabed[None, :] & ~left_out
        t.above.append(float((without > 0)[seabed_only].mean()))
        t.left.append(float((with_test > 0)[seabed_only].mean()))
        for b0, b1, j0, j1 in ping.objects:
            b0, b1, j0, j1 = max(0, b0), min(n_beams, b1), max(0, j0), min(n_bins, j1)
            if b1 <= b0 or j1 <= j0:
                continue
            quarter = (b1 - b0) // 4  # the object's middle half: its edges blur into the seabed
            b0, b1 = b0 + quarter, b1 - quarter
            ref = float(level[j0:j1].mean())
            if ref >= seabed_min:
                t.echo.append(float(np.percentile(image[b0:b1, j0:j1], 95)) / ref)
            s0, s1 = j1, min(n_bins, j1 + int(SHADOW_M / res))
            if s1 - s0 >= 5 and level[s0:s1].mean() >= seabed_min:
                t.shadow.append(float(image[b0:b1, s0:s1].mean() / level[s0:s1].mean()))
        if t.example is None and ping.objects:
            t.example = ping.intensities
        t.pings += 1
        if t.pings % 50 == 0:
            say(f"  {t.pings} pings measured")
    return t


def _length(acfs: list) -> float | None:
    """Where the mean autocorrelation (each ping's on its own lags, in metres) falls to 1/e."""
    if not acfs:
        return None
    grid = np.linspace(0.0, ACF_LAGS_M, 301)
    curves = [np.interp(grid, lag, np.nan_to_num(v, nan=0.0), right=np.nan) for lag, v in acfs]
    mean = np.nanmean(np.array(curves), axis=0)
    below = np.nonzero(mean < 1 / math.e)[0]
    if not len(below):
        return None
    k = below[0]
    return float(grid[k - 1] + (mean[k - 1] - 1 / math.e) / (mean[k - 1] - mean[k]) * (grid[k] - grid[k - 1]))


def summary(t: Tally) -> dict:
    if not t.pings:
        return {"pings": 0}
    n = np.concatenate(t.normalised)
    q = np.percentile(n, QUANTILES)
    out = {"pings": t.pings, "objects_echo": len(t.echo), "objects_shadow": len(t.shadow)}
    out.update({f"p{p}": float(v) for p, v in zip(QUANTILES, q)})
    out["cv"] = float(n.std() / n.mean())
    out["corr_range_m"] = _length(t.acf_range)
    out["corr_across_m"] = _length(t.acf_across)
    out["seabed_median_range_m"] = float(np.median(t.seabed_ranges))
    # how the seabed's level varies over the ranges where it is seen: its 90th over its 10th percentile
    spreads = [np.percentile(lv[lv >= SegmentationParams.seabed_min], 90)
               / np.percentile(lv[lv >= SegmentationParams.seabed_min], 10) for _, lv in t.levels]
    out["level_spread"] = float(np.median(spreads))
    out["above_threshold"] = float(np.mean(t.above))
    out["left_by_shadow_test"] = float(np.mean(t.left))
    out["echo_ratio"] = float(np.median(t.echo)) if t.echo else None
    out["shadow_ratio"] = float(np.median(t.shadow)) if t.shadow else None
    return out


def compare(real: dict, sim: dict) -> list[dict]:
    rows = []
    for key, how, bound in BOUNDS:
        a, b = real.get(key), sim.get(key)
        if a is None or b is None:
            rows.append({"statistic": key, "real": a, "simulated": b, "bound": bound, "how": how, "within": None})
            continue
        if how == "diff":
            within = abs(b - a) <= bound
        else:
            within = a > 0 and 1 / bound <= b / a <= bound
        rows.append({"statistic": key, "real": a, "simulated": b, "bound": bound, "how": how, "within": bool(within)})
    return rows


# --- the two sources -------------------------------------------------------------------------

def real_pings(folder: str | Path, labels: str | Path, layout: frames_mod.FrameLayout) -> Iterator[Ping]:
    """Labelled polar frames: each with its own geometry, its objects the labels' boxes."""
    from .labelled import _label_of, objects_of_class, yolo_mask

    if not layout.polar:
        raise frames_mod.FramesError("calibration reads polar frames (--polar beams or ranges)")
    frames = frames_mod.list_frames(folder)
    labels = Path(labels)
    geometries: dict[tuple, PolarFrame] = {}
    for path in frames:
        image = frames_mod.read_frame(path, layout)
        if image.shape not in geometries:
            geometries[image.shape] = frames_mod.geometry_for([path], layout, image)
        g = geometries[image.shape]
        found = _label_of(labels, path)
        objects = []
        if found is not None:
            label, kind = found
            mask = yolo_mask(label, cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).shape) if kind == "yolo" else \
                cv2.imread(str(label), cv2.IMREAD_GRAYSCALE)
            if layout.polar == "ranges":
                mask = mask.T
            for value in (int(v) for v in np.unique(mask) if v):
                for obj in objects_of_class(mask, value):
                    beams, bins = np.nonzero(obj)
                    objects.append((int(beams.min()), int(beams.max()) + 1, int(bins.min()), int(bins.max()) + 1))
        yield Ping(image, g.beam_angles_rad, g.min_range_m, g.range_resolution_m, objects)


def simulated_pings(scenario: str, max_pings: int, every: int = 5) -> Iterator[Ping]:
    """Every `every`-th ping of a scenario run in one process, its obstacles from the truth."""
    from ..running import inproc
    from ..running import scenario as scenario_mod

    sc = scenario_mod.load(scenario)
    sonar = sc.sonar
    angles = np.asarray(sonar.beam_angles_rad, np.float64)
    res = sonar.range_resolution_m
    state = {"truth": None, "n": 0}
    out: list[Ping] = []

    def on_truth(msg):
        state["truth"] = msg

    def on_ping(msg):
        state["n"] += 1
        t = state["truth"]
        if t is None or (state["n"] - 1) % every or len(out) >= max_pings:
            return
        position = np.array([t.x_m, t.y_m])
        objects = []
        for o in t.obstacles:
            x, y = world_to_vehicle(np.array([o.x_m, o.y_m]), position, t.heading_rad)
            rng, brg = math.hypot(x, y), math.atan2(x, y)
            if rng <= o.radius_m or rng > sonar.max_range_m:
                continue
            half = math.asin(min(1.0, o.radius_m / rng))
            b0, b1 = int(np.searchsorted(angles, brg - half)), int(np.searchsorted(angles, brg + half))
            if b1 <= 0 or b0 >= len(angles):
                continue
            objects.append((b0, max(b1, b0 + 1), int((rng - o.radius_m) / res), int((rng + o.radius_m) / res) + 1))
        out.append(Ping(msg.intensities.copy(), angles, 0.0, res, objects))

    inproc.run(replace(sc, time_limit_s=min(sc.time_limit_s, 120.0)),
               taps={"sim/truth": on_truth, "sensors/sonar/ping": on_ping}, stop_when=lambda: len(out) >= max_pings)
    yield from out


# --- the report ------------------------------------------------------------------------------

def plots(real: Tally, sim: Tally, out: Path, names: tuple[str, str]) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    for ax, t, name in zip(axes, (real, sim), names):
        if t.example is not None:
            ax.imshow(t.example.T, cmap="gray", aspect="auto", origin="upper", vmin=0, vmax=255)
        ax.set_title(name)
        ax.set_xlabel("beam (port to starboard)")
        ax.set_ylabel("range sample (near at the top)")
    fig.tight_layout()
    fig.savefig(out / "frames.png", dpi=90)
    plt.close(fig)
    written.append("frames.png")
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2))
    bins = np.linspace(0, 3, 61)
    for t, name, colour in ((real, names[0], "tab:blue"), (sim, names[1], "tab:orange")):
        if not t.pings:
            continue
        axes[0].hist(np.concatenate(t.normalised), bins=bins, density=True, histtype="step", label=name,
                     color=colour)
        # the seabed's level by range, over its median: where the seabed is seen, and how it fades
        grid = np.linspace(0.0, max(r[-1] for r, _ in t.levels), 200)
        profile = np.nanmedian(np.array([np.interp(grid, r, lv, left=np.nan, right=np.nan) for r, lv in t.levels]),
                               axis=0)
        axes[3].plot(grid, profile / np.nanmedian(profile[profile >= SegmentationParams.seabed_min]), label=name,
                     color=colour)
        for ax, acfs in ((axes[1], t.acf_range), (axes[2], t.acf_across)):
            grid = np.linspace(0.0, ACF_LAGS_M, 301)
            curves = [np.interp(grid, lag, np.nan_to_num(v, nan=0.0), right=np.nan) for lag, v in acfs]
            ax.plot(grid, np.nanmean(np.array(curves), axis=0), label=name, color=colour)
    axes[0].set_xlabel("seabed intensity / the seabed's level at its range")
    axes[0].set_ylabel("density")
    axes[0].set_title("the seabed's intensity")
    for ax, what in ((axes[1], "along range"), (axes[2], "across the beams")):
        ax.axhline(1 / math.e, color="grey", lw=0.8, ls="--")
        ax.set_xlabel(f"lag {what} (m)")
        ax.set_ylabel("autocorrelation")
        ax.set_title(f"texture {what}")
    axes[3].set_xlabel("range (m)")
    axes[3].set_ylabel("level / its median over the seabed")
    axes[3].set_title("the seabed's level by range")
    for ax in axes:
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "statistics.png", dpi=90)
    plt.close(fig)
    written.append("statistics.png")
    return written


def _v(v, spec=".3f"):
    return "–" if v is None else format(v, spec)


def report(r: dict) -> str:
    real, sim = r["real"], r["simulated"]
    lines = ["# The simulator's seabed against a real head's", "",
             f"Real: {r['real_source']} ({real['pings']} frames, {real.get('objects_echo', 0)} objects). Simulated: "
             f"the `{r['scenario']}` scenario ({sim['pings']} pings, {sim.get('objects_echo', 0)} objects seen). "
             f"Generated by `{r['command']}`. Both measured on their beams x samples, over the seabed, objects and "
             "what lies behind them left out (tools/evaluation/calibration.py says how).", "",
             "| statistic | real | simulated | bound | within |", "|---|---|---|---|---|"]
    for row in r["comparison"]:
        bound = f"± {row['bound']:g}" if row["how"] == "diff" else f"× 1/{row['bound']:g} to × {row['bound']:g}"
        within = "–" if row["within"] is None else ("yes" if row["within"] else "**no**")
        lines.append(f"| {NAMES[row['statistic']]} | {_v(row['real'])} | {_v(row['simulated'])} | {bound} | {within} |")
    lines += [f"| {NAMES['left_by_shadow_test']} | {_v(real.get('left_by_shadow_test'), '.4f')} | "
              f"{_v(sim.get('left_by_shadow_test'), '.4f')} | | |",
              f"| the seabed's median range (m) | {_v(real.get('seabed_median_range_m'), '.2f')} | "
              f"{_v(sim.get('seabed_median_range_m'), '.2f')} | | |", "",
              f"{r['within']} of {r['compared']} statistics are within their bounds.", "",
              "![a real frame and a simulated ping](frames.png)", "", "![the statistics](statistics.png)", ""]
    return "\n".join(lines)


def calibrate(folder: str | Path, labels: str | Path, layout: frames_mod.FrameLayout, scenario: str,
              out: str | Path, sim_pings: int = 60, every: int = 3, command: str = "",
              say: Callable[[str], None] = print) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say(f"  measuring the real frames in {folder}")
    frames = frames_mod.list_frames(folder)
    real_t = measure((p for i, p in enumerate(real_pings(folder, labels, layout)) if i % every == 0), say=say)
    say(f"  measuring {sim_pings} pings of {scenario}")
    sim_t = measure(simulated_pings(scenario, sim_pings), say=say)
    real, sim = summary(real_t), summary(sim_t)
    if not real["pings"] or not sim["pings"]:
        raise frames_mod.FramesError("no seabed seen in the " + ("real frames" if not real["pings"] else
                                                                 f"{scenario} pings") + ": nothing to compare")
    rows = compare(real, sim)
    result = {"real_source": f"{folder} (every {every}th of {len(frames)})", "scenario": scenario,
              "command": command or "sonarnav eval calibration", "real": real, "simulated": sim, "comparison": rows,
              "within": sum(1 for row in rows if row["within"]), "compared": sum(1 for row in rows
                                                                                if row["within"] is not None)}
    result["plots"] = plots(real_t, sim_t, out, ("real", scenario))
    (out / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "report.md").write_text(report(result))
    return result
