"""The planner's decision at a ping (services/planner/decide.py), situation by situation."""

import math

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.schemas.messages import APPROACH_BLOCKED, APPROACH_UNREACHABLE, CLEARING_WAY, GIVING_WAY
from sonarnav.services.shared.fan import FanGeometry
from sonarnav.services.planner.decide import Goal, Mind, decide, mode_of
from sonarnav.services.planner.memory import ObstacleMemory
from sonarnav.services.planner.params import PlannerServiceParams
from sonarnav.services.planner import scene
from sonarnav.services.planner.scene import Picture
from sonarnav.services.planner.zones import Pose, Zone, swept_zones
from sonarnav.services.tracking.core import Tracker, TrackerParams

GEOM = FanGeometry()
HERE = Pose(0.0, 0.0, 0.0)
GOAL = Goal(np.array([0.0, 20.0]), 1.3)
WALL = [Zone((float(x), 12.0), (1.2, 1.2)) for x in np.arange(-22, 22.1, 1.5)]  # across the view, no gap
ACROSS = ((-30.0, 6.0), (30.0, 6.0))  # a barrier of the rules across the whole view
CROSSING = (np.array([10.0, 8.0]), np.array([-0.5, 0.0]), 2.5)  # from starboard, its zone's radius


def once(picture, params=PlannerServiceParams(), speed=0.3, mind=None):
    return decide(GEOM, picture, HERE, GOAL, mind or Mind(), 0.0, speed, params)[0]


@pytest.mark.parametrize("label, picture, params, speed, reason, rules, cleared, gave", [
    ("open water: straight to the goal",
     Picture([], []), PlannerServiceParams(), 0.3, "", "", False, False),
    ("a pile ahead: round it", Picture([Zone((0.0, 10.0), (2.5, 2.5))], [1], [False]),
     PlannerServiceParams(), 0.3, "", "", False, False),
    ("in a vessel's way: out of it first",
     Picture(swept_zones(Zone((-8.0, 3.0), (2.5, 2.5)), np.array([0.9, 0.0]), 4.0)[:1], [9], [True],
             way_zones=swept_zones(Zone((-8.0, 3.0), (2.5, 2.5)), np.array([0.9, 0.0]), 30.0),
             way_stay_sides=[(np.array([-8.0, 3.0]), np.array([0.9, 0.0]))]),
     PlannerServiceParams(), 0.3, CLEARING_WAY, "", True, False),
    ("the rules bar every way, and stopping keeps clear: take the way off",
     Picture([], [], barriers=[ACROSS], give_way=[CROSSING]), PlannerServiceParams(), 0.3, GIVING_WAY, "kept",
     False, True),
    ("the rules bar every way, stopping would not keep clear: approach as near as the rules let",
     Picture([], [], barriers=[ACROSS], give_way=[CROSSING]), PlannerServiceParams(), 2.5, APPROACH_UNREACHABLE,
     "kept", False, False),
    ("no way keeps the rules and no approach: not hitting anything first, without them",
     Picture([], [], barriers=[ACROSS]), PlannerServiceParams(approach_blocked_goal=False), 0.3, "", "yielded",
     False, False),
])
def test_the_decision_in_each_situation(label, picture, params, speed, reason, rules, cleared, gave):
    d = once(picture, params, speed)
    assert (d.plan.found, d.reason, d.rules, d.cleared_way, d.gave_way) == (True, reason, rules, cleared, gave), label
    assert not d.verdict_changed


def test_the_mind_given_is_left_as_it_was_and_the_new_one_carries_on():
    mind = Mind()
    d, after = decide(GEOM, Picture([Zone((0.0, 10.0), (2.5, 2.5))], [4], [False]), HERE, GOAL, mind, 0.0, 0.3,
                      PlannerServiceParams())
    assert mind.search.plans == 0 and mind.commitments == {} and mind.reach.since_s is None
    assert after.search.plans == 1 and after.search is d.plan.state and set(after.commitments) == {4}


def hold_on(picture, until_s, params=PlannerServiceParams()):
    """Decisions every 1.6 s from the same place; the decisions and the last mind."""
    mind, out = Mind(), []
    for t in np.arange(0.0, until_s, 1.6):
        d, mind = decide(GEOM, picture, HERE, GOAL, mind, float(t), 0.0, params)
        out.append((float(t), d))
    return out, mind


def test_a_goal_walled_off_in_view_is_declared_unreachable_after_its_time_and_held_short_of():
    decisions, mind = hold_on(Picture(WALL, [None] * len(WALL), [False] * len(WALL)), 40.0)
    changed = [t for t, d in decisions if d.verdict_changed]
    assert len(changed) == 1 and 30.0 <= changed[0] < 32.0  # unreachable_after_s
    assert mind.reach.unreachable and np.allclose(mind.hold_w, HERE.position)
    before = [d.reason for t, d in decisions if t <= changed[0]]
    after = [d.reason for t, d in decisions if t > changed[0]]
    assert set(before) == {APPROACH_UNREACHABLE} and set(after) == {APPROACH_UNREACHABLE}
    assert all(np.hypot(*d.plan.waypoints_world_m[-1]) < 0.2 for t, d in decisions if t > changed[0])  # held


@pytest.mark.parametrize("moving, unreachable", [(False, True), (True, False)])
def test_whether_a_goal_under_an_obstacle_is_out_of_reach_is_for_what_stands_still(moving, unreachable):
    """An obstacle on the goal for 40 s: a pile makes it unreachable; a passing vessel does not."""
    decisions, mind = hold_on(Picture([Zone((0.0, 20.0), (2.5, 2.5))], [3], [moving]), 40.0)
    assert {d.reason for _, d in decisions} == {APPROACH_BLOCKED}
    assert mind.reach.unreachable is unreachable


@pytest.mark.parametrize("found, reason, mode", [
    (True, "", m.TO_GOAL), (True, m.NARROW_PASSAGE, m.NARROW), (True, m.CLEARING_WAY, m.CLEAR_WAY),
    (True, m.GIVING_WAY, m.STOP), (True, m.LEAVING_ZONE, m.ELSEWHERE), (True, m.APPROACH_BLOCKED, m.ELSEWHERE),
    (True, m.APPROACH_UNREACHABLE, m.ELSEWHERE), (False, m.START_BLOCKED, m.KEEP), (False, m.UNREACHABLE, m.KEEP),
    (False, m.GOAL_BLOCKED, m.KEEP)])
def test_what_guidance_is_to_do_follows_from_why(found, reason, mode):
    assert mode_of(found, reason) == mode


def test_a_snapshot_picture_is_all_standing():
    """Without tracking's velocities (the paper's snapshots), every zone stands still: judged
    facing the goal, and narrowed for a passage, as a pile is."""
    params = PlannerServiceParams(velocity_aware=False, tracking=TrackerParams(persist_hits=1, persist_of=1))
    tracker = Tracker(params.tracking)
    seen = [m.Obstacle(shape="circle", center_m=(0.0, 10.0), semi_axes_m=(0.5, 0.5), protection_semi_axes_m=(2.5, 2.5))]
    assigned = tracker.update(scene.measurements(seen, HERE, 0.1, math.radians(1.0)), 0.0, lambda xy: True)
    pic = scene.picture(seen, assigned, tracker, scene.Scene(), ObstacleMemory(GEOM, 60.0), HERE, np.zeros(2),
                        0.0, 0.5, params)
    assert len(pic.zones) == 1 and pic.standing == pic.zones
