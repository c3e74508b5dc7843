"""Scenarios through the deterministic single-process runner: the same service shells and
cores, driven by the boat's runtime on an in-memory transport and one simulated clock."""

import math

import pytest

from sonarnav.tools.running import inproc, scenario


@pytest.fixture(scope="module")
def static_run():
    return inproc.run("paper-static")


def test_paper_static_reaches_the_goal_without_collision(static_run):
    r = static_run.result
    assert r["reached_goal"] and r["final_position_error_m"] < 0.5
    assert not r["collided"] and r["min_inoffensive_distance_m"] > 2.0  # 3.5 m zone - 1 m of radii - cut-in
    assert 80 < r["time_to_goal_s"] < 120  # the paper: about 95 s
    assert 20 < abs(r["heading_at_26s_deg"]) < 35  # the paper: 27.3 deg at 26 s, avoiding
    assert r["max_abs_heading_deg"] < 60


def test_paper_static_exercises_the_no_path_branch(static_run):
    """Inside the protection circle (Fig. 4c) the planner finds no path and re-publishes the
    previous waypoints, which guidance keeps following."""
    r = static_run.result
    assert r["no_path_replans"] >= 3 and set(r["no_path_reasons"]) == {"start_blocked"}
    paths = static_run.paths
    for before, after in zip(paths, paths[1:]):
        if not after.path_found:
            assert after.plan_id == (before.plan_id)
            assert (after.waypoints_world_m == before.waypoints_world_m).all()


def test_line_of_sight_smoothing_steadies_the_heading(static_run):
    """The paper's 45-degree steps are taken in the vehicle frame, so the first waypoints
    swing with the vehicle's own heading; smoothing the path removes that swing and, with
    it, most of the excursions into the protection circle."""
    from dataclasses import replace

    base = scenario.load("paper-static")
    smooth = inproc.run(replace(base, planner=replace(base.planner, smooth_path=True))).result
    raw = static_run.result
    assert smooth["reached_goal"] and not smooth["collided"]
    assert smooth["max_abs_heading_deg"] < raw["max_abs_heading_deg"] - 10
    assert smooth["no_path_replans"] < raw["no_path_replans"]
    assert smooth["time_to_goal_s"] < raw["time_to_goal_s"]


def test_deterministic():
    a = inproc.run("paper-static", time_limit_s=30.0).evaluation.trace
    b = inproc.run("paper-static", time_limit_s=30.0).evaluation.trace
    assert a == b


def test_start_inside_a_protection_zone_follows_previous_waypoints():
    """A second obstacle appears 2 m ahead once the vehicle is under way: it starts inside
    that zone, finds no path, carries on along the previous waypoints, and gets out."""
    base = scenario.load("paper-static")
    from dataclasses import replace
    from sonarnav.services.plant.core import ObstacleSpec

    # an obstacle that moves into place 2.5 m ahead of the vehicle's route and stays there
    popup = ObstacleSpec(x_m=12.0, y_m=8.0, radius_m=0.3, vx_m_s=-1.0, stop_x_m=1.0, stop_y_m=8.0)
    sc = replace(base, obstacles=(popup,), mission=replace(base.mission, goal_m=(0.0, 20.0)))
    run = inproc.run(sc)
    r = run.result
    assert r["no_path_replans"] >= 1
    assert not r["collided"]
    assert r["reached_goal"]


@pytest.mark.parametrize("name", [n for n in scenario.builtin_names() if n != "paper-static"])
def test_every_builtin_scenario_ends_well(name):
    run = inproc.run(name)
    r = run.result
    assert not r["collided"], f"{name}: collision at {r['collision_time_s']} s"
    assert r["outcome"] == "arrived" and r["reached_goal"], r
    if name.startswith("tank-"):
        drift = max(math.hypot(t[1] - t[4], t[2] - t[5]) for t in run.evaluation.trace if not math.isnan(t[4]))
        if name == "tank-straight":
            assert drift < 0.1  # §6.5: the straight run did not drift
        else:
            assert drift > 0.15  # turning to avoid, the lift force drifts it off the estimate (Fig. 15)


def berth(leave: bool, time_limit_s: float):
    """harbour-shallow's water and sonar, the vehicle at a berth: a pile 1.56 m off its
    starboard bow, inside the pile's 2.5 m protection zone, the goal 20 m ahead."""
    from dataclasses import replace

    from sonarnav.services.plant.core import ObstacleSpec

    base = scenario.load("harbour-shallow")
    return replace(base, name="berth", time_limit_s=time_limit_s,
                   obstacles=(ObstacleSpec(x_m=1.2, y_m=1.0, radius_m=0.5),),
                   mission=replace(base.mission, goal_m=(0.0, 20.0)),
                   planner=replace(base.planner, leave_zones=leave))


def test_leaving_a_berth_inside_a_protection_zone():
    stuck = inproc.run(berth(leave=False, time_limit_s=20.0)).result
    assert stuck["outcome"] == "time_limit" and stuck["final_position_error_m"] > 19.0  # the paper's planner: no path
    assert set(stuck["no_path_reasons"]) == {"start_blocked"}
    r = inproc.run(berth(leave=True, time_limit_s=200.0)).result
    assert r["reached_goal"] and not r["collided"], r
    assert r["min_inoffensive_distance_m"] > 0.0  # never within the pile's radius plus the vehicle's
    assert r["slowed_for"].get("clearance", 0) > 0  # it left the berth slowly


def test_leaving_from_between_two_piles():
    """A berth between two piles 1.2 m off either beam: the vehicle starts inside both zones."""
    from dataclasses import replace

    from sonarnav.services.plant.core import ObstacleSpec

    sc = berth(leave=True, time_limit_s=200.0)
    sc = replace(sc, name="between", obstacles=(ObstacleSpec(x_m=-1.2, y_m=0.3, radius_m=0.4),
                                                ObstacleSpec(x_m=1.2, y_m=0.3, radius_m=0.4)))
    r = inproc.run(sc).result
    assert r["reached_goal"] and not r["collided"], r["ended"]
    assert r["min_inoffensive_distance_m"] > 0.0


def noisy_gps(noise_m: float, surge_ref: int, report_sigma: bool = True):
    """harbour-shallow (four piles, the realistic sonar) with a GPS of `noise_m` sigma per axis."""
    from dataclasses import replace

    base = scenario.load("harbour-shallow")
    return replace(base, name=f"gps-{noise_m}-{surge_ref}",
                   sensors=replace(base.sensors, gps_noise_m=noise_m, report_gps_sigma=report_sigma),
                   mission=replace(base.mission, surge_ref=surge_ref))


@pytest.mark.parametrize("surge_ref", [22, 50, 100])  # 0.22, 0.5 and 1 m/s
def test_a_metre_of_gps_noise_still_arrives_inside_the_hit_radius(surge_ref):
    # the Kalman filter and the slowed final approach: before them, 2.5 m short with the
    # paper's gain blend and the slip radius taking the estimate's jitter for a pass
    r = inproc.run(noisy_gps(1.0, surge_ref)).result
    assert not r["collided"], r
    assert r["outcome"] == "arrived" and r["arrived_by"] == "hit_radius"
    assert r["reached_goal"] and r["final_position_error_m"] <= 0.5, r["ended"]  # they agree
    assert r["slowed_for"]["approach"] > 0


def test_a_receiver_that_reports_no_error_uses_the_configured_sigma():
    r = inproc.run(noisy_gps(0.3, 22, report_sigma=False)).result
    assert r["reached_goal"] and not r["collided"], r["ended"]
    assert r["estimate_error_m"] < 0.3


def ring_around_the_goal():
    """harbour-shallow's water and sonar, the goal 20 m ahead inside a ring of twelve piles
    (3 m from it, 1.6 m apart): their 2.5 m protection zones close the ring."""
    from dataclasses import replace

    from sonarnav.services.plant.core import ObstacleSpec

    base = scenario.load("harbour-shallow")
    ring = tuple(ObstacleSpec(x_m=round(3.0 * math.sin(2 * math.pi * k / 12), 3),
                              y_m=round(20.0 + 3.0 * math.cos(2 * math.pi * k / 12), 3), radius_m=0.4)
                 for k in range(12))
    return replace(base, name="ring", time_limit_s=250.0, obstacles=ring,
                   mission=replace(base.mission, goal_m=(0.0, 20.0)))


def test_a_goal_inside_a_ring_of_piles_is_reported_unreachable_and_the_vehicle_holds_clear():
    run = inproc.run(ring_around_the_goal())
    r = run.result
    assert not r["collided"] and r["min_inoffensive_distance_m"] > 0.3, r
    assert r["outcome"] == "goal_unreachable" and not r["reached_goal"], r["ended"]
    assert "goal_unreachable" in r["guidance_states"]
    # it went as near as is safe first (the ring's zones reach 5.5 m from the goal), then held
    assert 3.4 < r["final_position_error_m"] < 7.0, r["ended"]
    flagged = [p for p in run.paths if p.goal_unreachable]
    assert flagged and flagged[0].stamp_s > 60.0
    # it holds at one place, not orbiting a nearest point that moves with the view
    end = run.evaluation.trace[-1]
    after = [t for t in run.evaluation.trace if t[0] >= r["goal_unreachable_at_s"]]
    assert max(math.hypot(t[1] - end[1], t[2] - end[2]) for t in after) < 1.0


def test_a_channel_its_zones_close_is_passed_through_on_full_zones():
    """Monte Carlo run 113: rows of piles 8 m apart with a pile in the fairway, whose 2.5 m
    zones may close the channel as they are first seen; the goal beyond it. As over Zenoh
    (test_harbour), the vehicle finds the way through on full zones: any plans that approach
    a goal out of reach give way to plans to the goal, none narrowed, and the goal is never
    declared unreachable. (Narrowed zones: run 439 below, and test_planner.)"""
    from sonarnav.schemas.messages import APPROACH_UNREACHABLE, NARROW_PASSAGE
    from sonarnav.tools.studies import montecarlo

    sc = montecarlo.draw(113, "channel", 1)
    assert sc.planner.narrow_passages  # the default
    run = inproc.run(sc)
    r = run.result
    assert r["outcome"] == "arrived" and r["reached_goal"] and not r["collided"], r["ended"]
    assert r["min_inoffensive_distance_m"] > 0.3
    held = [p for p in run.paths if p.reason == APPROACH_UNREACHABLE]
    assert run.paths[-1].reason == "" and all(p.stamp_s < run.paths[-1].stamp_s for p in held)
    assert NARROW_PASSAGE not in r["plan_reasons"] and sum(r["plan_reasons"].values()) == len(run.paths)
    assert not any(p.goal_unreachable for p in run.paths)


def test_a_ring_whose_gap_closed_with_its_goal_out_of_view_is_reported_unreachable():
    """Monte Carlo run 439: twelve piles round the goal, one seen late. Squeezing, the planner
    planned through the gap that pile left, which cleared the evidence; the gap closed, and
    beside the ring the goal lay mostly outside the sonar's sector, so no new evidence came,
    and the vehicle went round the ring to the time limit. What stands still, seen facing the
    goal, now walls it off: the goal is reported unreachable, and nothing is touched."""
    from sonarnav.schemas.messages import NARROW_PASSAGE
    from sonarnav.tools.studies import montecarlo

    sc = montecarlo.draw(439, "unreachable", 1)
    assert sc.planner.narrow_passages  # the default
    run = inproc.run(sc)
    r = run.result
    assert not r["collided"] and r["min_inoffensive_distance_m"] > 0.3, r
    assert r["outcome"] == "goal_unreachable" and not r["reached_goal"], r["ended"]
    assert r["plan_reasons"].get(NARROW_PASSAGE, 0) >= 1  # it did squeeze first


def test_an_arrival_undone_is_no_arrival_until_the_vehicle_arrives_again():
    """Guidance leaves a goal on a vessel's track to get out of its way: the run does not end
    on the first arrival (3 s after it, with the vessel bearing down), but on the one that holds."""
    from sonarnav.schemas import messages as m
    from sonarnav.tools.running import sim

    ev = sim.Evaluation()
    for t, state in ((10.0, "arrived"), (11.0, "tracking"), (12.0, "tracking"), (20.0, "arrived"), (21.0, "arrived")):
        ev.on_guidance(m.GuidanceCommand(stamp_s=t, surge_ref=0, head_ref=0, state=state))
    assert ev.arrived_at_s == 20.0 and ev.arrivals_undone == 1
