"""Waypoint tracking: eq. (2), (7), (9), the hit radius, arrival and staleness."""

import math

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.services.guidance import core


def step(state, now=10.0, position=(0.0, 0.0), heading=0.0, goal=(0.0, 20.0), params=core.GuidanceParams(), **kw):
    args = dict(position=None if position is None else np.array(position), pose_stamp_s=now, heading_rad=heading, heading_stamp_s=now,
                goal_m=np.array(goal), surge_ref=22, hit_radius_m=0.5)
    args.update(kw)
    return core.update(state, params, now, **args)


@pytest.mark.parametrize("psi_deg, expected", [(0, 0), (10, 20), (-10, -20), (45, 90), (60, 100), (-80, -100)])
def test_eq9_headref(psi_deg, expected):
    assert core.head_ref(math.radians(psi_deg), 2.0, 100) == expected


def test_tracks_toward_waypoint_with_constant_surge():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[1.0, 1.0], [0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    out = step(s)
    assert out.state == "tracking" and out.surge_ref == 22
    assert math.degrees(out.psi_r_rad) == pytest.approx(45.0)
    assert out.head_ref == 90  # 2 per degree of psi = 45 deg


def test_hit_radius_advances_and_same_plan_keeps_index():
    s = core.GuidanceState()
    wps = np.array([[0.0, 1.3], [0.0, 2.6], [0.0, 3.9]])
    core.set_waypoints(s, wps, plan_id=7, stamp_s=10.0)
    out = step(s, position=(0.0, 0.9))
    assert out.active_waypoint == 1
    core.set_waypoints(s, wps, plan_id=7, stamp_s=11.0, found=False)  # no path: the previous waypoints again
    assert step(s, now=11.0, position=(0.0, 1.0)).active_waypoint == 1
    core.set_waypoints(s, wps + 0.1, plan_id=8, stamp_s=12.0)  # a new plan restarts at its first
    assert s.active == 0


def test_a_restarted_planner_neither_wipes_nor_shadows_the_tracked_plan():
    # A planner restarted mid-run has no previous waypoints: its first failed plans come
    # empty, and its plan ids start again from 1.
    s = core.GuidanceState()
    wps = np.array([[0.0, 1.3], [0.0, 2.6], [0.0, 3.9]])
    core.set_waypoints(s, wps, plan_id=3, stamp_s=10.0)
    step(s, position=(0.0, 1.0))
    core.set_waypoints(s, np.empty((0, 2)), plan_id=0, stamp_s=11.0, found=False)
    out = step(s, now=11.0, position=(0.0, 1.4))
    assert out.state == "tracking" and out.active_waypoint == 1
    assert s.waypoints_stamp_s == 11.0  # the planner is alive: the waypoints are not stale
    fresh = np.array([[0.5, 2.0], [0.5, 3.0], [0.0, 3.9]])
    core.set_waypoints(s, fresh, plan_id=3, stamp_s=12.0)  # a found plan that reuses the id
    assert np.array_equal(s.waypoints, fresh) and s.active == 0


def test_passing_a_waypoint_outside_its_radius_does_not_turn_back():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 0.0], [0.0, 2.0], [0.0, 4.0]]), plan_id=1, stamp_s=10.0)
    s.active = 1
    out = step(s, position=(0.8, 2.3))  # beyond the capture line of waypoint 1, 0.85 m off it
    assert out.active_waypoint == 2


def test_arrival_holds():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    out = step(s, position=(0.1, 19.6))
    assert (out.state, out.surge_ref, out.head_ref) == ("arrived", 0, 0)
    assert step(s, position=(0.0, 18.0)).state == "arrived"  # latched


def test_stale_pose_and_waypoints_stop():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 5.0]]), plan_id=1, stamp_s=0.0)
    out = step(s, now=20.0, pose_stamp_s=18.5)
    assert (out.state, out.surge_ref) == ("stale_pose", 0)
    out = step(s, now=20.0)  # waypoints 20 s old
    assert (out.state, out.surge_ref) == ("stale_waypoints", 0)
    assert step(core.GuidanceState(), position=None).state == "waiting"


def test_holds_at_the_end_of_a_path_short_of_the_goal():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 1.3], [0.0, 2.6]]), plan_id=1, stamp_s=10.0)
    assert step(s, position=(0.0, 1.0)).state == "tracking"
    out = step(s, position=(0.0, 2.3))
    assert (out.state, out.surge_ref, out.head_ref) == ("holding", 0, 0)


def test_within_the_hit_radius_a_plan_ending_short_steers_for_the_goal_not_its_end():
    # a goal just astern of the sonar is planned to the fan's nearest cell, 0.6 m off the goal:
    # 0.3 m from the goal the vehicle goes for the goal, at the approach's surge, not holding
    p = core.GuidanceParams(settle_s=0.0)  # not confirmed at rest, to see where it steers
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.1, 19.4]]), plan_id=1, stamp_s=10.0)
    out = step(s, position=(0.3, 20.0), heading=0.0, position_sigma_m=0.2, params=p)
    assert out.state == "tracking" and out.waypoint_m == (0.0, 20.0) and 0 < out.surge_ref <= 8
    # a plan held off a blocked goal keeps its end, and holds there
    blocked = core.GuidanceState()
    core.set_waypoints(blocked, np.array([[0.1, 19.4]]), plan_id=1, stamp_s=10.0, mode=m.ELSEWHERE)
    assert step(blocked, position=(0.3, 19.6), heading=0.0, position_sigma_m=0.2, params=p).state == "holding"


def test_slip_radius_ends_a_pass_that_misses_the_goal():
    # a fast vehicle that passes 1 m from the goal: it would circle it, never within 0.5 m;
    # the first pass wide of the hit radius turns back for the goal, the second one counts
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    states = [step(s, position=(1.0, y)).state for y in (18.0, 19.0, 20.0, 21.0)]
    assert states == ["tracking"] * 4 and s.wide_slips == 1
    back = [step(s, position=(1.0, y), heading=math.pi).state for y in (20.5, 20.0, 19.0)]
    assert back == ["tracking", "tracking", "arrived"] and s.arrived_by == "slip_radius"
    once = core.GuidanceState()  # MOOS-IvP's slip radius as it is: the first pass counts
    core.set_waypoints(once, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    moos = core.GuidanceParams(wide_slip_turns=0)
    assert [step(once, position=(1.0, y), params=moos).state for y in (19.0, 20.0, 21.0)] == ["tracking", "tracking", "arrived"]
    far = core.GuidanceState()
    core.set_waypoints(far, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    assert [step(far, position=(3.0, y)).state for y in (19.0, 20.0, 21.0)] == ["tracking"] * 3  # beyond 2 m
    assert far.wide_slips == 0


def test_a_pass_the_noisy_estimate_puts_inside_the_hit_radius_but_wide_of_the_aim_turns_back_once():
    # with 0.15 m sigma the vehicle aims 0.2 m from the goal (0.5 m less 2 sigma): a pass 0.3 m
    # off on the estimate may be 0.5 m off in truth, so it comes back for the goal once
    p = core.GuidanceParams(settle_s=0.0)  # (confirmed at rest, the pass would stop to settle)
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    assert [step(s, position=(0.3, y), position_sigma_m=0.15, params=p).state for y in (19.5, 20.0, 20.7)] == ["tracking"] * 3
    assert s.wide_slips == 1
    assert step(s, position=(0.1, 20.1), heading=math.pi, position_sigma_m=0.15, params=p).state == "arrived"
    assert s.arrived_by == "hit_radius"


@pytest.mark.parametrize("age, surge, state, slowed", [
    (1.5, 22, "tracking", ""),  # within a re-plan period or two: full surge
    (3.0, 22, "tracking", ""),
    (4.5, 11, "tracking", "lag"),  # half way from slow (3 s) to stop (6 s): half the surge
    (5.9, 1, "tracking", "lag"),
    (6.5, 0, "stale_picture", "lag"),  # too old to be safe: stop until a fresher plan comes
])
def test_an_old_picture_slows_then_stops_the_vehicle(age, surge, state, slowed):
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 5.0], [0.0, 10.0]]), 1, 10.0, picture_stamp_s=10.0 - age)
    out = step(s, now=10.0)
    assert (out.surge_ref, out.state, out.slowed_for) == (surge, state, slowed)
    fresh = core.GuidanceState()
    core.set_waypoints(fresh, np.array([[0.0, 5.0], [0.0, 10.0]]), 2, 10.0, picture_stamp_s=10.0)
    assert step(fresh, now=10.0).surge_ref == 22  # and a fresh plan restores it


@pytest.mark.parametrize("y, surge, slowed", [
    (10.0, 22, ""),  # 10 m to go: full surge
    (16.0, 22, ""),  # 4 m: the approach starts
    (17.75, 15, "approach"),  # half way from 4 m to the 0.5 m hit radius: half way from 22 to 8
    (19.4, 8, "approach"),  # at the hit radius: approach_surge_ref
])
def test_the_final_approach_slows_down(y, surge, slowed):
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, 10.0)
    out = step(s, position=(0.0, y))
    assert (out.surge_ref, out.slowed_for) == (surge, slowed)


def test_the_approach_is_judged_along_the_path_not_as_the_crow_flies():
    # the goal is 3 m away, behind a wall: the path goes 10 m round it, at full speed
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[5.0, 0.0], [5.0, 3.0], [0.0, 3.0]]), 1, 10.0)
    assert step(s, position=(0.0, 0.0), heading=math.pi / 2, goal=(0.0, 3.0)).surge_ref == 22


@pytest.mark.parametrize("clearance, surge", [(math.inf, 22), (1.5, 22), (0.5, 15), (0.0, 8)])
def test_a_near_obstacle_slows_the_vehicle(clearance, surge):
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 10.0]]), 1, 10.0, clearance_m=clearance)
    out = step(s)
    assert out.surge_ref == surge  # 22 * (0.35 + 0.65 * clearance / 1 m), from 1 m down
    assert out.slowed_for == ("clearance" if surge < 22 else "")


def test_a_narrow_passage_is_made_slowly_all_the_way():
    """Its plan's clearance is where the vehicle was when it was made, far from the pile it
    passes at 0.8 m: through a narrow passage the surge is min_surge_fraction throughout,
    and the next plan of another kind lifts it."""
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 10.0]]), 1, 10.0, clearance_m=3.0, mode=m.NARROW)
    out = step(s)
    assert out.surge_ref == round(22 * 0.35) and out.slowed_for == "clearance"
    core.set_waypoints(s, np.array([[0.0, 10.0], [0.0, 12.0]]), 2, 11.6, clearance_m=3.0)
    assert step(s).surge_ref == 22


def test_an_uncertain_estimate_is_not_taken_for_an_overshoot():
    # an estimate with 0.3 m sigma jitters by tenths: within the slip radius, getting 0.2 m
    # farther is noise, not a pass; 0.7 m farther is
    moos = core.GuidanceParams(wide_slip_turns=0)  # passes 1.5 m wide, arriving at once
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(s, position=(0.0, 18.5), position_sigma_m=0.3, params=moos).state == "tracking"
    assert step(s, position=(0.0, 18.3), position_sigma_m=0.3, params=moos).state == "tracking"
    out = step(s, position=(0.0, 17.8), position_sigma_m=0.3, params=moos)
    assert (out.state, out.arrived_by) == ("arrived", "slip_radius")
    # with a sharp estimate the paper's 5 cm margin holds
    sharp = core.GuidanceState()
    core.set_waypoints(sharp, np.array([[0.0, 20.0]]), 1, 10.0)
    step(sharp, position=(0.0, 18.5), params=moos)
    assert step(sharp, position=(0.0, 18.4), params=moos).state == "arrived"


def test_an_uncertain_estimate_aims_inside_the_hit_radius():
    def step(state, **kw):  # without the confirmation at rest (below)
        args = dict(position=np.array(kw.pop("position")), pose_stamp_s=10.0, heading_rad=0.0, heading_stamp_s=10.0,
                    goal_m=np.array((0.0, 20.0)), surge_ref=22, hit_radius_m=0.5, **kw)
        return core.update(state, core.GuidanceParams(settle_s=0.0), 10.0, **args)

    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(s, position=(0.0, 19.6), position_sigma_m=0.2).state == "tracking"  # 0.4 m > 0.5 - 2 x 0.2
    assert step(s, position=(0.0, 19.75), position_sigma_m=0.2).state == "tracking"
    out = step(s, position=(0.0, 19.92), position_sigma_m=0.2)
    assert (out.state, out.arrived_by) == ("arrived", "hit_radius")
    sure = core.GuidanceState()
    core.set_waypoints(sure, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(sure, position=(0.0, 19.6)).state == "arrived"  # no sigma: the hit radius as it is
    floor = core.GuidanceState()
    core.set_waypoints(floor, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(floor, position=(0.0, 19.91), position_sigma_m=1.0).state == "arrived"  # never below 0.2 x 0.5 m


def test_a_sharp_turn_is_made_slowly_and_a_short_paths_end_is_approached_slowly():
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, -5.0], [0.0, -10.0]]), 1, 10.0)  # a waypoint astern
    out = step(s)
    assert (out.surge_ref, out.slowed_for) == (8, "turn")  # 22 * 0.35
    short = core.GuidanceState()  # a path that stops 8 m short of the goal, where the vehicle will hold
    core.set_waypoints(short, np.array([[0.0, 10.5], [0.0, 12.0]]), 1, 10.0)
    assert step(short, position=(0.0, 10.0)).slowed_for == "approach"


def test_clearing_a_vessels_way_is_not_slowed_by_the_approach_or_a_near_obstacle():
    p = core.GuidanceParams()
    kw = dict(picture_age_s=0.5, clearance_m=0.3, dist_goal_m=1.0, hit_radius_m=0.5, psi_rad=0.0,
              approach_fraction=0.1)
    assert core.surge_scale(p, **kw)[0] < 0.5
    assert core.surge_scale(p, **kw, clearing_way=True) == (1.0, "")
    kw["picture_age_s"] = 5.0  # an old picture still slows it: that is not knowing where the vessel is
    assert core.surge_scale(p, **kw, clearing_way=True)[1] == "lag"


def test_a_plan_that_gives_way_takes_the_way_off_until_a_plan_goes_on():
    st = core.GuidanceState()
    core.set_waypoints(st, np.array([[0.0, 5.0], [0.0, 20.0]]), 1, 9.0)
    assert step(st).state == "tracking"
    core.set_waypoints(st, np.array([[0.0, 0.0]]), 2, 9.5, mode=m.STOP)
    out = step(st)
    assert (out.state, out.surge_ref, out.head_ref) == ("giving_way", 0, 0)
    core.set_waypoints(st, np.array([[0.0, 0.0]]), 2, 9.8, found=False)  # a failed plan: still giving way
    assert step(st).state == "giving_way"
    core.set_waypoints(st, np.array([[0.0, 5.0], [0.0, 20.0]]), 3, 9.9)
    assert step(st).state == "tracking" and st.mode == m.TO_GOAL


def test_an_uncertain_estimate_confirms_its_arrival_at_rest():
    p = core.GuidanceParams(settle_s=8.0)  # off by default
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, 10.0)

    def at(now, y, sigma):
        core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, now)  # plans keep coming
        return core.update(s, p, now, position=np.array([0.0, y]), pose_stamp_s=now, heading_rad=0.0,
                           heading_stamp_s=now, goal_m=np.array([0.0, 20.0]), surge_ref=22, hit_radius_m=0.5,
                           position_sigma_m=sigma)

    out = at(10.0, 19.95, 0.3)  # inside, but the estimate is uncertain: thrust off, and wait
    assert (out.state, out.surge_ref, out.head_ref) == ("settling", 0, 0) and s.settles == 1
    assert at(10.0 + p.settle_s - 0.1, 19.9, 0.2).state == "settling"
    # averaged at rest, the estimate now puts it 0.3 m short (outside 0.5 - 2 x 0.12): on again
    out = at(10.0 + p.settle_s, 19.7, 0.12)
    assert out.state == "tracking" and s.phase == core.UNDER_WAY
    # one try only: inside again, it arrives at once (an estimate that stays uncertain settled
    # again and again, to the time limit)
    out = at(30.0, 19.95, 0.3)
    assert (out.state, out.arrived_by, s.settles) == ("arrived", "hit_radius", 1)
    # a sharp estimate arrives at once, as the paper's vehicle does
    sharp = core.GuidanceState()
    core.set_waypoints(sharp, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(sharp, position=(0.0, 19.8), position_sigma_m=0.05).state == "arrived"


def test_a_plan_out_of_a_vessels_way_ends_a_settling():
    # thrust off at a goal on an overtaken vessel's track let the vessel run the vehicle down
    p = core.GuidanceParams(settle_s=8.0)
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), 1, 10.0)
    assert step(s, position=(0.0, 19.95), position_sigma_m=0.3, params=p).state == "settling"
    core.set_waypoints(s, np.array([[0.0, 19.95], [3.0, 19.95]]), 2, 10.0, mode=m.CLEAR_WAY)
    out = step(s, position=(0.0, 19.95), position_sigma_m=0.3, params=p)
    assert out.state == "tracking" and out.surge_ref > 0 and s.phase == core.UNDER_WAY


def test_a_plan_out_of_a_vessels_way_undoes_an_arrival_and_the_goal_is_arrived_at_again():
    """Held at a goal on an overtaken vessel's track, the vehicle was run down within 3 s of
    arriving: a new plan out of the vessel's way takes it off the goal, and back after."""
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    assert step(s, position=(0.1, 19.8)).state == "arrived"
    core.set_waypoints(s, np.array([[0.1, 19.8], [3.0, 19.8]]), plan_id=2, stamp_s=10.0, mode=m.CLEAR_WAY)
    out = step(s, position=(0.1, 19.8))
    assert out.state == "tracking" and out.surge_ref > 0 and s.phase == core.UNDER_WAY
    core.set_waypoints(s, np.array([[3.0, 19.8], [0.0, 20.0]]), plan_id=3, stamp_s=10.0)  # it has passed
    assert step(s, position=(0.2, 20.0)).state == "arrived"


def test_back_on_the_way_to_the_goal_turning_away_from_it_is_no_overshoot():
    """Out of a vessel's way 1.6 m from the goal, then a plan to the goal: the vehicle is
    still moving away while it turns, and had arrived by the slip radius 2.5 m short (6 runs
    in 62 overtaking runs of the study). Only once nearer does getting farther count again."""
    s = core.GuidanceState()
    core.set_waypoints(s, np.array([[0.0, 19.0], [0.0, 20.0]]), plan_id=1, stamp_s=10.0)
    step(s, position=(0.0, 19.0))
    core.set_waypoints(s, np.array([[-1.5, 19.5], [-3.0, 19.5]]), plan_id=2, stamp_s=10.0, mode=m.CLEAR_WAY)
    step(s, position=(-1.6, 19.6))
    core.set_waypoints(s, np.array([[-1.8, 19.6], [0.0, 20.0]]), plan_id=3, stamp_s=10.0)
    assert [step(s, position=(x, 19.6)).state for x in (-1.6, -1.9, -2.2)] == ["tracking"] * 3
    # (0.6 m is wide of the hit radius: turned back for once, unless wide_slip_turns is 0)
    moos = core.GuidanceParams(wide_slip_turns=0)
    assert [step(s, position=(x, 19.8), params=moos).state for x in (-1.0, -0.6, -0.9)] == ["tracking", "tracking", "arrived"]
    assert s.arrived_by == "slip_radius"
