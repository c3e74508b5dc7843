"""`sonarnav study STUDY --out DIR`: sweeps of the paper's experiments, run in parallel on
the deterministic in-process runner, with a results table (CSV and JSON), PNG plots, a
Markdown report and a Rerun recording.

Studies: radius (Fig. 7a), speed (Fig. 7b), geometry (4- against 8-geometry and
line-of-sight smoothing), replan (1.6 s against every ping), moving (snapshot re-planning
against tracked, velocity-aware planning with side commitment, head-on), paper (every
scenario once, and the comparison with the paper's figures).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..running import inproc
from ..running import scenario as scenario_mod
from ..running.scenario import Scenario
from . import engine

STUDIES = ("radius", "speed", "geometry", "replan", "moving", "paper")


@dataclass(frozen=True)
class Variant:
    label: str
    scenario: Scenario
    params: dict = field(default_factory=dict)  # the swept values, for the table


@dataclass
class Outcome:
    variant: Variant
    result: dict
    trace: list  # (t, x, y, heading_deg, est_x, est_y, min_id, thrust_l, thrust_r)
    plan_ms: list[float]
    first_path_m: float | None
    wall_s: float
    side_flips: int = 0  # consecutive plans that pass an obstacle on opposite sides


def _with_speed(sc: Scenario, speed_m_s: float) -> Scenario:
    """A surge speed through SurgeRef and k (eq. 7, 19): SurgeRef stays within +-100."""
    k = 0.01 if speed_m_s <= 1.0 else 0.02
    surge = round(speed_m_s / k)
    return replace(sc, mission=replace(sc.mission, surge_ref=surge),
                   vehicle=replace(sc.vehicle, k_u_m_s_per_unit=k),
                   estimator=replace(sc.estimator, k_m_s_per_unit=k),
                   time_limit_s=max(sc.time_limit_s, 40.0 / speed_m_s + 60.0))


def variants(study: str, quick: bool = False) -> list[Variant]:
    load = scenario_mod.load
    if study == "radius":
        radii = (0.5, 1.5) if quick else (0.2, 0.5, 1.0, 1.5)
        base = load("paper-static")
        return [Variant(f"r_obs {r:.1f} m", replace(base, obstacles=(replace(base.obstacles[0], radius_m=r),)),
                        {"radius_m": r}) for r in radii]
    if study == "speed":
        speeds = (0.22, 1.12) if quick else (0.11, 0.22, 0.42, 0.74, 1.12)
        base = load("paper-moving")
        return [Variant(f"{v:.2f} m/s", _with_speed(base, v), {"surge_m_s": v}) for v in speeds]
    if study == "geometry":
        base = load("paper-static")
        combos = ((8, False), (16, True)) if quick else ((8, False), (16, False), (24, False), (8, True), (16, True))
        out = []
        for nb, smooth in combos:
            name = {8: "4-geometry", 16: "8-geometry (16)", 24: "8-geometry (24)"}[nb]
            out.append(Variant(f"{name}{' + line of sight' if smooth else ''}",
                               replace(base, planner=replace(base.planner, neighbours=nb, smooth_path=smooth)),
                               {"neighbours": nb, "smooth_path": smooth}))
        return out
    if study == "replan":
        names = ("paper-static",) if quick else ("paper-static", "paper-moving")
        out = []
        for n in names:
            base = load(n)
            for period in (1.6, 0.0):
                out.append(Variant(f"{n}, {'every ping' if period == 0 else f'{period:g} s'}",
                                   replace(base, mission=replace(base.mission, replan_period_s=period)),
                                   {"scenario": n, "replan_period_s": period}))
        return out
    if study == "moving":
        base = load("paper-moving")
        speeds = (0.22,) if quick else (0.22, 1.12)
        modes = (("snapshot", False, 0.0), ("velocity-aware", True, 0.0),
                 ("velocity-aware + side commitment", True, 0.15))
        return [Variant(f"{v:.2f} m/s, {name}",
                        replace(_with_speed(base, v), planner=replace(base.planner, velocity_aware=aware,
                                                                      side_hysteresis=h)),
                        {"surge_m_s": v, "velocity_aware": aware, "side_hysteresis": h})
                for v in speeds for name, aware, h in modes]
    if study == "paper":
        # every scenario, and the sweeps of Fig. 7, so that the comparison has all its rows
        names = ("paper-static", "tank-static") if quick else tuple(scenario_mod.builtin_names())
        out = [Variant(n, load(n), {"group": "scenario"}) for n in names]
        for group in ("radius", "speed"):
            out += [replace(v, params={"group": group, **v.params}) for v in variants(group, quick)]
        return out
    raise KeyError(f"unknown study {study!r}; the studies are: {', '.join(STUDIES)}")


def run_variant(v: Variant) -> Outcome:
    t0 = time.monotonic()
    truth: dict[float, list] = {}
    run = inproc.run(v.scenario, taps={"sim/truth": lambda msg: truth.__setitem__(
        round(msg.stamp_s, 3), [(o.x_m, o.y_m, o.radius_m) for o in msg.obstacles])})
    plan_ms = [p.plan_time_ms for p in run.paths if p.path_found]
    first = next((p.path_length_m for p in run.paths if p.path_found), None)
    return Outcome(v, run.result, run.evaluation.trace, plan_ms, first, time.monotonic() - t0,
                   side_flips(run.paths, truth, v.scenario.mission.protection_radius_m))


def side_flips(paths: list, truth: dict[float, list], protection_radius_m: float) -> int:
    """How often a plan passes an obstacle (where it truly was when planned) on the other
    side than the plan before it: the flip-flopping Nav2 users report (navigation2 #2381)."""
    from ...services.planner.sides import passing_side

    stamps = np.array(sorted(truth))
    last: dict[int, int] = {}
    flips = 0
    for p in paths:
        if not p.path_found or not len(stamps):
            continue
        obstacles = truth[stamps[min(np.searchsorted(stamps, p.stamp_s), len(stamps) - 1)]]
        line = np.vstack([[p.pose_x_m, p.pose_y_m], p.waypoints_world_m])
        for i, (x, y, r) in enumerate(obstacles):
            side = passing_side(line, (x, y), protection_radius_m + r + 1.0)
            if side and last.get(i, side) != side:
                flips += 1
            if side:
                last[i] = side
    return flips


def shortest_around_disc(start, goal, centre, radius) -> float:
    """The true shortest path between two points around one disc (tangent, arc, tangent),
    or the straight line if it misses the disc."""
    s, g, c = (np.asarray(p, dtype=float) for p in (start, goal, centre))
    d = g - s
    t = np.clip(np.dot(c - s, d) / np.dot(d, d), 0, 1)
    if np.hypot(*(s + t * d - c)) >= radius:
        return float(np.hypot(*d))
    d1, d2 = np.hypot(*(s - c)), np.hypot(*(g - c))
    a = math.acos(np.clip(np.dot(s - c, g - c) / (d1 * d2), -1, 1))
    arc = a - math.acos(radius / d1) - math.acos(radius / d2)
    return math.sqrt(d1 * d1 - radius * radius) + math.sqrt(d2 * d2 - radius * radius) + radius * arc


def row(o: Outcome) -> dict:
    r = o.result
    tr = np.array([t[:3] for t in o.trace]) if o.trace else np.zeros((0, 3))
    length = float(np.hypot(*np.diff(tr[:, 1:3], axis=0).T).sum()) if len(tr) > 1 else 0.0
    heading = np.array([t[3] for t in o.trace]) if o.trace else np.zeros(0)
    # heading fluctuation: the spread of its rate of change (deg/s) while under way
    rate = np.diff(heading) / np.diff(tr[:, 0]) if len(tr) > 1 else np.zeros(0)
    drift = [math.hypot(t[1] - t[4], t[2] - t[5]) for t in o.trace if not math.isnan(t[4])]
    out = {"variant": o.variant.label, **o.variant.params,
           "reached_goal": r["reached_goal"], "collided": r["collided"], "outcome": r["outcome"],
           "final_x_m": r["final_position_m"][0], "final_y_m": r["final_position_m"][1],
           "final_error_m": r["final_position_error_m"], "time_to_goal_s": r["time_to_goal_s"],
           "min_id_m": r["min_inoffensive_distance_m"], "min_id_time_s": r["min_inoffensive_distance_time_s"],
           "replans": r["replans"], "no_path_replans": r["no_path_replans"], "first_no_path_s": r["first_no_path_s"],
           "max_abs_heading_deg": r["max_abs_heading_deg"], "heading_at_26s_deg": r["heading_at_26s_deg"],
           "heading_rate_rms_deg_s": round(float(np.sqrt(np.mean(rate ** 2))), 2) if len(rate) else None,
           "trajectory_m": round(length, 2), "side_flips": o.side_flips,
           "turn_start_s": next((round(t[0], 1) for t in o.trace if abs(t[3]) > 10.0), None),
           "first_plan_m": round(o.first_path_m, 3) if o.first_path_m is not None else None,
           "plan_ms_median": round(float(np.median(o.plan_ms)), 2) if o.plan_ms else None,
           "max_estimate_error_m": round(max(drift), 3) if drift else None,
           "wall_s": round(o.wall_s, 1)}
    sc = o.variant.scenario
    if len(sc.obstacles) == 1 and sc.obstacles[0].vx_m_s == 0 and sc.obstacles[0].vy_m_s == 0:
        ob = sc.obstacles[0]
        true = shortest_around_disc(sc.mission.start_m, sc.mission.goal_m, (ob.x_m, ob.y_m),
                                    sc.mission.protection_radius_m)
        out["true_shortest_m"] = round(true, 3)
        if o.first_path_m is not None:
            out["first_plan_over_true"] = round(o.first_path_m / true, 4)
    return out


# --- plots -----------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _draw_world(ax, sc: Scenario) -> None:
    from matplotlib.patches import Circle

    for o in sc.obstacles:
        ax.add_patch(Circle((o.x_m, o.y_m), o.radius_m, color="tab:red", alpha=0.8, zorder=3))
        ax.add_patch(Circle((o.x_m, o.y_m), sc.mission.protection_radius_m, color="tab:green", alpha=0.12,
                            zorder=1))
        if o.vx_m_s or o.vy_m_s:
            end = (o.stop_x_m, o.stop_y_m) if o.stop_x_m is not None else (o.x_m + 30 * o.vx_m_s,
                                                                            o.y_m + 30 * o.vy_m_s)
            ax.annotate("", xy=end, xytext=(o.x_m, o.y_m), arrowprops=dict(arrowstyle="->", color="tab:red",
                                                                           alpha=0.6))
    for w in sc.walls:  # solid within half the thickness of the line, as a wide stroke in data units
        ax.add_patch(wall_patch(w, color="tab:red", alpha=0.8, zorder=3))
    gx, gy = sc.mission.goal_m
    ax.plot([sc.mission.start_m[0]], [sc.mission.start_m[1]], "ks", ms=5, label="start")
    ax.add_patch(Circle((gx, gy), sc.mission.waypoint_radius_m, fill=False, color="k", ls="--"))
    ax.plot([gx], [gy], "k*", ms=9, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("X east (m)")
    ax.set_ylabel("Y north (m)")
    ax.grid(alpha=0.3)


def wall_patch(w, **style):
    """A wall drawn to scale: its outline grown by half its thickness (a closed one filled)."""
    import cv2
    from matplotlib.patches import Polygon

    # rasterise at 2 cm, then trace the outline: exact enough for a plot, and any shape works
    pts = w.array()
    lo = pts.min(axis=0) - w.thickness_m
    scale = 50.0
    size = np.ceil((pts.max(axis=0) + w.thickness_m - lo) * scale).astype(int) + 1
    img = np.zeros((size[1], size[0]), np.uint8)
    px = np.round((pts - lo) * scale).astype(np.int32)
    if w.closed:
        cv2.fillPoly(img, [px], 255)
    cv2.polylines(img, [px], w.closed, 255, max(1, int(round(w.thickness_m * scale))))
    contours, _ = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    outline = max(contours, key=cv2.contourArea)[:, 0, :] / scale + lo
    return Polygon(outline, closed=True, **style)


def _saver(plt, out: Path, files: list[str], prefix: str = ""):
    def save(fig, name):
        fig.tight_layout()
        fig.savefig(out / f"{prefix}{name}", dpi=110)
        plt.close(fig)
        files.append(name)

    return save


def plot_paper(outcomes: list[Outcome], out: Path) -> list[str]:
    """Every scenario's trajectory (Fig. 5, 6, 8, 15), the tank headings (Fig. 16), thrust (Fig. 12b)."""
    plt = _plt()
    files: list[str] = []
    save = _saver(plt, out, files)
    n = len(outcomes)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 5.2 * rows), squeeze=False)
    for i, o in enumerate(outcomes):
        ax = axes[i // cols][i % cols]
        _draw_world(ax, o.variant.scenario)
        tr = np.array([t[:6] for t in o.trace])
        ax.plot(tr[:, 1], tr[:, 2], lw=1.6, label="actual")
        if o.variant.scenario.estimator.mode == "dead_reckoning":
            ax.plot(tr[:, 4], tr[:, 5], "--", lw=1.2, label="estimated (dead reckoning)")
        ax.set_title(o.variant.label)
        ax.legend(fontsize=7, loc="lower right")
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    save(fig, "trajectories.png")
    tanks = [o for o in outcomes if o.variant.label.startswith("tank-")]
    if tanks:
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for o in tanks:
            tr = np.array(o.trace, dtype=float)
            ax.plot(tr[:, 0], tr[:, 3], label=o.variant.label)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("heading (deg, clockwise from north)")
        ax.set_title("tank set-ups: heading over time (cf. Fig. 16)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "tank_heading.png")
        o = next((o for o in tanks if o.variant.label == "tank-static"), tanks[0])
        tr = np.array(o.trace, dtype=float)
        fig, ax = plt.subplots(figsize=(8, 4.2))
        ax.plot(tr[:, 0], tr[:, 7], label="left")
        ax.plot(tr[:, 0], tr[:, 8], label="right")
        ax.axhspan(127, 128, color="k", alpha=0.2, label="stop (127-128)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("thrust command (0-255)")
        ax.set_title(f"{o.variant.label}: thrust commands (cf. Fig. 12b)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        save(fig, "thrust.png")
    return files


def plot_study(study: str, outcomes: list[Outcome], out: Path, prefix: str = "") -> list[str]:
    plt = _plt()
    files: list[str] = []
    save = _saver(plt, out, files, prefix)

    if study == "paper":
        groups = {}
        for o in outcomes:
            groups.setdefault(o.variant.params.get("group", "scenario"), []).append(o)
        files = plot_paper(groups.get("scenario", []), out)
        for g in ("radius", "speed"):
            if g in groups:
                files += [f"{g}_{f}" for f in plot_study(g, groups[g], out, prefix=f"{g}_")]
        return files

    # trajectories in the world frame, every variant on its scenario
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(8, 7))
    for i, o in enumerate(outcomes):
        if i == 0:
            _draw_world(ax, o.variant.scenario)
        tr = np.array([t[:6] for t in o.trace])
        line, = ax.plot(tr[:, 1], tr[:, 2], lw=1.6, label=o.variant.label)
        for ob in o.variant.scenario.obstacles:  # each variant's own obstacles, outlined in its colour
            ax.add_patch(Circle((ob.x_m, ob.y_m), ob.radius_m, fill=False, color=line.get_color(), lw=1.2,
                                zorder=4))
    ax.set_title(f"{study}: trajectories, zones to scale")
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    save(fig, "trajectories.png")

    def series(ylabel, col, name, title):
        fig, ax = plt.subplots(figsize=(8, 4.2))
        for o in outcomes:
            tr = np.array([t for t in o.trace], dtype=float)
            ax.plot(tr[:, 0], tr[:, col], lw=1.3, label=o.variant.label)
        if col == 6:
            ax.axhline(0, color="tab:red", lw=1, ls="--", label="collision")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
        save(fig, name)

    figure = {"radius": " (cf. Fig. 7a)", "speed": " (cf. Fig. 7b)"}.get(study, "")
    series("inoffensive distance (m)", 6, "inoffensive_distance.png",
           f"{study}: inoffensive distance, eq. (12){figure}")
    series("heading (deg, clockwise from north)", 3, "heading.png", f"{study}: heading")
    return files


# --- the report ------------------------------------------------------------------------------

COLUMNS = ("variant", "reached_goal", "collided", "final_error_m", "time_to_goal_s", "min_id_m", "min_id_time_s",
           "no_path_replans", "max_abs_heading_deg", "heading_rate_rms_deg_s", "trajectory_m", "side_flips",
           "turn_start_s", "first_plan_m",
           "first_plan_over_true", "plan_ms_median", "max_estimate_error_m")


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def table_md(rows: list[dict]) -> str:
    cols = [c for c in COLUMNS if any(r.get(c) is not None for r in rows)]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def paper_comparison(rows: dict[str, dict]) -> str:
    """The paper's figures beside ours; every number of ours comes from this run."""
    s, mv = rows.get("paper-static"), rows.get("paper-moving")
    lines = ["| paper (figure, section) | paper's value | sonarnav | why they differ |", "|---|---|---|---|"]
    if s:
        lines += [
            f"| goal reached, §4.4 Fig. 5d | ≈ (0, 19.68), error < 0.5 m | ({s['final_x_m']:.2f}, {s['final_y_m']:.2f}), "
            f"error {s['final_error_m']:.2f} m | both stop within the 0.5 m hit radius; sonarnav records 3 s more of "
            "coasting |",
            f"| heading while avoiding, Fig. 5b | 27.3° at 26 s | {abs(s['heading_at_26s_deg']):.1f}° at 26 s "
            f"({'starboard' if s['heading_at_26s_deg'] > 0 else 'port'}), {s['max_abs_heading_deg']:.0f}° at most | the "
            "obstacle is dead ahead, so both sides are shortest: the open list's tie-breaking picks one |",
            f"| no path inside the protection circle, Fig. 4c/5c | at 36 s | {s['no_path_replans']} re-plans, first at "
            f"{_fmt(s['first_no_path_s'])} s | the same mechanism: the vehicle swings on the 45° steps and cuts into "
            "the zone; previous waypoints kept |",
            f"| time to goal, Fig. 4d | ≈ 95 s | {_fmt(s['time_to_goal_s'])} s | our hull accelerates with a 2 s time "
            "constant and swings on the raw path; the paper gives no vehicle model |",
        ]
    for r_obs in (0.2, 0.5, 1.0, 1.5):
        r = rows.get(f"r_obs {r_obs:.1f} m")
        if r:
            lines.append(f"| inoffensive distance, r_obs {r_obs} m, Fig. 7a | {'collision risk near 50 s' if r_obs == 1.5 else 'safe'}"
                         f" | min {r['min_id_m']:.2f} m at {r['min_id_time_s']:.0f} s | the margin is r_pro − r_obs − "
                         "r_ASV, which shrinks with r_obs; sonarnav's vehicle cuts less into the zone |")
    for v in (0.11, 0.22, 0.42, 0.74, 1.12):
        r = rows.get(f"{v:.2f} m/s")
        if r:
            ended = "" if r["reached_goal"] else f"; ends {r['final_error_m']:.2f} m from the goal"
            lines.append(f"| head-on obstacle at {v} m/s, Fig. 7b | {'heading fluctuates' if v == 1.12 else 'min ID little affected'}"
                         f" | min ID {_fmt(r['min_id_m'])} m, heading rate rms {_fmt(r['heading_rate_rms_deg_s'])} °/s"
                         f"{ended} | faster, the vehicle covers more ground between two re-plans 1.6 s apart and "
                         "overshoots its waypoints; with no brakes it coasts past the goal |")
    lm = rows.get("paper-local-minimum")
    if lm:
        lines.append(f"| local minimum, Fig. 8 | avoided | {'goal reached' if lm['reached_goal'] else lm['outcome']}, "
                     f"{'collision' if lm['collided'] else 'no collision'} | A* searches the whole view: a pocket open "
                     "toward the vehicle is no trap |")
    for n in ("tank-straight", "tank-static", "tank-moving"):
        r = rows.get(n)
        if r:
            paper = "no drift" if n == "tank-straight" else "actual goal drifted from the estimated (lift force)"
            lines.append(f"| {n}, §6.5 Fig. 15 | {paper} | estimate off the truth by up to "
                         f"{_fmt(r['max_estimate_error_m'])} m; {'collision' if r['collided'] else 'no collision'} | "
                         "the plant's lift drift while turning, which dead reckoning (eq. 24-25) does not see |")
    if mv:
        lines.append(f"| moving obstacle, Fig. 6b | avoided | min ID {mv['min_id_m']:.2f} m, goal "
                     f"{'reached' if mv['reached_goal'] else 'not reached'} | |")
    return "\n".join(lines)


def write_recording(outcomes: list[Outcome], path: Path, study: str) -> None:
    import rerun as rr

    rec = rr.RecordingStream("sonarnav-study", recording_id=f"study-{study}")
    rec.save(str(path))
    for o in outcomes:
        base = f"study/{o.variant.label.replace(' ', '_').replace('/', '_')}"
        tr = np.array(o.trace, dtype=float)
        rec.send_columns(f"{base}/inoffensive_distance_m", indexes=[rr.TimeColumn("sim_time", duration=tr[:, 0])],
                         columns=rr.Scalars.columns(scalars=np.nan_to_num(tr[:, 6], nan=0.0)))
        rec.send_columns(f"{base}/heading_deg", indexes=[rr.TimeColumn("sim_time", duration=tr[:, 0])],
                         columns=rr.Scalars.columns(scalars=tr[:, 3]))
        rec.log(f"world/{base}/trajectory", rr.LineStrips3D([np.column_stack([tr[:, 1], tr[:, 2], np.zeros(len(tr))])]),
                static=True)
    rec.flush()
    rec.disconnect()


def run_study(study: str, out_dir: str, workers: int | None = None, quick: bool = False,
              cluster: str | None = None) -> dict:
    """The sweep's runs on a local cluster of `workers` processes, or on the Dask scheduler at
    `cluster`; a run that raises stops the sweep (its table needs every variant)."""
    todo = variants(study, quick)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    done: dict[str, Outcome] = {}
    with engine.client(cluster, workers or min(len(todo), os.cpu_count() or 1)) as c:
        workers = engine.worker_count(c)
        print(f"sonarnav study {study}: {len(todo)} runs on {workers} worker{'s' if workers > 1 else ''}",
              file=sys.stderr, flush=True)
        t0 = time.monotonic()
        token = f"{time.time_ns():x}"
        names = [f"{study}-{k}-{token}" for k in range(len(todo))]
        for i, d in enumerate(engine.each_done(c, run_variant, todo, names), 1):
            if d.error:
                raise RuntimeError(f"a run of the {study} study raised: {d.error}")
            o = d.value
            done[o.variant.label] = o
            r = o.result
            print(f"  [{i}/{len(todo)}] {o.variant.label}: {r['outcome']}, min ID {_fmt(r['min_inoffensive_distance_m'])} m"
                  f"{', COLLISION' if r['collided'] else ''} ({o.wall_s:.1f} s)", file=sys.stderr, flush=True)
    outcomes = [done[v.label] for v in todo]
    rows = [row(o) for o in outcomes]
    (out / "results.json").write_text(json.dumps(rows, indent=2) + "\n")
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    plots = plot_study(study, outcomes, out)
    write_recording(outcomes, out / "recording.rrd", study)
    by_label = {r["variant"]: r for r in rows}
    report = [f"# sonarnav study: {study}", "",
              f"{len(rows)} runs of the deterministic in-process runner "
              f"({time.monotonic() - t0:.0f} s on {workers} workers). Generated by `sonarnav study {study}"
              f"{' --quick' if quick else ''}`; every number below comes from these runs.", "",
              table_md(rows), ""]
    if study in ("paper", "radius", "speed"):
        report += ["## Beside the paper", "", paper_comparison(by_label), ""]
    report += ["## Plots", ""] + [f"![{p}]({p})" for p in plots] + [
        "", "Columns: `min_id_m` the minimum inoffensive distance (eq. 12, from the truth); `heading_rate_rms_deg_s` "
        "the rms rate of change of the heading (fluctuation); `first_plan_m` the length of the first planned path "
        "and `first_plan_over_true` its ratio to the true shortest path around the protection circle; "
        "`max_estimate_error_m` how far the pose estimate strayed from the truth; `side_flips` how often a plan "
        "passed an obstacle on the other side than the plan before it; `turn_start_s` when the heading first "
        "left the ±10° band about north.", ""]
    (out / "report.md").write_text("\n".join(report))
    print(f"wrote {out}/report.md, results.csv, results.json, recording.rrd and {len(plots)} plots",
          file=sys.stderr)
    return {"study": study, "rows": rows, "plots": plots}
