"""The re-planner (paper §3 steps 7-12) on the 500×866 sonar view."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sonarnav.services.shared.fan import FanGeometry
from sonarnav.schemas.messages import (APPROACH_BLOCKED, APPROACH_UNREACHABLE, GOAL_BLOCKED, LEAVING_ZONE,
                                       NARROW_PASSAGE, START_BLOCKED, UNREACHABLE)
from sonarnav.services.shared.geometry import vehicle_to_world
from sonarnav.services.planner.memory import ObstacleMemory, restore_record, state_record
from sonarnav.services.planner.reach import GoalVerdict, Reachability
from sonarnav.services.planner.search import (APPROACH_TOLERANCE_M, PlannerState, free_space, goal_in_view, judge_goal,
                                              nearest_reachable, path_points_m, plan, resample_path)
from sonarnav.services.planner.sides import passing_side, passing_sides_of, plan_with_commitment
from sonarnav.services.planner.zones import (Pose, Zone, clearance, inside_zone, narrowed, swept_zones,
                                             swept_zones_clear_of, turned, zones_to_leave)

GEOM = FanGeometry()
PAPER_ZONE = Zone((0.0, 10.0), (3.5, 3.5))  # the obstacle of §4.4, 10 m ahead, r_pro 3.5 m


def test_view_shape_and_origin():
    assert GEOM.shape == (500, 866)
    assert GEOM.origin_px == (499, 433)
    xy = GEOM.pixel_to_vehicle(np.array([0, 433]))
    assert xy[1] == pytest.approx(29.97)
    np.testing.assert_allclose(GEOM.vehicle_to_pixel(GEOM.pixel_to_vehicle(np.array([123, 456]))), [123, 456])


def test_fan_mask_is_the_sector():
    m = GEOM.mask
    assert m[499, 433] and m[0, 433]  # the sonar and the far end of the centre line
    assert not m[0, 0] and not m[499, 0]  # the corners are outside 30 m / 60 deg
    area = m.sum() * GEOM.resolution_m ** 2
    assert area == pytest.approx(math.pi * 30 ** 2 / 3, rel=0.01)  # a 120-degree sector


def test_zone_is_blocked_to_its_radius():
    free = free_space(GEOM, [PAPER_ZONE])
    rows, cols = np.nonzero(free == 0)
    xy = GEOM.pixel_to_vehicle(np.column_stack([rows, cols]))
    inside_fan = GEOM.mask[rows, cols] == 1
    d = np.hypot(xy[inside_fan, 0], xy[inside_fan, 1] - 10.0)
    assert d.max() <= 3.5 + 1.5 * GEOM.resolution_m  # conservative by at most 1.5 px (rasterising)
    cells = GEOM.pixel_to_vehicle(np.argwhere(GEOM.mask == 1))
    within = np.hypot(cells[:, 0], cells[:, 1] - 10.0) <= 3.5
    rc = np.argwhere(GEOM.mask == 1)[within]
    assert not free[rc[:, 0], rc[:, 1]].any()  # every cell centre within 3.5 m is blocked


def test_paper_static_first_plan_goes_around():
    state = PlannerState()
    p = plan(GEOM, state, [PAPER_ZONE], Pose(0, 0, 0), np.array([0.0, 20.0]), 1.3)
    assert p.found and p.goal_px == (166, 433)
    # Golden figures (Nav2 style) of the 8-neighbour search on this view; a change here is a
    # change of the algorithm, to be explained.
    assert p.expanded == pytest.approx(11890, rel=0.02)
    pts = GEOM.pixel_to_vehicle(p.path_px)
    clearance = np.hypot(pts[:, 0], pts[:, 1] - 10.0)
    assert clearance.min() > 3.5
    assert p.path_length_m == pytest.approx(21.25, abs=0.25)  # around a 3.5 m circle: 2*sqrt(10^2-3.5^2)... + arc
    spacing = np.hypot(*np.diff(np.vstack([[0, 0], p.waypoints_world_m]), axis=0).T)
    assert np.all(spacing[:-1] == pytest.approx(1.3, abs=0.15))
    assert np.allclose(p.waypoints_world_m[-1], [0.0, 20.0], atol=0.07)  # the goal is the last waypoint


def test_no_path_keeps_previous_waypoints():
    state = PlannerState()
    first = plan(GEOM, state, [PAPER_ZONE], Pose(0, 0, 0), np.array([0.0, 20.0]), 1.3)
    inside = plan(GEOM, first.state, [Zone((0.5, 1.0), (3.5, 3.5))], Pose(0.2, 7.0, 0.3),
                       np.array([0.0, 20.0]), 1.3)
    assert not inside.found and inside.reason == START_BLOCKED
    np.testing.assert_array_equal(inside.waypoints_world_m, first.waypoints_world_m)
    assert inside.plan_id == first.plan_id
    assert inside.state.no_path == 1 and state.plans == 0  # what it was given is left as it was


def test_goal_blocked_and_unreachable_answer_fast():
    state = PlannerState()
    p = plan(GEOM, state, [Zone((0.0, 20.0), (2.0, 2.0))], Pose(0, 0, 0), np.array([0, 20.0]), 1.3)
    assert (p.found, p.reason, p.expanded) == (False, GOAL_BLOCKED, 0)
    wall = [Zone((x, 12.0), (1.2, 1.2)) for x in np.arange(-22, 22.1, 1.5)]
    p = plan(GEOM, state, wall, Pose(0, 0, 0), np.array([0, 20.0]), 1.3)
    assert (p.found, p.reason, p.expanded) == (False, UNREACHABLE, 0)


def test_goal_beyond_view_is_brought_to_the_edge_along_its_bearing():
    gv, clamped = goal_in_view(GEOM, np.array([0.0, 100.0]), Pose(0, 0, 0))
    assert clamped and gv == pytest.approx([0.0, 29.9])
    gv, clamped = goal_in_view(GEOM, np.array([-50.0, 0.0]), Pose(0, 0, 0))  # abeam to port
    assert clamped and math.degrees(math.atan2(gv[0], gv[1])) == pytest.approx(-60.0, abs=0.3)


def test_resample_spacing():
    line = np.array([[0.0, 0.0], [0.0, 10.0]])
    wps = resample_path(line, 1.3)
    assert len(wps) == 8 and wps[-1] == pytest.approx([0, 10])
    np.testing.assert_allclose(wps[:7, 1], 1.3 * np.arange(1, 8))


def test_memory_keeps_zones_that_left_the_sector():
    mem = ObstacleMemory(GEOM, keep_s=30.0)
    pose0 = Pose(0, 0, 0)
    assert len(mem.update([PAPER_ZONE], pose0, 0.0)) == 1
    abeam = Pose(-3.6, 10.0, 0.0)  # heading north, the obstacle 3.6 m to starboard: outside the sector
    zones = mem.update([], abeam, 5.0)
    assert len(zones) == 1
    world = vehicle_to_world(np.array(zones[0].center_m), abeam.position, abeam.heading_rad)
    np.testing.assert_allclose(world, [0.0, 10.0], atol=1e-9)
    assert mem.update([], pose0, 5.0) == []  # back in view and not seen: gone
    mem.update([PAPER_ZONE], pose0, 6.0)
    assert mem.update([], abeam, 40.0) == []  # too old


def test_blocked_goal_is_approached_as_near_as_the_zones_allow():
    state = PlannerState()
    zone = Zone((0.0, 20.0), (2.0, 2.0))
    p = plan(GEOM, state, [zone], Pose(0, 0, 0), np.array([0, 20.0]), 1.3, approach=True)
    assert p.found and p.reason == APPROACH_BLOCKED
    end = p.waypoints_world_m[-1]
    # at the zone's edge, as near the goal as may be within the approach's tolerance
    assert 1.9 < np.hypot(end[0], end[1] - 20.0) < 2.0 + APPROACH_TOLERANCE_M + 0.1
    wall = [Zone((x, 12.0), (1.2, 1.2)) for x in np.arange(-22, 22.1, 1.5)]
    p = plan(GEOM, state, wall, Pose(0, 0, 0), np.array([0, 20.0]), 1.3, approach=True)
    assert p.found and p.reason == APPROACH_UNREACHABLE
    assert 12.0 - 1.2 - APPROACH_TOLERANCE_M - 0.1 < p.waypoints_world_m[-1][1] < 12.0 - 1.2 + 0.15


def test_state_record_round_trips_and_rejects_bad_records():
    g = FanGeometry()
    state, memory = PlannerState(), ObstacleMemory(g, keep_s=60.0)
    pose = Pose(0.0, 0.0, 0.0)
    zones = memory.update([Zone((0.0, 10.0), (3.5, 3.5))], pose, now=5.0)
    state = plan(g, state, zones, pose, np.array([0.0, 20.0]), 1.3).state
    record = state_record(state, memory)
    memory2 = ObstacleMemory(g, keep_s=60.0)
    state2, memory2.zones = restore_record(record, PlannerState())
    assert state2.plans == 1 and state2.previous_plan_id == state.previous_plan_id
    assert np.allclose(state2.previous_waypoints, state.previous_waypoints)
    assert len(memory2.zones) == 1 and np.allclose(memory2.zones[0].center_w, [0.0, 10.0])
    # the restored memory keeps the zone once it is out of the sector, as the original would
    turned = Pose(0.0, 5.0, math.radians(-90.0))
    assert len(memory2.update([], turned, now=10.0)) == 1

    for bad, field in [({k: v for k, v in record.items() if k != "zones"}, "zones"),
                       ({**record, "zones": [[0.0, 1.0, "x", 1.0, 0.0, 0.0]]}, "malformed"),
                       ({**record, "zones": [[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]]}, "zone")]:
        with pytest.raises(ValueError, match=field):
            restore_record(bad, PlannerState())


def test_swept_zones_cover_where_a_moving_obstacle_will_be():
    z = Zone((0.0, 12.0), (2.5, 2.5))
    swept = swept_zones(z, np.array([0.0, -0.11]), 10.0)  # paper-moving: head-on at 0.11 m/s
    for t in np.linspace(0, 10, 11):
        c = np.array([0.0, 12.0 - 0.11 * t])
        for ang in np.linspace(0, 2 * math.pi, 24, endpoint=False):
            p = c + 0.97 * 2.5 * np.array([math.sin(ang), math.cos(ang)])
            assert any(inside_zone(p, s) for s in swept)
    assert not any(inside_zone(np.array([0.0, 12.0 - 1.1 - 2.6]), s) for s in swept)  # and no further
    # swept over the vehicle itself: shortened until the vehicle is outside
    fast = swept_zones_clear_of(z, np.array([0.0, -1.12]), 10.0)
    assert not any(inside_zone(np.zeros(2), s) for s in fast) and len(fast) > 1


def test_passing_side():
    path = np.array([[0.0, 0.0], [-3.0, 10.0], [0.0, 20.0]])  # round to port
    assert passing_side(path, (0.0, 10.0), 4.0) == 1  # the obstacle is to starboard
    assert passing_side(path[:, ::1] * [-1, 1], (0.0, 10.0), 4.0) == -1
    assert passing_side(path, (10.0, 10.0), 4.0) == 0  # not passed closely


def test_commitment_holds_the_side_against_a_noisy_flip_and_yields_when_it_costs_too_much():
    pose, goal = Pose(0.0, 0.0, 0.0), np.array([0.0, 20.0])
    mind = {"state": PlannerState(), "commitments": {}}

    def step(x):
        zone = Zone((x, 10.0), (3.5, 3.5))
        free = plan(GEOM, PlannerState(), [zone], pose, goal, 1.3)
        p, mind["commitments"], outcome = plan_with_commitment(GEOM, mind["state"], [zone], [7], mind["commitments"],
                                                               pose, goal, 1.3, hysteresis=0.15)
        mind["state"] = p.state
        side = passing_side(path_points_m(GEOM, p), zone.center_m, 4.5)
        free_side = passing_side(path_points_m(GEOM, free), zone.center_m, 4.5)
        return side, free_side, outcome

    assert step(0.3) == (1, 1, "")  # obstacle a little to starboard: round it to port
    assert mind["commitments"] == {7: 1}
    side, free_side, outcome = step(-0.3)  # the next ping sees it a little to port
    assert free_side == -1 and side == 1 and outcome == "kept"  # snapshot planning would flip; we do not
    side, _, outcome = step(-3.5)  # now well to port: rounding it to port costs 20 % more
    assert side == -1 and outcome == "switched" and mind["commitments"] == {7: -1}


# --- leaving a protection zone (a start at a berth) -------------------------------------------

def test_zones_to_leave_shrinks_only_the_zones_the_vehicle_is_in_and_never_into_their_core():
    inside = Zone((1.6, 0.0), (2.5, 2.5), core_semi_axes_m=(1.0, 1.0))  # a pile 1.6 m to starboard
    away = Zone((0.0, 10.0), (2.5, 2.5), core_semi_axes_m=(1.0, 1.0))
    out = zones_to_leave([inside, away], np.zeros(2), 0.06)
    assert out[1] == away
    a, b = out[0].semi_axes_m
    assert 1.0 <= a < 1.6 - 0.1 and a == b  # just short of the vehicle, not into the pile and the vehicle's radius
    a, _ = zones_to_leave([inside], np.zeros(2), 0.06, margin_m=0.05)[0].semi_axes_m
    assert 1.6 - 0.12 < a < 1.6 - 0.03  # a way out that may go no deeper than 5 cm
    assert zones_to_leave([Zone((0.8, 0.0), (2.5, 2.5), core_semi_axes_m=(1.0, 1.0))], np.zeros(2), 0.06) is None
    assert zones_to_leave([Zone((1.6, 0.0), (2.5, 2.5))], np.zeros(2), 0.06) is None  # no core known: not shrunk


@pytest.mark.parametrize("piles", [
    [(1.6, 0.0)],  # a pile abeam
    [(1.6, 0.0), (-1.6, 0.0)],  # between two piles
    [(1.6, y) for y in (-4.0, -2.0, 0.0, 2.0, 4.0)],  # along a quay of piles
])
def test_a_vehicle_inside_zones_plans_its_way_out(piles):
    """(A pile right ahead, nearer than its zone, is not among these: the sonar's view holds no
    way back, and leaving would need a turn on the spot first.)"""
    zones = [Zone(p, (2.5, 2.5), core_semi_axes_m=(1.0, 1.0)) for p in piles]
    pose = Pose(0.0, 0.0, 0.0)
    blocked = plan(GEOM, PlannerState(), zones, pose, np.array([0.0, 20.0]), 1.3)
    assert not blocked.found and blocked.reason == START_BLOCKED  # the paper's answer
    out = plan(GEOM, PlannerState(), zones, pose, np.array([0.0, 20.0]), 1.3, leave_zones=True)
    assert out.found and out.reason == LEAVING_ZONE
    path = GEOM.pixel_to_vehicle(out.path_px)
    for p in piles:  # never within the pile's radius plus the vehicle's (less the grid's half cell)
        assert np.hypot(*(path - np.array(p)).T).min() >= 1.0 - 0.05, p


def test_a_brief_cut_in_keeps_the_previous_waypoints_and_a_long_one_leaves():
    zones = [Zone((1.6, 0.0), (2.5, 2.5), core_semi_axes_m=(1.0, 1.0))]
    state = PlannerState(previous_waypoints=np.array([[-2.0, 3.0], [-2.0, 6.0]]), previous_plan_id=7)
    pose, goal = Pose(0.0, 0.0, 0.0), np.array([0.0, 20.0])
    answers = []
    for _ in range(5):
        answers.append(plan(GEOM, state, zones, pose, goal, 1.3, leave_zones=True, leave_after=3))
        state = answers[-1].state
    assert [a.reason for a in answers] == ["start_blocked"] * 3 + ["leaving_zone"] * 2
    assert answers[0].plan_id == 7 and (answers[0].waypoints_world_m == [[-2.0, 3.0], [-2.0, 6.0]]).all()


def test_clearance_is_the_distance_to_the_nearest_core():
    pile = Zone((0.0, 5.0), (2.5, 2.5), 0.0, (1.0, 1.0))  # an obstacle of 0.5 m plus the vehicle's 0.5 m
    quay = Zone((3.0, 0.0), (6.0, 3.0), 0.0, (4.0, 1.5))  # an ellipse along y, 1.5 m wide in x
    unknown = Zone((0.0, 1.0), (2.5, 2.5))  # no core known: not counted
    assert clearance([pile]) == pytest.approx(4.0, abs=0.02)
    assert clearance([pile, quay, unknown]) == pytest.approx(1.5, abs=0.02)
    assert clearance([Zone((0.0, 0.5), (2.5, 2.5), 0.0, (1.0, 1.0))]) == 0.0  # inside the core
    assert clearance([]) == math.inf


def test_the_goal_is_declared_unreachable_only_on_evidence_held_long_enough():
    r = Reachability()
    out = GoalVerdict.of(APPROACH_UNREACHABLE)  # an approach: the goal walled off
    assert not r.update(out, True, 0.0, 30.0, distance_m=20.0)
    assert not r.update(out, True, 20.0, 30.0, distance_m=6.0)  # coming nearer: keep approaching
    assert not r.update(out, True, 31.0, 30.0, distance_m=5.8)  # 31 s of evidence, but progress 11 s ago
    assert r.update(out, False, 36.0, 30.0, distance_m=5.7)  # goal abeam, out of view: the verdict stands on the evidence
    assert r.unreachable
    assert not r.update(GoalVerdict.START_BLOCKED, True, 37.0, 30.0, distance_m=5.7)  # a verdict given stands
    assert r.unreachable
    assert not r.update(GoalVerdict.REACHABLE, True, 38.0, 30.0, distance_m=5.7)  # one clear plan is a missed echo
    assert not r.update(GoalVerdict.REACHABLE, True, 40.0, 30.0, distance_m=5.7)
    assert r.update(GoalVerdict.REACHABLE, True, 42.0, 30.0, distance_m=5.7) and not r.unreachable  # three in a row: reachable


def test_plans_from_inside_a_zone_break_the_evidence():
    """A vehicle inside a zone learns nothing of its goal: one old "walled off" followed by
    half a minute of such plans, without progress, is no verdict (it was one over Zenoh)."""
    r = Reachability()
    assert not r.update(GoalVerdict.WALLED_OFF, True, 0.0, 30.0, distance_m=17.0)
    for t in np.arange(1.0, 50.0, 1.6):
        assert not r.update(GoalVerdict.START_BLOCKED, True, float(t), 30.0, distance_m=17.0)
    assert not r.unreachable
    # the evidence starts again: 30 s of it, and no progress, make the verdict
    assert not r.update(GoalVerdict.WALLED_OFF, True, 50.0, 30.0, distance_m=17.0)
    assert r.update(GoalVerdict.WALLED_OFF, True, 80.0, 30.0, distance_m=17.0) and r.unreachable


def test_narrow_passages_are_tried_once_the_zones_have_kept_the_goal_out_of_reach_long_enough():
    """Leaving a berth or rounding a pile the zones close the way for a moment: no squeezing
    then. Ten seconds of a goal in view walled off, held as near as is safe, and narrow
    passages may be tried for the rest of the mission, even once one has been found (which
    clears the evidence)."""
    r = Reachability()
    r.update(GoalVerdict.WALLED_OFF, True, 0.0, 30.0, distance_m=12.0, squeeze_after_s=10.0)
    r.update(GoalVerdict.WALLED_OFF, False, 9.0, 30.0, distance_m=12.0, squeeze_after_s=10.0)
    assert not r.squeeze
    r.update(GoalVerdict.WALLED_OFF, True, 10.5, 30.0, distance_m=12.0, squeeze_after_s=10.0)
    assert r.squeeze
    for t in (12.0, 13.6, 15.2):  # through the passage: the goal is reachable, narrowed
        r.update(GoalVerdict.REACHABLE, True, t, 30.0, distance_m=10.0, squeeze_after_s=10.0)
    assert r.since_s is None and r.squeeze and not r.unreachable
    coming = Reachability()  # still coming nearer: no squeezing yet
    for t, d in ((0.0, 20.0), (6.0, 17.0), (12.0, 14.0)):
        coming.update(GoalVerdict.WALLED_OFF, True, t, 30.0, distance_m=d, squeeze_after_s=10.0)
    assert not coming.squeeze
    inside = Reachability()  # time inside zones (a berth) is no evidence
    for t in np.arange(0.0, 20.0, 1.6):
        inside.update(GoalVerdict.START_BLOCKED, True, float(t), 30.0, distance_m=12.0, squeeze_after_s=10.0)
    assert not inside.squeeze


def test_narrow_passages_are_given_up_when_squeezing_brings_the_vehicle_no_nearer():
    """A ring's gaps, left by piles not yet seen, close as they are seen: squeezing round and
    round it the vehicle comes no nearer, and after three times narrow_after_s of that narrow
    passages are not tried again this mission."""
    r = Reachability()
    for t in np.arange(0.0, 12.0, 1.6):
        r.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=6.0, squeeze_after_s=10.0)
    assert r.squeeze and not r.squeeze_spent
    for t in np.arange(12.0, 29.0, 1.6):  # round the ring, no nearer
        r.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=5.8, squeeze_after_s=10.0)
    assert r.squeeze
    r.update(GoalVerdict.WALLED_OFF, True, 30.5, 30.0, distance_m=5.8, squeeze_after_s=10.0)
    assert not r.squeeze and r.squeeze_spent
    for t in np.arange(32.0, 60.0, 1.6):
        r.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=5.8, squeeze_after_s=10.0)
    assert not r.squeeze and r.unreachable
    through = Reachability()  # a channel: squeezing, it comes nearer, and goes on
    for t in np.arange(0.0, 12.0, 1.6):
        through.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=12.0, squeeze_after_s=10.0)
    for k, t in enumerate(np.arange(12.0, 60.0, 1.6)):
        through.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=12.0 - 0.15 * k, squeeze_after_s=10.0)
    assert through.squeeze and not through.squeeze_spent


def test_zones_turned_are_the_same_zones_seen_facing_another_way():
    """Facing east (90 deg) instead of north, a zone 10 m north lies 10 m to port, and an
    ellipse whose major axis lay north-south now lies across the view."""
    z = Zone((0.0, 10.0), (2.0, 1.0), 0.0, (1.0, 0.5))
    (t,) = turned([z], 0.0, math.pi / 2)
    assert np.allclose(t.center_m, (-10.0, 0.0)) and t.semi_axes_m == z.semi_axes_m
    assert math.isclose(t.orientation_rad, -math.pi / 2) and t.core_semi_axes_m == z.core_semi_axes_m
    (back,) = turned([t], math.pi / 2, 0.0)
    assert np.allclose(back.center_m, z.center_m) and math.isclose(back.orientation_rad, 0.0, abs_tol=1e-12)


def test_a_verdict_given_stands_when_the_vehicle_comes_half_a_metre_nearer():
    """Holding, the estimate moves with the GPS's noise: 0.6 m nearer undid a ring's verdict
    three seconds after it was given (run 495). Only plans that reach the goal undo it."""
    r = Reachability()
    for t in np.arange(0.0, 46.0, 1.6):
        r.update(GoalVerdict.WALLED_OFF, True, float(t), 30.0, distance_m=max(5.8, 20.0 - t))
    assert r.unreachable
    assert not r.update(GoalVerdict.WALLED_OFF, False, 47.0, 30.0, distance_m=5.2)
    assert r.unreachable
    for t in (48.6, 50.2, 51.8):
        r.update(GoalVerdict.REACHABLE, True, t, 30.0, distance_m=5.2)
    assert not r.unreachable


def _fairway():
    """A fairway pile 2.4 m ahead with side piles 3 m either side of it: the full zones
    close the way; narrowed to core + 0.5 m they leave a passage either side."""
    piles = [(0.0, 2.4), (-3.0, 2.4), (3.0, 2.4)]
    zones = [Zone(c, (2.5, 2.5), core_semi_axes_m=(0.8, 0.8)) for c in piles]
    return zones, [narrowed(z, 0.5) for z in zones]


def test_a_squeeze_goes_on_only_while_its_passage_leads_to_the_goal():
    zones, narrow = _fairway()
    state = PlannerState(previous_waypoints=np.array([[1.5, 5.0]]), squeezing=True)
    goal = np.array([0.0, 15.0])
    p = plan(GEOM, state, zones, Pose(0.0, 0.0, 0.0), goal, 1.3, approach=True, narrow_zones=narrow)
    assert p.found and p.reason == NARROW_PASSAGE and p.state.squeezing
    # seen to close (the fairway pile nearer the side ones than it was): no squeeze, nor an
    # approach held in the passage at its narrowed clearance; the vehicle is inside the full
    # zones, as inside any zone (here it keeps its previous waypoints)
    closed = [narrowed(z, 1.2) for z in zones]
    state = PlannerState(previous_waypoints=np.array([[1.5, 5.0]]), squeezing=True)
    p = plan(GEOM, state, zones, Pose(0.0, 0.0, 0.0), goal, 1.3, approach=True, narrow_zones=closed)
    assert not p.found and p.reason == START_BLOCKED and not p.state.squeezing


def test_nearest_reachable_chooses_from_the_first_preferred_cells_in_reach():
    """How a vehicle inside zones approaches a goal out of reach (plan, leaving): from
    outside the zones where such cells are in reach, else no deeper in than it is, else
    from wherever it may go (the way out, 0.15 m deeper: with a metre of GPS noise each
    plan's 0.15 m followed the estimate further in, and a pile was touched)."""
    import cv2

    free = np.zeros((9, 9), np.uint8)
    free[2:7, 2:7] = 1
    _, labels = cv2.connectedComponents(free, connectivity=8)
    start, goal = (6, 4), (0, 4)
    outside, no_deeper = np.zeros_like(free), np.zeros_like(free)
    no_deeper[5:7, 2:7] = 1
    assert nearest_reachable(free, labels, start, goal) == (2, 4)
    assert nearest_reachable(free, labels, start, goal, prefer=(outside, no_deeper)) == (5, 4)
    outside[6, 6] = 1
    assert nearest_reachable(free, labels, start, goal, prefer=(outside, no_deeper)) == (6, 6)
    elsewhere = np.zeros_like(free)
    elsewhere[0, 0] = 1  # not connected to the start: no choice
    assert nearest_reachable(free, labels, start, goal, prefer=(elsewhere,)) == (2, 4)


def test_nearest_reachable_holds_near_the_vehicle_among_equally_near_cells():
    free = np.ones((50, 50), np.uint8)
    free[15:36, 15:36] = 0  # a block round the goal: every side of it is as near
    import cv2

    _, labels = cv2.connectedComponents(free, connectivity=8)
    goal, vehicle = (25, 25), (45, 25)
    plain = nearest_reachable(free, labels, vehicle, goal)
    near = nearest_reachable(free, labels, vehicle, goal, tolerance_px=1.0)
    assert near[1] == 25 and near[0] >= 36  # the near side of the block, straight ahead of the vehicle
    assert math.dist(plain, goal) == pytest.approx(11.0) and math.dist(near, goal) <= 11.0 + 1.0


def test_goal_reason_judges_the_goal_without_planning():
    pose = Pose(0.0, 0.0, 0.0)
    goal = np.array([0.0, 20.0])
    assert judge_goal(GEOM, [], pose, goal) is GoalVerdict.REACHABLE
    assert judge_goal(GEOM, [Zone((0.0, 20.0), (2.0, 2.0))], pose, goal) is GoalVerdict.BLOCKED
    ring = [Zone((3.0 * math.sin(a), 20.0 + 3.0 * math.cos(a)), (1.5, 1.5)) for a in np.linspace(0, 2 * math.pi, 13)]
    assert judge_goal(GEOM, ring, pose, goal) is GoalVerdict.WALLED_OFF
    assert judge_goal(GEOM, [Zone((0.0, 0.5), (2.0, 2.0))], pose, goal) is GoalVerdict.START_BLOCKED


def test_passing_sides_of_many_points_is_passing_side_of_each():
    rng = np.random.default_rng(1)
    for _ in range(200):
        m = int(rng.integers(1, 30))
        path = np.cumsum(rng.normal(0, 1, (m, 2)) + [0, 1], axis=0)
        centres = rng.uniform(-5, 5, (7, 2)) + [0, m / 2]
        near = rng.uniform(0.5, 4, 7)
        expected = [passing_side(path, c, r) for c, r in zip(centres, near)]
        assert passing_sides_of(path, centres, near).tolist() == expected


def test_clearance_is_the_distance_to_the_nearest_core_outline():
    import math

    zones = [Zone((3.0, 10.0), (3.0, 3.0), 0.0, (1.0, 1.0)), Zone((-4.0, 6.0), (3.0, 2.0), 0.5, (2.0, 1.0)),
             Zone((0.0, 2.0), (3.0, 3.0))]  # no core: not counted
    expected = min(math.hypot(3.0, 10.0) - 1.0,
                   min(math.hypot(*(np.array([-4.0, 6.0]) + 2.0 * math.cos(t) * np.array([math.sin(0.5), math.cos(0.5)])
                                    + 1.0 * math.sin(t) * np.array([math.cos(0.5), -math.sin(0.5)])))
                       for t in np.linspace(0, 2 * math.pi, 72, endpoint=False)))
    assert clearance(zones) == pytest.approx(expected, abs=1e-9)
    assert clearance(zones, (3.0, 10.5)) == 0.0  # inside a core
    assert clearance([Zone((0.0, 5.0), (2.0, 2.0))]) == math.inf


def _channel(fairway_x=-0.2):
    """Two rows of piles 6.4 m apart and one in the fairway: 2.5 m zones close the channel,
    the piles leave 2.4-2.6 m either side of the fairway pile."""
    zones = []
    for y in np.arange(4.0, 22.0, 1.6):
        for x in (-3.2, 3.2):
            zones.append(Zone((x, float(y)), (2.5, 2.5), core_semi_axes_m=(0.8, 0.8)))
    zones.append(Zone((fairway_x, 14.0), (2.5, 2.5), core_semi_axes_m=(0.8, 0.8)))
    return zones


def test_a_passage_the_zones_close_is_planned_through_with_them_narrowed():
    zones = _channel()
    narrow = [narrowed(z, 0.5) for z in zones]
    assert narrow[0].semi_axes_m == (1.3, 1.3)
    assert narrowed(Zone((0.0, 5.0), (1.0, 1.0), core_semi_axes_m=(0.8, 0.8)), 0.5).semi_axes_m == (1.0, 1.0)
    goal = np.array([0.0, 26.0])
    pose = Pose(0.0, 0.0, 0.0)
    closed = plan(GEOM, PlannerState(), zones, pose, goal, 1.3)
    assert not closed.found and closed.reason in (GOAL_BLOCKED, UNREACHABLE)
    state = PlannerState()
    p = plan(GEOM, state, zones, pose, goal, 1.3, narrow_zones=narrow)
    assert p.found and p.reason == NARROW_PASSAGE and p.state.squeezing
    state = p.state
    pts = path_points_m(GEOM, p)
    assert min(clearance(narrow, q) for q in pts) >= -GEOM.resolution_m  # clear of every narrowed zone
    assert judge_goal(GEOM, zones, pose, goal).out_of_reach
    assert judge_goal(GEOM, zones, pose, goal, narrow) is GoalVerdict.REACHABLE
    # in the passage, inside the full zones of its sides: on through it, not the previous waypoints
    inside = Pose(-1.6, 14.0, 0.0)
    p = plan(GEOM, state, [Zone((z.center_m[0] + 1.6, z.center_m[1] - 14.0), z.semi_axes_m, 0.0,
                                          z.core_semi_axes_m) for z in zones], inside,
                  goal, 1.3, narrow_zones=[Zone((z.center_m[0] + 1.6, z.center_m[1] - 14.0), z.semi_axes_m, 0.0,
                                                     z.core_semi_axes_m) for z in narrow])
    assert p.found and p.reason == NARROW_PASSAGE


def test_a_goal_walled_off_by_the_obstacles_themselves_stays_out_of_reach_narrowed():
    """A ring of piles 1.57 m apart (centres) around the goal: narrowed to core + 0.5 m they
    still overlap."""
    ring = [Zone((3.0 * math.sin(a), 20.0 + 3.0 * math.cos(a)), (2.5, 2.5), core_semi_axes_m=(0.9, 0.9))
            for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
    narrow = [narrowed(z, 0.5) for z in ring]
    p = plan(GEOM, PlannerState(), ring, Pose(0.0, 0.0, 0.0), np.array([0.0, 20.0]), 1.3,
                  approach=True, narrow_zones=narrow)
    assert p.reason in (APPROACH_BLOCKED, APPROACH_UNREACHABLE)


def test_plans_while_the_goal_is_reached_are_the_plans_of_a_fresh_planner():
    """A planner whose last plan reached the goal skips the reachability labelling: its plans
    are the same as one that labels every time, and so is its answer when the goal is walled
    off, after which it labels again."""
    rng = np.random.default_rng(5)
    goal = np.array([0.0, 28.0])
    kept, reached = PlannerState(), 0
    for k in range(12):
        centres = zip(rng.uniform(-9, 9, 8), rng.uniform(5, 26, 8))
        zones = [Zone((float(x), float(y)), (2.5, 2.5)) for x, y in centres]
        pose = Pose(float(rng.normal(0, 0.5)), 0.3 * k, float(rng.normal(0, 0.1)))
        fresh = plan(GEOM, PlannerState(), zones, pose, goal, 1.3)
        got = plan(GEOM, kept, zones, pose, goal, 1.3)
        kept = got.state
        assert got.found == fresh.found and got.reason == fresh.reason
        np.testing.assert_array_equal(got.path_px, fresh.path_px)
        if fresh.found:  # (a plan that finds none gives each its own previous waypoints)
            np.testing.assert_array_equal(got.waypoints_world_m, fresh.waypoints_world_m)
            assert got.expanded == fresh.expanded
        assert kept.goal_reached == (fresh.found and fresh.reason == "")
        reached += kept.goal_reached
    assert reached >= 6  # the shortcut was taken
    kept = replace(kept, goal_reached=True)
    wall = [Zone((x, 12.0), (1.2, 1.2)) for x in np.arange(-22, 22.1, 1.5)]
    walled = plan(GEOM, kept, wall, Pose(0, 0, 0), goal, 1.3)
    assert (walled.found, walled.reason) == (False, UNREACHABLE)
    assert walled.expanded > 0  # the search that found the goal no longer reachable is counted
    assert not walled.state.goal_reached
    again = plan(GEOM, walled.state, wall, Pose(0, 0, 0), goal, 1.3)
    assert (again.found, again.reason, again.expanded) == (False, UNREACHABLE, 0)
