"""The rules of the road (COLREGs 13-15): the encounter each vessel is, the side the planner
is asked to pass it on, and the built-in encounter scenarios run in process."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.services.shared.fan import FanGeometry
from sonarnav.services.planner import colregs
from sonarnav.services.planner.search import PlannerState, leads_deeper, path_points_m, plan
from sonarnav.services.planner.sides import passing_side
from sonarnav.services.planner.way import abeam_step, plan_clear_of
from sonarnav.services.planner.zones import Pose, Zone, inside_zone, swept_zones, swept_zones_clear_of
from sonarnav.tools.running import inproc, scenario

from helpers import assert_stood_on, crossing_from_port

NORTH = 0.0
OWN_V = (0.0, 0.8)  # the vehicle making 0.8 m/s north, at the origin


def classify(other_xy, other_v, **params):
    return colregs.classify((0.0, 0.0), NORTH, OWN_V, other_xy, other_v, colregs.ColregsParams(**params))


def test_closest_approach_and_its_time():
    d, t = colregs.closest_approach(np.array([10.0, 3.0]), np.array([-1.0, 0.0]))
    assert d == pytest.approx(3.0) and t == pytest.approx(10.0)
    d, t = colregs.closest_approach(np.array([-10.0, 3.0]), np.array([-1.0, 0.0]))  # going away: past
    assert t == 0.0 and d == pytest.approx(math.hypot(10, 3))


@pytest.mark.parametrize("other_xy, other_v, situation, side", [
    ((0.6, 30.0), (0.0, -1.0), colregs.HEAD_ON, colregs.PORT),  # reciprocal, nearly ahead
    ((20.0, 20.0), (-0.8, 0.0), colregs.GIVE_WAY, colregs.PORT),  # from starboard, on a collision course
    ((-20.0, 20.0), (0.8, 0.0), colregs.STAND_ON, 0),  # from port: it gives way to us
    ((0.3, 8.0), (0.0, 0.3), colregs.OVERTAKING, 0),  # slower, ahead, the same way
])
def test_each_clear_situation_and_the_side_it_asks_for(other_xy, other_v, situation, side):
    e = classify(other_xy, other_v)
    assert (e.situation, e.side) == (situation, side)
    assert e.cpa_m < 6.0 and e.tcpa_s > 0


def test_no_rule_without_a_risk_of_collision_or_for_something_drifting():
    assert classify((20.0, 20.0), (-0.8, 0.0)).situation  # the reference: a risk
    assert classify((20.0, 40.0), (-0.8, 0.0)).situation == ""  # it crosses far ahead of us: CPA 12 m
    assert classify((20.0, 20.0), (0.8, 0.0)).situation == ""  # going away
    assert classify((2.0, 10.0), (-0.1, 0.0)).situation == ""  # 0.1 m/s: drifting, not under way
    assert classify((20.0, 20.0), (-0.8, 0.0), enabled=False).situation == ""
    assert classify((20.0, 20.0), (-0.8, 0.0), risk_tcpa_s=10.0).situation == ""  # 25 s away


@pytest.mark.parametrize("centre, velocity, own_speed, crosses", [
    # (vehicle frame: the vehicle at the origin, its bow up)
    ((-0.2, 12.4), (0.2, -1.08), 0.26, False),  # whole-space run 43: 2 m to starboard of its course, 11 s off
    ((-0.2, 12.4), (0.2, -1.08), 1.0, True),  # with the way to cross in time
    ((2.0, 30.0), (0.0, -0.5), 0.5, True),  # far off and slow: time enough
    ((-0.5, 10.0), (0.0, -1.0), 0.3, True),  # already on its port side (to the left of its way)
    ((0.0, -10.0), (0.0, -1.0), 0.1, True),  # going away: not coming on
    ((0.5, 6.0), (0.0, -1.5), 0.8, False),  # close and fast: across its bow is where it will be
])
def test_a_vessels_bow_is_crossed_for_the_rules_side_only_with_time_to_spare(centre, velocity, own_speed, crosses):
    assert colregs.can_cross_ahead(centre, velocity, own_speed, 2.9) is crosses


def test_the_rules_situations_are_the_track_messages_choices():
    assert m.Track.__dataclass_fields__["encounter"].metadata["spec"].choices == colregs.SITUATIONS


def test_params_refuse_negatives():
    with pytest.raises(ValueError, match="risk_cpa_m"):
        colregs.ColregsParams(risk_cpa_m=-1.0)


GEOM = FanGeometry()


def _plan_side(zone_center, velocity_v, encounter, goal=(0.0, 25.0)):
    """A plan past a vessel's swept zone with the encounter's barrier: which side it passes."""
    zone = Zone(zone_center, (2.5, 2.5), core_semi_axes_m=(1.3, 1.3))
    zones = swept_zones_clear_of(zone, np.asarray(velocity_v), 10.0)
    barriers = colregs.rule_barriers(zone_center, velocity_v, encounter)
    p = plan(GEOM, PlannerState(), zones, Pose(0.0, 0.0, 0.0), np.array(goal), 1.3,
                  barriers=barriers)
    assert p.found
    return passing_side(path_points_m(GEOM, p), np.array(zone_center), 4.0), p


def test_giving_ways_barrier_runs_out_of_the_view_beyond_abeam_of_us():
    """Ending 60 m from a vessel 34 m off on our starboard bow, the bar ended inside the view,
    and a plan went round its far end at the sector's edge: across the vessel's bow, with a
    45-degree turn to port (Monte Carlo run 5)."""
    e = colregs.Encounter(colregs.GIVE_WAY, 3.0, 25.0, colregs.PORT)
    ((a, b),) = colregs.rule_barriers((33.8, 13.8), (-1.37, 0.0), e, length_m=60.0)
    assert a == pytest.approx((33.8, 13.8))
    assert b[1] == pytest.approx(13.8) and math.hypot(*b) > 2 * GEOM.max_range_m


def test_head_on_is_passed_port_to_port_where_the_shortest_way_is_starboard_to_starboard():
    e = colregs.Encounter(colregs.HEAD_ON, 0.6, 10.0, colregs.PORT)
    free, _ = _plan_side((0.8, 15.0), (0.0, -1.0), colregs.Encounter("", 0.8, 10.0, 0))
    ruled, _ = _plan_side((0.8, 15.0), (0.0, -1.0), e)
    assert free == colregs.STARBOARD and ruled == colregs.PORT


def test_giving_way_passes_astern_never_across_the_bow():
    """A vessel 35 degrees on the bow, heading west: the plan must not cross the line ahead
    of it (its course from where it is), so it goes round its stern, to the east. (The plan
    is in the sonar's view: a vessel nearer, whose stern is outside the sector, leaves no
    such way, and the planner then plans without the rule.)"""
    e = colregs.Encounter(colregs.GIVE_WAY, 0.5, 12.0, colregs.PORT)
    free, p = _plan_side((10.0, 14.0), (-0.8, 0.0), colregs.Encounter("", 0.5, 12.0, 0))
    path = path_points_m(GEOM, p)
    assert path[np.argmin(np.abs(path[:, 1] - 14.0))][0] < 2.0  # the shortest way: across its bow
    _, p = _plan_side((10.0, 14.0), (-0.8, 0.0), e)
    path = path_points_m(GEOM, p)
    crossing = path[np.argmin(np.abs(path[:, 1] - 14.0))]  # where the path crosses its track
    assert crossing[0] > 10.0  # east of where the vessel is now: astern of it


def _run(name, **colregs_params):
    sc = scenario.load(name)
    sc = replace(sc, planner=replace(sc.planner, colregs=replace(sc.planner.colregs, **colregs_params)))
    return inproc.run(sc).result


@pytest.mark.parametrize("name, situation, passed_on", [
    ("colregs-head-on", colregs.HEAD_ON, "port"),
    ("colregs-crossing", colregs.GIVE_WAY, "port"),
    ("colregs-overtaking", colregs.OVERTAKING, None),
])
def test_built_in_encounters_take_the_rules_side_with_a_safe_cpa(name, situation, passed_on):
    r = _run(name)
    assert r["reached_goal"] and not r["collided"]
    (enc,) = r["encounters"]
    assert enc["situation"] == situation
    if passed_on:
        assert enc["passed_on"] == passed_on
    # a protection radius of 2.5 m less the two radii (1.3 m) less a cut-in: over a metre
    assert enc["cpa_id_m"] > 1.0 and r["min_inoffensive_distance_m"] > 1.0


def test_without_the_rules_the_head_on_vessel_is_passed_starboard_to_starboard():
    """The reference for the test above: the side is the rules' doing, not the geometry's."""
    r = _run("colregs-head-on", enabled=False)
    assert r["encounters"][0]["passed_on"] == "starboard"


def test_crossing_from_starboard_is_given_way_astern():
    """We cross the vessel's track (y = 20 m) after it has gone by: it is west of us then."""
    sc = scenario.load("colregs-crossing")
    rows = []
    run = inproc.run(sc, taps={"sim/truth": lambda t: rows.append((t.y_m, t.x_m, t.obstacles[0].x_m))})
    assert not run.result["collided"]
    y, x, other_x = next(r for r in rows if r[0] >= 20.0)
    assert other_x < x - 2.0


@pytest.mark.parametrize("seed", [5, 7, 10])
def test_a_crossing_vessel_is_given_way_before_the_plan_goes_round_its_bow(seed):
    """colregs-crossing with other random draws: with the risk of collision judged at a CPA
    of 6 m, these three collided (-0.42 to -0.85 m; seeds 7 and 10 then ran west beside the
    vessel to the time limit, as a run over Zenoh did on CI). At 9 m off, the CPA was 6.4 m:
    no rule yet, and the plan went round the front of the vessel's swept zone, across its
    bow. Judged at 10 m, each passes astern (5.1-5.7 m clear on 2026-12-15)."""
    sc = replace(scenario.load("colregs-crossing"), seed=seed)
    r = inproc.run(sc).result
    assert r["reached_goal"] and not r["collided"], r["ended"]
    (enc,) = r["encounters"]
    assert enc["passed_on"] == "port" and enc["cpa_id_m"] > 3.0, enc


def _in_the_way():
    """A vessel's zone 3 m off our port bow, moving across our bow at 0.3 m/s: where its
    zone will be within 10 s covers the vehicle, where it is now does not."""
    zone = Zone((-2.0, 2.2), (2.5, 2.5), core_semi_axes_m=(1.3, 1.3))
    v = np.array([0.3, 0.0])
    assert any(inside_zone(np.zeros(2), z) for z in swept_zones(zone, v, 10.0))
    return zone, v, swept_zones_clear_of(zone, v, 10.0), swept_zones(zone, v, 30.0)


def test_in_a_vessels_way_the_plan_goes_to_the_nearest_place_clear_of_its_sweep():
    zone, v, cut, full = _in_the_way()
    assert any(inside_zone(np.zeros(2), z) for z in full) and not any(inside_zone(np.zeros(2), z) for z in cut)
    state = PlannerState()
    p = plan_clear_of(GEOM, state, cut, full, Pose(0.0, 0.0, 0.0), 1.3)
    assert p is not None and p.found and p.reason == m.CLEARING_WAY
    end = GEOM.pixel_to_vehicle(np.array([p.path_px[-1]]))[0]
    assert not any(inside_zone(end, z) for z in full)
    assert end[1] > 4.5 and abs(end[0]) < 2.0  # off its track by the nearest way: across, not along it
    assert p.state.plans == 1 and len(p.state.previous_waypoints) == len(p.waypoints_world_m)
    # the rules' side: out on the vessel's port side of its course (ahead of it, here)
    p = plan_clear_of(GEOM, PlannerState(), cut, full, Pose(0.0, 0.0, 0.0), 1.3,
                           sides=[(np.array(zone.center_m), v)])
    end = GEOM.pixel_to_vehicle(np.array([p.path_px[-1]]))[0]
    assert end[1] > zone.center_m[1]


def test_no_way_out_in_view_is_none_and_leaves_no_plan():
    zone, v, cut, full = _in_the_way()
    state = PlannerState()
    # on the vessel's starboard side of its course is behind us, out of the sonar's view
    assert plan_clear_of(GEOM, state, cut, full, Pose(0.0, 0.0, 0.0), 1.3,
                              sides=[(np.array(zone.center_m), -v)]) is None


def test_piles_that_drift_together_with_the_pose_estimate_are_not_vessels():
    """A settling GPS filter makes a whole row of piles seem to move at 0.3 m/s; a vessel
    among them is the one that moves against the rest (and one alone is judged against zero)."""
    drift = np.array([-0.3, 0.05])
    piles = [drift + d for d in ([0.02, 0.0], [-0.03, 0.01], [0.0, -0.02], [0.01, 0.03])]
    assert not colregs.under_way(piles, 0.2).any()
    assert colregs.under_way(piles + [np.array([0.0, -1.0])], 0.2).tolist() == [False] * 4 + [True]
    assert colregs.under_way([np.array([0.3, 0.0])], 0.2).tolist() == [True]
    assert colregs.under_way([np.array([0.1, 0.0])], 0.2).tolist() == [False]


def test_each_speed_is_against_the_median_of_the_others_as_one_by_one():
    """The vectorised speeds equal, bit for bit, the definition taken track by track
    (np.median of the others, ties and even counts included)."""
    def one_by_one(v):
        return np.array([np.hypot(*(v[i] - (np.median(np.delete(v, i, axis=0), axis=0) if len(v) > 1 else 0.0)))
                         for i in range(len(v))])

    rng = np.random.default_rng(3)
    for n in list(range(0, 14)) * 20:
        v = rng.normal(0.0, 0.3, (n, 2))
        if rng.random() < 0.5:
            v = np.round(v, 1)  # ties
        assert np.array_equal(colregs.speeds_against_scene(v), one_by_one(v).reshape(-1))


@pytest.mark.parametrize("run, cls, what", [
    (70, "overtaking", "the goal lies on the overtaken vessel's track: held there, the vehicle was run down at 62 s"),
    (54, "overtaking", "the overtaken vessel, abeam and out of view for 20 s, stopped counting as moving and was put "
                       "back where last seen; the boat turned for its goal across the vessel's track"),
    (1, "channel", "the channel's piles seemed to move with the settling estimate; taken for vessels, "
                   "their rules walled the goal off"),
    (166, "overtaking", "a vessel reporting 0.13 m/s by AIS stood still where last reported (at three of its "
                        "0.05 m/s sigmas, not moving) and ran down the boat waiting beside the goal it passed over"),
])
def test_monte_carlo_runs_that_once_failed(run, cls, what):
    from sonarnav.tools.studies import montecarlo

    r = inproc.run(montecarlo.draw(run, cls, 1)).result
    assert r["reached_goal"] and not r["collided"], what


def test_monte_carlo_berth_at_a_pile_that_once_failed():
    """Run 19 of the study as it was drawn while a berth was a pile (the class is a quay now):
    leaving it, waypoints carried to the world with the settling estimate led at the pile."""
    from pathlib import Path

    r = inproc.run(scenario.load(str(Path(__file__).parent / "fixtures" / "montecarlo-0019-berth-pile.toml"))).result
    assert r["reached_goal"] and not r["collided"]


def test_waypoints_that_lead_deeper_into_the_zone_the_vehicle_is_in_are_not_kept():
    """Inside a pile's zone (1.05 m from it, the zone 2.5 m): waypoints straight past it keep
    the distance; waypoints carried to the world with an estimate 0.7 m off lead at it."""
    pile = Zone((-1.05, 0.45), (2.5, 2.5), core_semi_axes_m=(0.9, 0.9))
    pose = Pose(0.0, 0.0, 0.0)
    assert not leads_deeper(np.array([[0.3, 1.3], [0.5, 2.6], [0.6, 3.9]]), [pile], pose)
    assert leads_deeper(np.array([[-0.6, 1.3], [-0.7, 2.6]]), [pile], pose)
    assert not leads_deeper(np.array([[-0.6, 1.3]]), [], pose)
    # and the plan leaves at once, rather than follow them for five plans
    state = PlannerState(previous_waypoints=np.array([[-0.6, 1.3], [-0.7, 2.6]]), previous_plan_id=1)
    p = plan(GEOM, state, [pile], pose, np.array([0.0, 20.0]), 1.3, leave_zones=True)
    assert p.found and p.reason == m.LEAVING_ZONE


def test_an_overtaken_vessel_stays_overtaken_abeam_until_clear():
    """Drawing ahead abeam of a slow vessel the CPA is past and no rule applies by it; its
    bow is still not to be crossed until the vehicle is `clear_m` from it."""
    overtaking = colregs.Encounter(colregs.OVERTAKING, 2.0, 5.0, 0)
    abeam = colregs.Encounter("", 3.0, 0.0, 0)  # past the CPA, 3 m off
    assert colregs.carried_on(overtaking, abeam, clear_m=12.0).situation == colregs.OVERTAKING
    assert colregs.carried_on(overtaking, colregs.Encounter("", 13.0, 0.0, 0), clear_m=12.0).situation == ""
    assert colregs.carried_on(overtaking, colregs.Encounter("", 11.0, 20.0, 0), clear_m=12.0).situation == ""
    assert colregs.carried_on(None, abeam, clear_m=12.0).situation == ""


def test_an_overtaken_vessels_bow_is_barred_for_its_way_ahead():
    """The barrier runs along its course from it, `bow_m` long: a plan crosses its
    track beyond that, never nearer (in the MC study, the boat cut in 1 m ahead of it)."""
    e = colregs.Encounter(colregs.OVERTAKING, 1.0, 20.0, 0)
    assert colregs.rule_barriers((0.0, 5.0), (0.0, 0.3), e) == []  # no length: no bar
    ((a, b),) = colregs.rule_barriers((0.0, 5.0), (0.0, 0.3), e, bow_m=12.0)
    assert a == (0.0, 5.0) and b == pytest.approx((0.0, 17.0))
    # a goal on its track within that is waited for beside it; beyond it, planned to across its bow
    zone = Zone((0.0, 5.0), (2.5, 2.5), core_semi_axes_m=(1.3, 1.3))
    zones = swept_zones_clear_of(zone, np.array([0.0, 0.3]), 10.0)
    near = plan(GEOM, PlannerState(), zones, Pose(0.0, 0.0, 0.0), np.array([0.0, 14.0]), 1.3,
                     approach=True, barriers=[(a, b)])
    far = plan(GEOM, PlannerState(), zones, Pose(0.0, 0.0, 0.0), np.array([0.0, 24.0]), 1.3,
                    approach=True, barriers=[(a, b)])
    assert near.found and near.reason == m.APPROACH_BLOCKED
    assert far.found and far.reason == ""
    crossing = path_points_m(GEOM, far)
    assert abs(crossing[np.argmin(np.abs(crossing[:, 0]))][1] - 5.0) > 12.0 or crossing[-1][1] > 17.0


def test_out_of_a_vessels_way_stays_on_the_side_of_its_course_the_vehicle_is_on():
    """A vessel coming up from astern-port on a course 2.3 m to port of us: the nearest way
    out of its sweep is across its course ahead of it; the way taken stays to starboard."""
    zone = Zone((-2.3, -3.0), (2.5, 2.5), core_semi_axes_m=(1.3, 1.3))
    v = np.array([0.0, 0.35])
    cut, full = swept_zones_clear_of(zone, v, 10.0), swept_zones(zone, v, 30.0)
    assert any(inside_zone(np.zeros(2), z) for z in full)
    port_of = lambda p: v[0] * (p[1] - zone.center_m[1]) - v[1] * (p[0] - zone.center_m[0])  # noqa: E731
    assert port_of(np.zeros(2)) < 0  # we are on its starboard side
    p = plan_clear_of(GEOM, PlannerState(), cut, full, Pose(0.0, 0.0, 0.0), 1.3,
                           stay_sides=[(np.array(zone.center_m), v)])
    assert p is not None and p.found
    assert all(port_of(q) < 0 for q in path_points_m(GEOM, p))


def test_out_of_the_way_of_a_vessel_coming_up_astern_is_a_step_abeam_outside_the_view():
    """A slow vessel coming up from dead astern, 0.8 m to starboard of our track: off its
    course is abeam to port, outside the sonar's ±60°; the nearest clear cell in view lies
    ahead of its bow. The step is square to its course, to clear of its sweep, and no
    further; a pile abeam there leaves the search in view."""
    zone = Zone((0.8, -2.5), (2.5, 2.5), core_semi_axes_m=(1.2, 1.2))
    v = np.array([0.0, 0.13])
    cut, full = swept_zones_clear_of(zone, v, 10.0), swept_zones(zone, v, 30.0)
    assert any(inside_zone(np.zeros(2), z) for z in full)
    state = PlannerState()
    p = plan_clear_of(GEOM, state, cut, full, Pose(0.0, 0.0, 0.0), 1.3, stay_sides=[(zone.center_m, v)])
    assert p is not None and p.found and p.reason == m.CLEARING_WAY and p.state.plans == 1
    end = p.waypoints_world_m[-1]
    assert end[0] < -1.6 and abs(end[1]) < 1e-9  # abeam to port, past the sweep's 2.5 m of the course
    assert not any(inside_zone(end, z) for z in full) and end[0] > -2.0  # clear, by the margin
    assert p.state.previous_waypoints is p.waypoints_world_m
    pile = Zone((-2.2, 0.0), (1.5, 1.5), core_semi_axes_m=(0.5, 0.5))
    p = plan_clear_of(GEOM, PlannerState(), cut + [pile], full, Pose(0.0, 0.0, 0.0), 1.3,
                           stay_sides=[(zone.center_m, v)])
    assert p is None or GEOM.pixel_to_vehicle(np.array([p.path_px[-1]]))[0][1] > 0.5  # in view, ahead
    # a vessel we draw away from (it is astern, going astern) asks for no step
    assert abeam_step(cut, full, [], [(zone.center_m, -v)], GEOM.resolution_m) is None


def test_no_step_abeam_where_the_side_of_a_far_vessels_course_is_in_doubt():
    """A vessel met head-on 13.7 m off, its course estimated 4 degrees off: by the estimate
    its course passes 1.1 m to our port, in truth to our starboard. That far, a course known
    to 0.1 rad leaves the side in doubt: no step, the search in view chooses."""
    centre, v = np.array([-0.15, 13.65]), np.array([-0.1, -1.43])
    zone = Zone(tuple(centre), (2.5, 2.5), core_semi_axes_m=(1.5, 1.5))
    full = swept_zones(zone, v, 30.0)
    assert abeam_step([zone], full, [(centre, v)], [], GEOM.resolution_m) is None
    near, v = np.array([-1.1, 3.0]), np.array([0.0, -1.43])  # 1.1 m to port of its course, 3 m off: a step
    step = abeam_step([], swept_zones(replace_centre(zone, near), v, 30.0), [(near, v)], [],
                           GEOM.resolution_m)
    assert step is not None and step[-1][0] > 1.3  # away from its course, to starboard of ours


def test_on_the_course_of_a_vessel_coming_up_astern_the_step_is_to_starboard():
    """Whole-space run 220: dead on the course of a vessel coming up from astern, with no
    side to keep, the search in view led ahead along its course. The step is to starboard,
    the same side from ping to ping."""
    zone = Zone((0.2, -8.0), (2.5, 2.5), core_semi_axes_m=(1.2, 1.2))
    v = np.array([0.0, 1.1])
    step = abeam_step([], swept_zones(zone, v, 30.0), [], [(zone.center_m, v)], GEOM.resolution_m)
    assert step is not None and step[-1][0] > 2.0 and abs(step[-1][1]) < 1e-9


@pytest.mark.parametrize("own_speed, radius, least, most", [
    (0.22, 2.9, 20.0, 25.0),  # whole-space run 220: longer than the 10 s horizon
    (1.0, 2.9, 5.0, 10.0),  # a boat at speed: within it
    (0.0, 2.9, 20.0, 30.0),  # just slowed: taken at 0.2 m/s
])
def test_a_slow_vehicle_needs_longer_to_step_out_of_a_vessels_way(own_speed, radius, least, most):
    assert least <= colregs.time_to_step_clear(own_speed, radius) <= most


@pytest.mark.parametrize("centre, velocity, astern", [
    ((1.0, -10.0), (0.0, 1.0), True),  # dead astern, coming up
    ((8.0, -6.0), (-0.7, 0.7), True),  # on the starboard quarter, closing
    ((1.0, -10.0), (0.0, -1.0), False),  # astern, drawing away
    ((8.0, 2.0), (-1.0, 0.0), False),  # abeam, forward of 22.5° abaft it: crossing
])
def test_a_vessel_coming_up_from_astern(centre, velocity, astern):
    from sonarnav.services.planner.scene import _from_astern

    assert _from_astern(centre, velocity) is astern


def test_the_side_a_vessel_is_passed_on_is_chosen_when_the_encounter_begins_and_kept():
    """Whole-space run 43: met head-on 2 m to starboard of its course, 11 s off at 0.26 m/s,
    the rules' side is out of reach across its bow: passed on the side the vehicle is on
    (0), and so for as long as the encounter lasts; one that began with time to spare keeps
    the rules' side as it comes on."""
    from sonarnav.services.planner.scene import _side_kept
    from sonarnav.services.tracking.core import Track

    pose = Pose(0.0, 0.0, 0.0)
    vessel = Track(1, np.array([-0.2, 12.4, 0.2, -1.08]), np.eye(4), 0.0, (0.6, 0.6), (2.9, 2.9), 0.0, 0.0,
                   np.array([-0.2, 12.4]))
    now = colregs.Encounter(colregs.HEAD_ON, 1.0, 11.0, colregs.PORT)
    slow, fast = np.array([0.0, 0.26]), np.array([0.0, 1.0])
    assert _side_kept(None, now, vessel, pose, slow).side == 0
    assert _side_kept(None, now, vessel, pose, fast).side == colregs.PORT
    began_in_time = colregs.Encounter(colregs.HEAD_ON, 1.0, 30.0, colregs.PORT)
    assert _side_kept(began_in_time, now, vessel, pose, slow).side == colregs.PORT
    began_late = colregs.Encounter(colregs.HEAD_ON, 1.0, 12.0, 0)
    assert _side_kept(began_late, now, vessel, pose, fast).side == 0


def replace_centre(zone, centre):
    from dataclasses import replace

    return replace(zone, center_m=tuple(centre))


HEAD_ON_E = colregs.Encounter(colregs.HEAD_ON, 0.5, 20.0, colregs.PORT)


@pytest.mark.parametrize("previous, now, held", [
    # turning to starboard for it takes it out of the head-on sector: still head-on
    (HEAD_ON_E, colregs.Encounter(colregs.STAND_ON, 1.5, 15.0, 0, True, 0.4), colregs.HEAD_ON),
    (HEAD_ON_E, colregs.Encounter(colregs.GIVE_WAY, 1.5, 15.0, colregs.PORT), colregs.HEAD_ON),
    # given way to, it stays so when our turn brings it onto our bow
    (colregs.Encounter(colregs.GIVE_WAY, 3.0, 20.0, colregs.PORT), colregs.Encounter(colregs.HEAD_ON, 3.0, 15.0, colregs.PORT),
     colregs.GIVE_WAY),
    # no risk any more: the encounter is over
    (HEAD_ON_E, colregs.Encounter("", 12.0, 0.0, 0), ""),
    (None, colregs.Encounter(colregs.STAND_ON, 1.5, 15.0, 0), colregs.STAND_ON),
])
def test_head_on_and_giving_way_hold_while_the_risk_lasts(previous, now, held):
    e = colregs.carried_on(previous, now)
    assert e.situation == held
    assert (e.cpa_m, e.tcpa_s) == (now.cpa_m, now.tcpa_s)
    assert not (held == colregs.HEAD_ON and e.acting)


@pytest.mark.parametrize("vehicle_x, line_x", [
    (0.0, -1.5),  # on its track: a line 1.5 m to our port
    (-0.5, -2.0),  # half a metre to port of it: the same, from where we are
    (3.0, 0.0),  # well to starboard of its track: the track itself
])
def test_head_on_bars_the_side_of_its_track_to_port_of_us(vehicle_x, line_x):
    """A vessel 30 m ahead, coming south on x = 0; the vehicle at (vehicle_x, 0): besides the
    bar across our port side at the vessel, a line along its course to past us."""
    across, joint, line = colregs.rule_barriers((-vehicle_x, 30.0), (0.0, -1.0), HEAD_ON_E, length_m=60.0)
    assert across[0] == pytest.approx((-vehicle_x, 30.0)) and across[1][0] < -50.0
    assert line[0] == pytest.approx((line_x - vehicle_x, 30.0)) and line[1] == pytest.approx((line_x - vehicle_x, -30.0))
    assert joint == (across[0], line[0])


def test_on_a_head_on_vessels_track_the_plan_steps_to_starboard_of_it_for_a_goal_on_it():
    """The goal on its track, 12 m ahead of a vessel 20 m off: its sweep covers the goal, and
    the plan goes as near as it can, on our starboard side of the track, not its port."""
    zone = Zone((0.2, 20.0), (2.5, 2.5), core_semi_axes_m=(1.3, 1.3))
    v = np.array([0.0, -1.0])
    zones = swept_zones_clear_of(zone, v, 10.0)

    def end_of_approach(barriers):
        p = plan(GEOM, PlannerState(), zones, Pose(0.0, 0.0, 0.0), np.array([0.0, 12.0]), 1.3,
                 barriers=barriers, approach=True)
        assert p.found and p.reason == m.APPROACH_BLOCKED
        return path_points_m(GEOM, p)[-1]

    across_only = colregs.rule_barriers((0.2, 20.0), v, HEAD_ON_E)[:1]
    assert end_of_approach(across_only)[0] < 0.2 - 2.5  # the reference: to port of its track
    assert end_of_approach(colregs.rule_barriers((0.2, 20.0), v, HEAD_ON_E))[0] > 0.2 + 2.5


# Rule 17: a vessel crossing from our port is the give-way vessel; we stand on, then act.

def test_standing_on_the_vehicle_acts_once_the_closest_approach_is_near_in_time():
    far = classify((-20.0, 22.0), (0.8, 0.0))  # its CPA 25 s off: it may still give way
    near = classify((-12.0, 14.0), (0.8, 0.0))  # 15 s off
    assert (far.situation, far.acting) == (colregs.STAND_ON, False)
    assert (near.situation, near.acting, near.way_m_s) == (colregs.STAND_ON, True, pytest.approx(0.8))
    assert not classify((-12.0, 14.0), (0.8, 0.0), stand_on_act_s=10.0).acting
    assert not classify((20.0, 20.0), (-0.8, 0.0)).acting  # giving way is another matter


ACTING = colregs.Encounter(colregs.STAND_ON, 2.0, 12.0, 0, True, 0.8)


@pytest.mark.parametrize("previous, now, going_on, acting", [
    # stopped, the vessel crossing ahead is no risk to the vehicle at rest; going on, it would be
    (ACTING, colregs.Encounter("", 11.0, 8.0, 0), colregs.Encounter(colregs.STAND_ON, 2.0, 9.0, 0, True, 0.8), True),
    # going on would pass clear of it: the vehicle goes on
    (ACTING, colregs.Encounter("", 11.0, 8.0, 0), colregs.Encounter("", 11.0, 8.0, 0), False),
    # past our bow, it is on our starboard side: no longer ours to stand on for
    (ACTING, colregs.Encounter("", 6.0, 0.0, 0), colregs.Encounter(colregs.GIVE_WAY, 3.0, 4.0, colregs.PORT), False),
    # never acted: nothing to carry on
    (None, colregs.Encounter("", 11.0, 8.0, 0), colregs.Encounter(colregs.STAND_ON, 2.0, 9.0, 0, True, 0.8), False),
    (replace(ACTING, acting=False), colregs.Encounter("", 11.0, 8.0, 0),
     colregs.Encounter(colregs.STAND_ON, 2.0, 9.0, 0, True, 0.8), False),
])
def test_acting_goes_on_while_going_on_would_meet_the_vessel(previous, now, going_on, acting):
    e = colregs.still_acting(previous, now, going_on)
    assert e.acting == acting
    if acting:
        assert (e.situation, e.way_m_s, e.cpa_m) == (colregs.STAND_ON, previous.way_m_s, now.cpa_m)
    else:
        assert e == now


@pytest.mark.parametrize("yet_to_cross, acting", [
    # stopped for it, the vessel still on our port bow coming across: going on would put us
    # abaft its beam, and the way round its stern would be a turn to port
    (True, True),
    # it has crossed our course: its stern is on our starboard bow, and the vehicle goes on
    (False, False),
])
def test_acting_goes_on_while_a_vessel_we_would_come_up_astern_of_has_yet_to_cross(yet_to_cross, acting):
    astern_of_it = colregs.Encounter(colregs.OVERTAKING, 5.4, 13.0, 0)
    e = colregs.still_acting(ACTING, colregs.Encounter("", 7.3, 0.0, 0), astern_of_it, yet_to_cross=yet_to_cross)
    assert e.acting == acting and e.situation == (colregs.STAND_ON if acting else "")


@pytest.mark.parametrize("position, velocity, expected_s", [
    ((-2.8, 6.9), (0.354, 0.354), 2.8 / 0.354),  # on our port bow, coming across: crosses 9.7 m ahead
    ((2.8, 6.9), (0.354, 0.354), None),  # on our starboard side: it has crossed
    ((-2.8, 6.9), (-0.354, 0.354), None),  # on our port side, going away to port
    ((-2.8, 6.9), (0.0, -0.5), None),  # coming down our port side, not across
    ((-8.0, 2.0), (0.5, -0.5), None),  # crossing our course astern of us
])
def test_when_a_vessel_on_our_port_side_crosses_our_course_ahead(position, velocity, expected_s):
    t = colregs.crossing_ahead_s(position, velocity)
    assert t == (None if expected_s is None else pytest.approx(expected_s))


@pytest.mark.parametrize("velocity, own_m_s, expected", [
    ((0.0, 0.25), 0.5, True),  # overtaken at half our speed
    ((0.0, 0.167), 0.33, True),  # at half our speed, slowly: overtaken all the same
    ((0.129, 0.483), 0.5, False),  # converging from our port at our own speed, 15° off our course
    ((0.0, 0.47), 0.5, False),  # gaining 0.03 m/s: a chase
    ((0.0, 0.25), 0.0, False),  # stopped: no way at all
])
def test_whether_the_vehicle_gains_on_a_vessel_enough_to_go_round_its_bow(velocity, own_m_s, expected):
    assert colregs.can_draw_ahead(velocity, own_m_s) is expected


def test_acting_for_a_stand_on_vessel_bars_its_track_both_ahead_and_astern():
    """Not across its bow, nor round its stern: for a vessel on our port that is a turn to
    port (rule 17(c))."""
    ((a, b),) = colregs.rule_barriers((-6.0, 12.0), (0.8, 0.0), ACTING, length_m=60.0)
    beyond = 60.0 + math.hypot(6.0, 12.0)  # 60 m beyond abeam of us, out of the view, either way
    assert a == pytest.approx((-6.0 - beyond, 12.0)) and b == pytest.approx((-6.0 + beyond, 12.0))
    assert colregs.rule_barriers((-6.0, 12.0), (0.8, 0.0), replace(ACTING, acting=False)) == []


def test_the_built_in_stand_on_vessel_is_let_cross_ahead():
    rows = []
    run = inproc.run(scenario.load("colregs-stand-on"),
                     taps={"sim/truth": lambda t: rows.append((t.y_m, t.x_m, t.obstacles[0].x_m))})
    assert_stood_on(run.result)
    y, x, other_x = next(r for r in rows if r[0] >= 16.0)  # where we cross its track, it is past
    assert other_x > x + 2.0


# Speeds and courses (east is square across our bow) whose collision course the sonar sees:
# the bearing of a collision course stays as it is, and these stay inside the ±60° sector.
# With AIS, also those that come from outside it.
@pytest.mark.parametrize("speed_m_s, course_deg, ais", [
    (0.3, 70, False), (0.3, 90, False), (0.3, 135, False), (0.55, 90, False), (0.55, 115, False),
    (0.8, 115, False), (0.8, 135, False),
    (0.3, 90, True), (0.55, 70, True), (0.8, 70, True), (0.8, 90, True), (1.2, 70, True), (1.2, 90, True),
    (1.2, 115, True), (1.2, 135, True),
])
def test_a_vessel_crossing_from_port_is_stood_on_for_and_let_cross(speed_m_s, course_deg, ais):
    sc = scenario.parse(crossing_from_port(speed_m_s, course_deg, ais), "crossing-from-port")
    assert_stood_on(inproc.run(sc).result)
