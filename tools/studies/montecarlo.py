"""`sonarnav study montecarlo --runs N --out DIR`: a safety study on random harbour
scenarios, each run on the deterministic in-process runner, the runs in parallel on the
engine (engine.py: a local Dask cluster, or a scheduler's workers with `--cluster`).

Each run draws a class of situation (scattered piles, a narrow channel, a wall across the way
with a way round one end, a start at a berth alongside a quay, a vessel head-on, crossing or
being overtaken, a goal inside a ring of piles), a speed of 0.22-1 m/s and a GPS of 0.3-1 m noise, with the
realistic sonar in 2.5 m of water. The vessels carry AIS (class A, a report every 10 s, their
GNSS 1 m off), as the vessels that COLREGs situations are about do; `--no-ais` draws the
same runs with vessels the sonar alone must find. Every run's scenario is written as a file, so that any
failure can be replayed with `sonarnav sim FILE`. The report gives, per class and overall:
collisions, arrival (of the runs whose goal can be reached; a ring's run succeeds by
declaring its goal unreachable without touching anything), the minimum inoffensive distance
and final error, and the time to the goal over the straight-line time.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...services.shell.config import to_dict, to_toml
from ...services.planner import colregs
from ...services.plant.core import ObstacleSpec
from ...services.shared.walls import WallSpec
from ..running import inproc
from ..running import scenario as scenario_mod
from ..running.scenario import Scenario
from . import engine, rate
from .stream import Stream, write_csv

CLASSES = ("scattered", "channel", "quay_wall", "berth", "head_on", "crossing", "overtaking", "unreachable")
UNREACHABLE = ("unreachable",)  # classes whose goal cannot be reached: success is saying so, safely
VESSEL_CLASSES = ("head_on", "crossing", "overtaking")  # the others have nothing that moves
# `space`: every run drawn from the whole space of encounters (draw_space), reported by the
# situation of its vessel, or by how many vessels it met at once
SPACE = "space"
SPACE_CLASSES = ("head_on", "crossing_starboard", "crossing_port", "overtaking", "overtaken", "2_vessels",
                 "3_vessels")
SPACE_PRESETS = ("harbour-shallow", "harbour-clutter")  # clean water, and the clutter of real water
HEAD_ON_DEG = 15.0  # a vessel coming from within this of ahead is met head-on (rule 14)
# ...and the tracks: static objects taken for moving in at most this share of vessel-free runs,
# and no track taken for moving farther than this from every object
TARGETS = {"collisions": 0, "arrival": 0.98, "median_final_error_m": 0.5, "static_for_moving_share": 0.05,
           "ghost_max_m": 3.0}


BASE = "harbour-shallow"


def draw(run: int, cls: str, seed: int, ais: bool = True, base_name: str = BASE) -> Scenario:
    """Run `run`'s scenario of class `cls`, from a generator seeded by (seed, run): the same
    arguments give the same scenario (with `ais`, its vessel reports itself; nothing else
    changes). `base_name`: the scenario whose sonar, segmentation, planner and sensors it takes."""
    rng = np.random.default_rng([seed, run])
    base = scenario_mod.load(base_name)
    speed = float(rng.uniform(0.22, 1.0))
    surge = int(round(speed / 0.01))
    length = float(rng.uniform(20.0, 30.0))
    goal = (0.0, length)
    obstacles: list[ObstacleSpec] = []
    walls: list[WallSpec] = []

    def pile(x, y, r=None):
        obstacles.append(ObstacleSpec(x_m=round(float(x), 3), y_m=round(float(y), 3),
                                      radius_m=round(float(r if r is not None else rng.uniform(0.25, 0.6)), 3)))

    if cls == "scattered":
        for _ in range(int(rng.integers(3, 9))):
            pile(rng.uniform(-5, 5), rng.uniform(5, length - 3))
    elif cls == "channel":  # two rows of piles, a channel 6-8 m wide between them
        half = rng.uniform(3.0, 4.0)
        for y in np.arange(6.0, length - 4.0, 1.6):
            pile(-half + rng.normal(0, 0.2), y, 0.3)
            pile(half + rng.normal(0, 0.2), y, 0.3)
        pile(rng.uniform(-1.0, 1.0), rng.uniform(10, length - 6))  # and one in the fairway
    elif cls == "quay_wall":  # a wall 12 m long across the way, a way round one end
        y = rng.uniform(9.0, length - 6.0)
        gap_side = float(rng.choice([-1.0, 1.0]))
        walls.append(WallSpec(((-9.0 * gap_side, round(float(y), 3)), (3.0 * gap_side, round(float(y), 3))),
                              thickness_m=round(float(rng.uniform(0.5, 1.0)), 3)))
    elif cls == "berth":  # alongside a quay, inside its protection zone; the quay ends 4-8 m on
        side = float(rng.choice([-1.0, 1.0]))
        face, thickness = float(rng.uniform(1.05, 1.6)), 1.0
        x = round(side * (face + thickness / 2), 3)
        walls.append(WallSpec(((x, -8.0), (x, round(float(rng.uniform(4.0, 8.0)), 3))), thickness_m=thickness))
        for _ in range(int(rng.integers(1, 4))):
            pile(rng.uniform(-4, 4), rng.uniform(8, length - 3))
    elif cls in ("head_on", "crossing", "overtaking"):
        other = float(rng.uniform(0.5, 1.5)) if cls != "overtaking" else float(rng.uniform(0.1, 0.6) * speed)
        meet_y = rng.uniform(10.0, length - 5.0)
        t_meet = meet_y / speed
        if cls == "head_on":
            x0, vx, vy = rng.normal(0, 0.3), 0.0, -other
            y0 = meet_y + other * t_meet
        elif cls == "crossing":  # from starboard, heading west
            x0, vx, vy = other * t_meet, -other, 0.0
            y0 = meet_y
        else:  # a slower vessel ahead, the same way
            x0, vx, vy = rng.normal(0, 0.3), 0.0, other
            y0 = rng.uniform(6.0, 10.0)
        obstacles.append(ObstacleSpec(x_m=round(float(x0), 3), y_m=round(float(y0), 3),
                                      radius_m=round(float(rng.uniform(0.5, 1.0)), 3),
                                      vx_m_s=round(vx, 3), vy_m_s=round(vy, 3),
                                      ais_mmsi=235_000_000 + run if ais else 0))
    elif cls == "unreachable":  # the goal inside a ring of piles
        for k in range(12):
            a = 2 * math.pi * k / 12
            pile(3.0 * math.sin(a), length + 3.0 * math.cos(a), 0.4)
    else:
        raise KeyError(f"unknown class {cls!r}; the classes are: {', '.join(CLASSES)}")
    time_limit = max(150.0, 4.0 * length / speed + 60.0)
    return replace(base, name=f"montecarlo-{run:04d}-{cls}", description=f"Monte Carlo run {run} ({cls})",
                   seed=int(rng.integers(1, 2 ** 31)), time_limit_s=round(time_limit, 1),
                   obstacles=tuple(obstacles), walls=tuple(walls),
                   mission=replace(base.mission, goal_m=goal, surge_ref=surge),
                   sensors=replace(base.sensors, gps_noise_m=round(float(rng.uniform(0.3, 1.0)), 3)))


def draw_space(run: int, seed: int, ais: bool = True) -> Scenario:
    """Run `run`'s scenario drawn from the whole space of encounters: a goal 20-30 m off at
    any bearing (astern too: the boat starts facing north), 0.22-1 m/s; one to three vessels
    at 0.2-1.5 m/s, each from any relative bearing (0-360°) on a course that meets the
    boat's straight way to the goal, 30-80 % of the way along, with a miss of about a metre
    either side; up to five piles near the way and, in one run in four, a quay face beside it;
    clean water or the clutter preset; and, with `ais`, in half the runs the vessels carry AIS."""
    rng = np.random.default_rng([seed, run, 7])
    base = scenario_mod.load(str(rng.choice(SPACE_PRESETS)))
    speed = float(rng.uniform(0.22, 1.0))
    surge = int(round(speed / 0.01))
    speed = surge * base.vehicle.k_u_m_s_per_unit
    length = float(rng.uniform(20.0, 30.0))
    course = math.radians(rng.uniform(-180.0, 180.0))
    along = np.array([math.sin(course), math.cos(course)])
    across = np.array([along[1], -along[0]])  # to starboard of the way
    goal = length * along
    with_ais = ais and bool(rng.random() < 0.5)
    obstacles: list[ObstacleSpec] = []
    walls: list[WallSpec] = []
    for _ in range(int(rng.integers(0, 6))):
        p = rng.uniform(0.15, 0.85) * length * along + rng.uniform(-6.0, 6.0) * across
        if min(np.hypot(*p), np.hypot(*(p - goal))) >= 3.5:
            obstacles.append(ObstacleSpec(x_m=round(float(p[0]), 3), y_m=round(float(p[1]), 3),
                                          radius_m=round(float(rng.uniform(0.25, 0.6)), 3)))
    if rng.random() < 0.25:  # a quay face along the way, 5-8 m to one side
        mid = rng.uniform(0.3, 0.7) * length * along + float(rng.choice([-1.0, 1.0])) * rng.uniform(5.0, 8.0) * across
        half = rng.uniform(4.0, 7.5) * along
        ends = [tuple(round(float(v), 3) for v in mid - half), tuple(round(float(v), 3) for v in mid + half)]
        walls.append(WallSpec(tuple(ends), thickness_m=1.0))
    vessels = 0
    for k in range(int(rng.integers(1, 4))):
        for _ in range(20):  # a vessel that would start on top of the boat is drawn again
            other = float(rng.uniform(0.2, 1.5))
            beta = math.radians(rng.uniform(-180.0, 180.0))  # where it comes from, off our course
            frac = float(rng.uniform(0.3, 0.8))
            meet = frac * length * along + rng.normal(0.0, 1.0) * across
            source = np.array([math.sin(course + beta), math.cos(course + beta)])
            start = meet + source * other * (frac * length / speed)
            if np.hypot(*start) >= 6.0:
                break
        else:
            continue
        velocity = -other * source
        obstacles.append(ObstacleSpec(x_m=round(float(start[0]), 3), y_m=round(float(start[1]), 3),
                                      radius_m=round(float(rng.uniform(0.5, 1.0)), 3),
                                      vx_m_s=round(float(velocity[0]), 3), vy_m_s=round(float(velocity[1]), 3),
                                      ais_mmsi=235_000_000 + 4 * run + k if with_ais else 0))
        vessels += 1
    time_limit = max(150.0, 4.0 * length / speed + 60.0)
    sc = replace(base, name=f"montecarlo-{run:04d}-space", description="", seed=int(rng.integers(1, 2 ** 31)),
                 time_limit_s=round(time_limit, 1), obstacles=tuple(obstacles), walls=tuple(walls),
                 mission=replace(base.mission, goal_m=(round(float(goal[0]), 3), round(float(goal[1]), 3)),
                                 surge_ref=surge),
                 sensors=replace(base.sensors, gps_noise_m=round(float(rng.uniform(0.3, 1.0)), 3)))
    return replace(sc, description=f"Monte Carlo run {run} from the whole space ({base.name}): {situation_of(sc)}, "
                                   f"{'with' if with_ais else 'without'} AIS")


def situation_of(sc: Scenario) -> str:
    """A scenario's class in the whole space: the situation of its one vessel, from where it
    comes off the boat's course to the goal (ahead, from starboard, from port, from astern
    slower than the boat: overtaken by it; faster: overtaking it), or how many vessels it has."""
    vessels = [o for o in sc.obstacles if o.vx_m_s or o.vy_m_s]
    if len(vessels) != 1:
        return f"{len(vessels)}_vessels" if vessels else "no_vessel"
    (o,) = vessels
    dx, dy = sc.mission.goal_m[0] - sc.mission.start_m[0], sc.mission.goal_m[1] - sc.mission.start_m[1]
    beta = (math.degrees(math.atan2(-o.vx_m_s, -o.vy_m_s) - math.atan2(dx, dy)) + 180.0) % 360.0 - 180.0
    if abs(beta) <= HEAD_ON_DEG:
        return "head_on"
    if abs(beta) <= colregs.SIDE_ARC_DEG:  # forward of 22.5° abaft the beam (rule 13)
        return "crossing_starboard" if beta > 0 else "crossing_port"
    own = sc.vehicle.k_u_m_s_per_unit * sc.mission.surge_ref
    return "overtaken" if math.hypot(o.vx_m_s, o.vy_m_s) > own else "overtaking"


def run_one(args: tuple[int, str, Scenario]) -> dict:
    """One run's row: what it did, nothing of how long it took (the same seed, the same rows,
    byte for byte, on any machine and any number of workers)."""
    run, cls, sc = args
    if cls == SPACE:
        cls = situation_of(sc)
    import cv2

    cv2.setNumThreads(1)  # one run per core: OpenCV's own threads would only contend
    r = inproc.run(sc).result
    distance = math.dist(sc.mission.start_m, sc.mission.goal_m)
    straight_s = distance / (sc.vehicle.k_u_m_s_per_unit * sc.mission.surge_ref)
    reachable = cls not in UNREACHABLE
    success = (r["reached_goal"] if reachable else r["outcome"] == "goal_unreachable") and not r["collided"]
    return {"run": run, "class": cls, "reachable": reachable, "success": success, "outcome": r["outcome"],
            "reached_goal": r["reached_goal"], "collided": r["collided"],
            "min_id_m": r["min_inoffensive_distance_m"], "final_error_m": r["final_position_error_m"],
            "time_to_goal_s": r["time_to_goal_s"],
            "time_over_straight": round(r["time_to_goal_s"] / straight_s, 3) if r["time_to_goal_s"] else None,
            "speed_m_s": round(sc.vehicle.k_u_m_s_per_unit * sc.mission.surge_ref, 3),
            "gps_noise_m": sc.sensors.gps_noise_m, "obstacles": len(sc.obstacles), "ended": r["ended"],
            "vessels": sum(bool(o.vx_m_s or o.vy_m_s) for o in sc.obstacles),
            "ais": any(o.ais_mmsi for o in sc.obstacles),
            "scenario": scenario_file(sc),
            # a vessel first in the sonar's sector this near: how much warning the sonar gave
            "vessel_first_seen_id_m": next((e["id_first_in_view_m"] for e in r["encounters"]), None),
            # the rules' situations met, and the penalties the road test's scoring gives them
            "encounters": [e["situation"] for e in r["encounters"] if e["situation"]],
            "rule_penalties": [p for e in r["encounters"] for p in e.get("penalties", [])],
            # tracks taken for moving though nearest a static object, and the farthest such a
            # track got from every object
            "static_taken_for_moving": r["tracks"]["static_taken_for_moving"],
            "ghost_max_m": r["tracks"]["ghost_max_m"]}


def scenario_file(sc: Scenario) -> str:
    return f"scenarios/{sc.name}.toml"


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"


def _progress(done: int, total: int, t0: float, failures: int, fresh: int) -> None:
    """`fresh`: how many of the `done` ended since `t0` (a resumed study's others did before)."""
    width = 30
    filled = int(width * done / total)
    eta = (time.monotonic() - t0) / fresh * (total - done) if fresh else 0.0
    sys.stderr.write(f"\r  [{'#' * filled}{'.' * (width - filled)}] {done}/{total}  "
                     f"{failures} failed  eta {eta / 60:.1f} min ")
    sys.stderr.flush()


def _pct(values, q):
    v = [x for x in values if x is not None]
    return float(np.percentile(v, q)) if v else None


def _classes(rows: list[dict]) -> list[str]:
    """The classes the rows have, in the order the study lists them."""
    return [c for c in dict.fromkeys(CLASSES + SPACE_CLASSES + ("no_vessel",)) if any(r["class"] == c for r in rows)]


def _vessel_free(row: dict) -> bool:
    return row["vessels"] == 0 if "vessels" in row else row["class"] not in VESSEL_CLASSES


def summarise(rows: list[dict]) -> dict[str, dict]:
    """Per class and overall ("all")."""
    out = {}
    for cls in _classes(rows) + ["all"]:
        rs = [r for r in rows if cls == "all" or r["class"] == cls]
        reach = [r for r in rs if r["reachable"]]
        collisions = sum(r["collided"] for r in rs)
        out[cls] = {
            "runs": len(rs), "collisions": collisions,
            "collision_rate_upper_95": rate.upper_bound(collisions, len(rs)),
            "arrival": (sum(r["reached_goal"] for r in reach) / len(reach)) if reach else None,
            "unreachable_reported": (sum(r["outcome"] == "goal_unreachable" for r in rs if not r["reachable"])
                                     / max(1, sum(not r["reachable"] for r in rs))) if any(
                not r["reachable"] for r in rs) else None,
            "min_id_p5_m": _pct([r["min_id_m"] for r in rs], 5), "min_id_median_m": _pct([r["min_id_m"] for r in rs], 50),
            "min_id_min_m": min((r["min_id_m"] for r in rs if r["min_id_m"] is not None), default=None),
            "final_error_median_m": _pct([r["final_error_m"] for r in reach if r["reached_goal"]], 50),
            "final_error_p95_m": _pct([r["final_error_m"] for r in reach if r["reached_goal"]], 95),
            "time_over_straight_median": _pct([r["time_over_straight"] for r in reach], 50),
            # runs that met a vessel under the rules, and those of them the road test penalises
            "rule_encounters": sum(bool(r.get("encounters")) for r in rs),
            "rule_penalised": sum(bool(r.get("rule_penalties")) for r in rs),
            # runs in which a static object was taken for moving; the farthest ghost
            "static_for_moving_runs": sum(bool(r.get("static_taken_for_moving")) for r in rs),
            "vessel_free_runs": sum(_vessel_free(r) for r in rs),
            "vessel_free_static_for_moving": sum(bool(r.get("static_taken_for_moving")) for r in rs
                                                 if _vessel_free(r)),
            "ghost_max_m": max((r["ghost_max_m"] for r in rs if r.get("ghost_max_m") is not None), default=None),
        }
    return out


def _f(v, digits=2):
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _penalised(s: dict) -> str:
    if not s.get("rule_encounters"):
        return "–"
    return f"{s['rule_penalised']} of {s['rule_encounters']}"


def _first_seen(row: dict) -> str:
    d = row.get("vessel_first_seen_id_m")
    if d is None:
        return ""
    return f"; the vessel was first in the sonar's sector {d:.1f} m clear" + (
        " (outside the ±60° sector until then: too late for a sonar alone)"
        if d < 5.0 else "")


def report(rows: list[dict], summary: dict, args: dict, run_core_s: float, plots: list[str],
           errors: dict[int, dict] | None = None) -> str:
    """`run_core_s`: the runs' own seconds, summed (on one core, the study's wall time);
    `errors`: run -> {"error", "scenario"} of the runs that raised."""
    a = summary["all"]
    verdict = [
        f"- collisions: **{a['collisions']}** (target {TARGETS['collisions']}); the collision rate is below "
        f"**{a['collision_rate_upper_95'] * 100:.2g} %** with 95 % confidence (the exact one-sided bound for "
        f"{a['collisions']} in {a['runs']} runs)",
        f"- arrival of the runs whose goal can be reached: **{_f(a['arrival'] * 100 if a['arrival'] is not None else None, 1)} %** "
        f"(target ≥ {TARGETS['arrival'] * 100:.0f} %)",
        f"- median final error of the arrivals: **{_f(a['final_error_median_m'])} m** "
        f"(target ≤ {TARGETS['median_final_error_m']} m)",
    ]
    if a["vessel_free_runs"]:
        verdict.append(f"- runs without a vessel in which a pile or a wall was taken for moving: "
                       f"**{a['vessel_free_static_for_moving']} of {a['vessel_free_runs']}** (target ≤ "
                       f"{TARGETS['static_for_moving_share'] * 100:.0f} %); the farthest a track taken for moving got "
                       f"from every object: **{_f(a['ghost_max_m'])} m** (target ≤ {TARGETS['ghost_max_m']:g} m)")
    space = SPACE in args["classes"]
    command = (f"sonarnav study montecarlo --runs {len(rows)} --seed {args['seed']}"
               f"{' --classes ' + ','.join(args['classes']) if tuple(args['classes']) != CLASSES else ''}"
               f"{'' if args.get('ais', True) else ' --no-ais'}"
               f"{'' if space or args.get('base', BASE) == BASE else ' --scenario ' + args['base']}")
    ais = (f"{'in half the runs ' if space else ''}the vessels carry AIS (class A: a report every 10 s, 1 m off)."
           if args.get("ais", True) else "the vessels carry no AIS: the sonar alone finds them.")
    if space:
        drawn = ("every run drawn from the whole space of encounters: a goal 20-30 m off at any bearing, astern "
                 "too; one to three vessels at 0.2-1.5 m/s from any relative bearing, each on a course that meets "
                 "the boat's way; up to five piles and, in one run in four, a quay face beside the way; "
                 f"{' or '.join(SPACE_PRESETS)}'s sonar, segmentation and planner (clean water, or the clutter of "
                 "real water); speeds 0.22-1 m/s, GPS noise 0.3-1 m (sigma per axis); " + ais)
    else:
        drawn = (f"The {args.get('base', BASE)} scenario's realistic sonar (docs/running.md lists the built-in "
                 "scenarios), speeds 0.22-1 m/s, GPS noise 0.3-1 m (sigma per axis); " + ais)
    lines = ["# sonarnav study: montecarlo", "",
             f"{len(rows)} random runs (seed {args['seed']}, classes {', '.join(args['classes'])}) on the deterministic "
             f"in-process runner, {_duration(run_core_s)} of one core's time in all. Generated by `{command}`; "
             f"every number below comes from these runs. {drawn[0].upper() + drawn[1:]}", "",
             *verdict, "",
             "| class | runs | collisions | arrival | unreachable reported | min ID min / p5 / median (m) | final error median / p95 (m) | time / straight-line | rule penalties | static taken for moving | farthest ghost (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for cls, s in summary.items():
        lines.append(f"| {cls} | {s['runs']} | {s['collisions']} | "
                     f"{_f(s['arrival'] * 100 if s['arrival'] is not None else None, 1)}{' %' if s['arrival'] is not None else ''} | "
                     f"{_f(s['unreachable_reported'] * 100 if s['unreachable_reported'] is not None else None, 0)}"
                     f"{' %' if s['unreachable_reported'] is not None else ''} | "
                     f"{_f(s['min_id_min_m'])} / {_f(s['min_id_p5_m'])} / {_f(s['min_id_median_m'])} | "
                     f"{_f(s['final_error_median_m'])} / {_f(s['final_error_p95_m'])} | {_f(s['time_over_straight_median'])} | "
                     f"{_penalised(s)} | {s['static_for_moving_runs']} | {_f(s['ghost_max_m'])} |")
    failed = [r for r in rows if not r["success"]]
    lines += ["", f"## Runs that failed ({len(failed)})", ""]
    if failed:
        lines += ["Replay any of them with `sonarnav sim DIR/SCENARIO --out runs/replay`.", "",
                  "| run | class | speed (m/s) | GPS noise (m) | outcome | min ID (m) | how it ended | scenario |", "|---|---|---|---|---|---|---|---|"]
        lines += [f"| {r['run']} | {r['class']} | {r['speed_m_s']:.2f} | {r['gps_noise_m']:.2f} | {r['outcome']} | "
                  f"{_f(r['min_id_m'])} | {r['ended']}{_first_seen(r)} | `{r['scenario']}` |" for r in failed]
    else:
        lines.append("None.")
    if errors:
        lines += ["", f"## Runs that raised an error ({len(errors)})", "",
                  "They have no row above; `--resume` runs them again. Replay one with `sonarnav sim DIR/SCENARIO`.", ""]
        lines += [f"- run {run} (`{e['scenario']}`): `{e['error'].splitlines()[0]}`" for run, e in sorted(errors.items())]
    lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots] + [
        "", "Columns: `min ID` the minimum inoffensive distance (eq. 12, from the truth: below 0 is a collision); "
        "`final error` the distance from the goal at the end of the runs that arrived; `time / straight-line` the "
        "time to the goal over the straight distance at the commanded speed; `unreachable reported` the share of "
        "ring runs that ended by declaring the goal unreachable; `rule penalties` of the runs that met a vessel under "
        "the rules (head-on, crossing, overtaking), those the COLREG road test's scoring penalises: a turn to port of "
        "more than 15° for a vessel met head-on, given way to, or stood on for on our port side (rules 14, 15, 17(c); "
        "each run's `rule_penalties` in runs.json says which); `static taken for moving` the runs in which the "
        "planner took a track for moving while a pile or a wall was the nearest object to it, `farthest ghost` the "
        "farthest any track taken for moving got from the edge of every true object.", ""]
    return "\n".join(lines)


def plots(rows: list[dict], out: Path) -> list[str]:
    from .study import _plt

    plt = _plt()
    files = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ids = [r["min_id_m"] for r in rows if r["min_id_m"] is not None]
    axes[0].hist(ids, bins=30, color="tab:blue")
    axes[0].axvline(0.0, color="red", lw=1)
    axes[0].set(xlabel="minimum inoffensive distance (m)", ylabel="runs", title="Clearance (0: contact)")
    errs = [r["final_error_m"] for r in rows if r["reached_goal"]]
    axes[1].hist(errs, bins=30, color="tab:green")
    axes[1].axvline(0.5, color="grey", lw=1, ls="--")
    axes[1].set(xlabel="final error (m)", ylabel="runs", title="Final error of the arrivals")
    fig.tight_layout()
    fig.savefig(out / "distributions.png", dpi=110)
    plt.close(fig)
    files.append("distributions.png")
    fig, ax = plt.subplots(figsize=(11, 4))
    classes = _classes(rows)
    data = [[r["min_id_m"] for r in rows if r["class"] == c and r["min_id_m"] is not None] for c in classes]
    ax.boxplot(data, tick_labels=classes)
    ax.axhline(0.0, color="red", lw=1)
    ax.set(ylabel="minimum inoffensive distance (m)", title="Clearance per class")
    fig.tight_layout()
    fig.savefig(out / "clearance_per_class.png", dpi=110)
    plt.close(fig)
    files.append("clearance_per_class.png")
    return files


def run_study(out_dir: str, runs: int, seed: int = 1, classes: tuple[str, ...] = CLASSES,
              workers: int | None = None, ais: bool = True, base: str = BASE, draw_only: bool = False,
              cluster: str | None = None, resume: bool = False) -> dict:
    """The study: `runs` scenarios drawn from `seed` (the same seed, the same scenarios),
    each written to OUT/scenarios/ and run, on a local cluster of `workers` processes or on
    the Dask scheduler at `cluster`. Each run's row is on disk as it ends (OUT/done.jsonl):
    `resume` runs only those OUT does not hold yet. `draw_only`: the files only, none run (a
    run of a published study, to replay with `sonarnav sim FILE`)."""
    unknown = [c for c in classes if c not in CLASSES + (SPACE,)]
    if unknown or runs < 1:
        raise ValueError(f"{'unknown class ' + ', '.join(unknown) if unknown else '--runs must be at least 1'}; "
                         f"the classes are: {', '.join(CLASSES)}, and {SPACE} (the whole space, alone)")
    if SPACE in classes and len(classes) > 1:
        raise ValueError(f"{SPACE} draws from the whole space, every class in it: give it alone")
    out = Path(out_dir)
    # OUT's study is checked before anything is written: a refused resume changes nothing there
    stream = None if draw_only else Stream(out, {"study": "montecarlo", "seed": seed, "classes": list(classes),
                                                 "ais": ais, "base": base}, resume)
    (out / "scenarios").mkdir(parents=True, exist_ok=True)
    todo = []
    for i in range(runs):
        cls = classes[i % len(classes)]
        sc = draw_space(i, seed, ais) if cls == SPACE else draw(i, cls, seed, ais, base)
        (out / scenario_file(sc)).write_text(f"# sonarnav study montecarlo --seed {seed}: run {i}, class {cls}\n"
                                             + to_toml(to_dict(sc)))
        todo.append((i, cls, sc))
    if stream is None:
        print(f"sonarnav study montecarlo: wrote the {runs} scenario files of seed {seed} to {out}/scenarios",
              file=sys.stderr)
        return {"rows": [], "summary": {}}
    try:
        _run_pending(stream, todo, cluster, workers or min(runs, os.cpu_count() or 1))
    finally:
        stream.close()
    rows = [stream.rows[i] for i in range(runs) if i in stream.rows]
    errors = {i: e for i, e in stream.errors.items() if i < runs}
    if not rows:
        raise RuntimeError(f"every run raised an error; the first: {next(iter(errors.values()))['error']}")
    summary = summarise(rows)
    (out / "runs.json").write_text(json.dumps(rows, indent=2) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    write_csv(rows, out / "runs.csv")
    pngs = plots(rows, out)
    core_s = sum(stream.wall_s[r["run"]] for r in rows)
    (out / "report.md").write_text(report(rows, summary, {"seed": seed, "classes": classes, "ais": ais, "base": base},
                                          core_s, pngs, errors))
    print(f"wrote {out}/report.md, runs.csv, runs.json, summary.json and {len(pngs)} plots"
          + (f"; {len(errors)} runs raised an error (listed in the report; --resume runs them again)" if errors else ""),
          file=sys.stderr)
    return {"rows": rows, "summary": summary, "errors": errors}


def _run_pending(stream: Stream, todo: list[tuple[int, str, Scenario]], cluster: str | None, workers: int) -> None:
    """The runs `stream` does not hold yet, on the engine, each kept as it ends."""
    pending = [t for t in todo if t[0] not in stream.rows]
    total, held = len(todo), len(todo) - len(pending)
    with engine.client(cluster, workers) as c:
        where = f"the cluster at {cluster}" if cluster else "this machine"
        n = engine.worker_count(c)
        print(f"sonarnav study montecarlo: {len(pending)} runs{f' (of {total}; {held} held already)' if held else ''} "
              f"on {n} workers of {where}{' (none yet: the runs wait for the first to join)' if not n else ''}; "
              f"scenarios in {stream.out}/scenarios", file=sys.stderr, flush=True)
        t0, fresh = time.monotonic(), 0
        failures = sum(not r["success"] for r in stream.rows.values())
        token = f"{time.time_ns():x}"  # the scheduler knows each task by name: this study's own
        by_name = {f"montecarlo-{run}-{token}": (run, sc) for run, _, sc in pending}
        for d in engine.each_done(c, run_one, pending, list(by_name)):
            run, sc = by_name[d.name]
            stream.ended(run, d.value, d.wall_s, d.error, scenario_file(sc))
            fresh += 1
            failures += d.error is not None or not d.value["success"]
            _progress(held + fresh, total, t0, failures, fresh)
    sys.stderr.write("\n")
