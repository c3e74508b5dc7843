"""`sonarnav eval segmentation`: segmentation scored against the simulated world's truth.

Scenes sweep the obstacle's range (2-30 m), the noise level, the water depth (so the seabed
comes into view) and the obstacle's size. Each scene renders pings with the obstacle at a
random bearing inside the sector, segments them, and matches detections to the truth: a
detection is a hit when its centre lies within the obstacle's radius plus `GATE_M` of the
true centre; every other detection is a false alarm. Reported: precision, recall, centre
error (hits) and size error (fitted radius minus true radius, hits), by range, noise, depth
and size, as JSON, a Markdown report and plots.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...services.shared.fan import FanGeometry
from ...services.segmentation.core import SegmentationParams, Segmenter
from ...services.sonar.core import SonarParams, render_ping

GATE_M = 0.75
RANGES_M = (2.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
NOISE = {"low": 0.5, "default": 1.0, "high": 2.0}  # multiplies noise_floor and receiver_noise
DEPTHS_M = (0.0, 3.0, 1.5)  # 0: deep water
RADII_M = (0.25, 0.5, 1.0)
# the targets, for 0.5 m obstacles within 25 m on the default model
TARGET_RECALL, TARGET_PRECISION, TARGET_CENTRE_ERROR_M = 0.95, 0.95, 0.15


@dataclass(frozen=True)
class Scene:
    range_m: float
    radius_m: float
    noise: str
    water_depth_m: float


@dataclass
class Tally:
    truths: int = 0
    hits: int = 0
    detections: int = 0
    false_alarms: int = 0
    centre_errors_m: list = dataclasses.field(default_factory=list)
    size_errors_m: list = dataclasses.field(default_factory=list)

    def add(self, other: "Tally") -> None:
        self.truths += other.truths
        self.hits += other.hits
        self.detections += other.detections
        self.false_alarms += other.false_alarms
        self.centre_errors_m += other.centre_errors_m
        self.size_errors_m += other.size_errors_m

    def summary(self) -> dict:
        ce, se = np.array(self.centre_errors_m), np.array(self.size_errors_m)
        return {"truths": self.truths, "detections": self.detections,
                "recall": self.hits / self.truths if self.truths else math.nan,
                "precision": (self.detections - self.false_alarms) / self.detections if self.detections else 1.0,
                "centre_error_median_m": float(np.median(ce)) if len(ce) else math.nan,
                "centre_error_p95_m": float(np.percentile(ce, 95)) if len(ce) else math.nan,
                "size_error_median_m": float(np.median(se)) if len(se) else math.nan,
                "size_error_abs_p95_m": float(np.percentile(np.abs(se), 95)) if len(se) else math.nan}


def scene_sonar(base: SonarParams, scene: Scene) -> SonarParams:
    k = NOISE[scene.noise]
    return dataclasses.replace(base, noise_floor=base.noise_floor * k, receiver_noise=base.receiver_noise * k,
                               water_depth_m=scene.water_depth_m)


def match(detections, truths_v: list[tuple[float, float, float]]) -> Tally:
    """Greedy nearest matching of detections (vehicle frame) to true obstacles."""
    tally = Tally(truths=len(truths_v), detections=len(detections))
    used = set()
    for tx, ty, tr in truths_v:
        best, best_d = None, math.inf
        for i, d in enumerate(detections):
            dist = math.hypot(d.center_m[0] - tx, d.center_m[1] - ty)
            if i not in used and dist <= tr + GATE_M and dist < best_d:
                best, best_d = i, dist
        if best is not None:
            used.add(best)
            tally.hits += 1
            tally.centre_errors_m.append(best_d)
            det = detections[best]
            tally.size_errors_m.append(math.sqrt(det.semi_axes_m[0] * det.semi_axes_m[1]) - tr)
    tally.false_alarms = len(detections) - len(used)
    return tally


def segmenter_for(sonar: SonarParams, seg: SegmentationParams) -> Segmenter:
    """A segmenter on the fan of the sonar's own sector and range."""
    return Segmenter(FanGeometry(max_range_m=sonar.max_range_m, half_angle_rad=sonar.sector_rad / 2), seg)


def run_scene(scene: Scene, sonar: SonarParams, seg: SegmentationParams, pings: int, seed: int,
              segmenter: Segmenter | None = None) -> Tally:
    segmenter = segmenter or segmenter_for(sonar, seg)
    params = scene_sonar(sonar, scene)
    rng = np.random.default_rng(seed)
    tally = Tally()
    half = sonar.sector_rad / 2
    for _ in range(pings):
        # the whole obstacle inside the sector and its near side inside the range
        margin = math.asin(min(1.0, (scene.radius_m + 0.3) / scene.range_m)) + math.radians(2.0)
        bearing = rng.uniform(-half + margin, half - margin)
        rng_m = min(scene.range_m, sonar.max_range_m - 0.2)
        tx, ty = rng_m * math.sin(bearing), rng_m * math.cos(bearing)
        ping = render_ping(params, np.zeros(2), 0.0, [(tx, ty, scene.radius_m)], rng)
        detections, _ = segmenter.segment_ping(ping, params.beam_angles_rad, 0.0, params.range_resolution_m, 3.5)
        tally.add(match(detections, [(tx, ty, scene.radius_m)]))
    return tally


def scenes(quick: bool = False) -> list[Scene]:
    if quick:
        return [Scene(r, 0.5, "default", d) for r in (5.0, 15.0, 25.0) for d in (0.0, 1.5)]
    return [Scene(r, a, n, d) for r, a, n, d in itertools.product(RANGES_M, RADII_M, NOISE, DEPTHS_M)]


def evaluate(sonar: SonarParams, seg: SegmentationParams, pings: int = 20, seed: int = 7, quick: bool = False,
             progress=None) -> dict:
    segmenter = segmenter_for(sonar, seg)
    rows = []
    t0 = time.monotonic()
    todo = scenes(quick)
    for i, sc in enumerate(todo):
        tally = run_scene(sc, sonar, seg, pings, seed + i, segmenter)
        rows.append((sc, tally))
        if progress:
            progress(i + 1, len(todo), sc, tally)
    by = {}
    for key, fn in [("range_m", lambda s: s.range_m), ("noise", lambda s: s.noise),
                    ("water_depth_m", lambda s: s.water_depth_m), ("radius_m", lambda s: s.radius_m)]:
        groups: dict = {}
        for sc, t in rows:
            groups.setdefault(fn(sc), Tally()).add(t)
        by[key] = {str(k): v.summary() for k, v in groups.items()}
    target = Tally()
    for sc, t in rows:
        if sc.radius_m == 0.5 and sc.range_m <= 25.0:
            target.add(t)
    ts = target.summary()
    return {
        "sonar": dataclasses.asdict(sonar) | {"sector_rad": sonar.sector_rad},
        "segmentation": dataclasses.asdict(seg),
        "pings_per_scene": pings, "seed": seed, "wall_time_s": round(time.monotonic() - t0, 1),
        "scenes": [dataclasses.asdict(sc) | t.summary() for sc, t in rows],
        "by": by,
        "targets": {"scope": "0.5 m obstacles within 25 m, every noise level and depth", **ts,
                    "recall_target": TARGET_RECALL, "precision_target": TARGET_PRECISION,
                    "centre_error_target_m": TARGET_CENTRE_ERROR_M,
                    "met": bool(ts["recall"] >= TARGET_RECALL and ts["precision"] >= TARGET_PRECISION
                                and ts["centre_error_median_m"] <= TARGET_CENTRE_ERROR_M)},
    }


def _fmt(v) -> str:
    return "—" if isinstance(v, float) and math.isnan(v) else (f"{v:.3f}" if isinstance(v, float) else str(v))


def report(result: dict) -> str:
    t = result["targets"]
    lines = ["# Segmentation against the truth", "",
             f"Sonar model `{result['sonar']['model']}`, threshold `{result['segmentation']['threshold_mode']}`, "
             f"{result['pings_per_scene']} pings per scene, {len(result['scenes'])} scenes, seed {result['seed']}. "
             f"A detection is a hit within the obstacle's radius + {GATE_M} m of its centre.", "",
             f"**Targets** ({t['scope']}): recall {t['recall']:.3f} (≥ {t['recall_target']}), precision "
             f"{t['precision']:.3f} (≥ {t['precision_target']}), median centre error "
             f"{t['centre_error_median_m']:.3f} m (≤ {t['centre_error_target_m']}): "
             f"**{'met' if t['met'] else 'NOT met'}**.", ""]
    cols = ["recall", "precision", "centre_error_median_m", "centre_error_p95_m", "size_error_median_m",
            "size_error_abs_p95_m", "truths", "detections"]
    for key, title in [("range_m", "By range (m)"), ("noise", "By noise level"),
                       ("water_depth_m", "By water depth (m; 0 is deep water)"), ("radius_m", "By obstacle radius (m)")]:
        lines += [f"## {title}", "", "| " + key + " | " + " | ".join(cols) + " |",
                  "|---" * (len(cols) + 1) + "|"]
        for k, v in result["by"][key].items():
            lines.append(f"| {k} | " + " | ".join(_fmt(v[c]) for c in cols) + " |")
        lines.append("")
    if Path(result.get("plot", "")).name:
        lines += [f"![by range]({Path(result['plot']).name})", ""]
    return "\n".join(lines)


def plot(result: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    for depth in DEPTHS_M:
        for noise in NOISE:
            rows = [s for s in result["scenes"] if s["radius_m"] == 0.5 and s["water_depth_m"] == depth
                    and s["noise"] == noise]
            if not rows:
                continue
            r = [s["range_m"] for s in rows]
            label = f"{'deep' if depth == 0 else f'{depth:g} m'}, {noise} noise"
            axes[0].plot(r, [s["recall"] for s in rows], marker="o", label=label)
            axes[1].plot(r, [s["precision"] for s in rows], marker="o", label=label)
            axes[2].plot(r, [s["centre_error_median_m"] for s in rows], marker="o", label=label)
    for ax, title in zip(axes, ("recall", "precision", "median centre error (m)")):
        ax.set_xlabel("range (m)")
        ax.set_title(f"{title}, 0.5 m obstacles")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylim(0, 1.05)
    axes[1].set_ylim(0, 1.05)
    axes[2].axhline(TARGET_CENTRE_ERROR_M, color="k", lw=0.8, ls="--")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(result: dict, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    result["plot"] = str(out / "by_range.png")
    plot(result, out / "by_range.png")
    (out / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "report.md").write_text(report(result))
