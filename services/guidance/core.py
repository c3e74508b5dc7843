"""Waypoint tracking (paper §4.2): constant surge (eq. 7) and a P heading controller
(eq. 2 and 9) toward the active waypoint, with a hit radius around each waypoint.

Beyond the paper: a waypoint also counts as reached when the vehicle has passed the line
through it square to the leg (MOOS-IvP's capture line), so an overshoot never makes the
vehicle turn back; the goal also when the vehicle, within the slip radius of it, starts to
get farther (MOOS-IvP's slip radius) by more than the estimate's own noise; the surge is
scaled down on the final approach (a vehicle without brakes coasts past a goal it reaches at
full speed), near obstacles, in sharp turns, and when the plan's picture is old; and the controller stops
when its inputs go stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...schemas.messages import CLEAR_WAY, KEEP, NARROW, STOP, TO_GOAL
from ..shared.geometry import bearing, heading_deviation


@dataclass(frozen=True)
class GuidanceParams:
    kh_per_deg: float = 2.0  # Kh of eq. 9: HeadRef per degree of psi
    head_ref_limit: int = 100
    pose_timeout_s: float = 1.0  # no pose (or heading) for this long: stop
    waypoints_timeout_s: float = 10.0  # no path message for this long: stop
    # MOOS-IvP's slip radius: within it of the goal, getting farther counts as arrived (a
    # fast vehicle that turns wider than the hit radius would otherwise circle the goal)
    slip_radius_m: float = 2.0
    # "Getting farther" means by more than this, or than slip_sigmas times the estimate's
    # sigma: a noisy estimate's jitter is not an overshoot
    slip_margin_m: float = 0.05
    slip_sigmas: float = 2.0
    # A pass that never came within the radius aimed at (the hit radius less aim_sigmas of the
    # estimate's sigma, on the estimate) turns back for the goal this many times before its
    # slip counts: with a metre of GPS noise, a wide pass's slip can end half a metre off
    wide_slip_turns: int = 1
    # An uncertain estimate aims inside the hit radius by aim_sigmas of its sigma (never below
    # aim_floor of the radius), so that the vehicle, not only its estimate, ends inside (at one
    # sigma, an estimate a quarter metre off leaves the vehicle outside the radius)
    aim_sigmas: float = 2.0
    aim_floor: float = 0.2
    # With an estimate that uncertain (sigma per axis, e.g. a GPS with a metre of noise),
    # reaching the hit radius is confirmed, once: the thrust off for settle_s, the vehicle
    # coasting to rest while the filter averages fixes at a standstill, then arrived if the
    # estimate still puts it inside the radius aimed at, or on again if not, to arrive the
    # next time it is inside. A plan out of a vessel's way ends it, as it undoes an arrival (8 s
    # of thrust off on a vessel's track is time for the vessel to run the vehicle down), and a
    # run settles once at most (an estimate that stays uncertain would settle again and
    # again). 0: off. With a metre of GPS noise it keeps the vehicle, not only its estimate,
    # inside the hit radius (docs/harbour.md)
    settle_sigma_m: float = 0.15
    settle_s: float = 8.0
    # Final approach: within approach_distance_m (along the path) of the goal the surge falls
    # linearly with the distance, to approach_surge_ref at the hit radius, so the vehicle
    # coasts into the hit radius instead of through it: it coasts speed x its surge time
    # constant (0: off, the paper's constant surge to the end)
    approach_distance_m: float = 4.0
    approach_surge_ref: int = 8
    # Near obstacles: the plan's clearance (the nearest obstacle's edge less the vehicle's
    # radius) below slow_clearance_m scales the surge down, to min_surge_fraction at none
    # (0: off). Leaving a berth, or squeezed past a pile, the vehicle goes slowly.
    slow_clearance_m: float = 1.0
    min_surge_fraction: float = 0.35
    # A sharp turn (the waypoint more than slow_turn_deg off the bow, as when turning back
    # to a point overshot) is made at min_surge_fraction: at full surge the turning circle
    # of a boat without brakes sweeps metres sideways (0: off)
    slow_turn_deg: float = 60.0
    # The picture the waypoints come from (the ping the latest plan was made on) ages when the
    # computer falls behind or the sonar drops pings: beyond slow_picture_age_s the surge is
    # scaled down, linearly to nothing at stop_picture_age_s, where the vehicle stops until a
    # fresher plan comes. (Normally a plan's picture is at most the re-plan period old.)
    slow_picture_age_s: float = 3.0
    stop_picture_age_s: float = 6.0

    def __post_init__(self):
        if not (0 < self.slow_picture_age_s < self.stop_picture_age_s):
            raise ValueError("slow_picture_age_s must be positive and below stop_picture_age_s")
        for name in ("slip_margin_m", "slip_sigmas", "aim_sigmas", "aim_floor", "approach_distance_m", "slow_clearance_m",
                     "slow_turn_deg", "settle_sigma_m", "settle_s", "wide_slip_turns"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative")
        if not 1 <= self.approach_surge_ref <= 100:
            raise ValueError("approach_surge_ref must be in [1, 100]")
        if not 0 < self.min_surge_fraction <= 1:
            raise ValueError("min_surge_fraction must be in (0, 1]")


@dataclass(frozen=True)
class Output:
    surge_ref: int
    head_ref: int
    state: str
    psi_rad: float = 0.0
    psi_r_rad: float = 0.0
    heading_rad: float = 0.0
    active_waypoint: int = -1
    waypoint_m: tuple[float, float] = (0.0, 0.0)
    distance_to_goal_m: float = -1.0
    slowed_for: str = ""  # why the surge was scaled down: "lag" (an old picture), "clearance", "approach", "turn"
    arrived_by: str = ""  # "hit_radius" or "slip_radius" once arrived


@dataclass
class GuidanceState:
    waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    plan_id: int = -1
    active: int = 0
    waypoints_stamp_s: float = -math.inf
    phase: str = "under_way"  # UNDER_WAY, SETTLING (the thrust off to confirm an arrival) or ARRIVED
    closest_to_goal_m: float = math.inf
    picture_stamp_s: float = -math.inf  # stamp of the ping the latest plan was made on
    clearance_m: float = math.inf  # the latest plan's, at its pose
    goal_unreachable: bool = False  # the latest plan's verdict
    mode: str = TO_GOAL  # the latest found plan's (Path.mode): what to do with its waypoints
    arrived_by: str = ""  # once ARRIVED: "hit_radius" or "slip_radius"
    settling_since_s: float = -math.inf  # when the latest SETTLING began (settle_s)
    settles: int = 0  # confirmations begun
    slip_below_m: float = math.inf  # on again after one: no slip until nearer than this
    slip_rearm: bool = False  # back on a plan to the goal: slip_below_m from where the vehicle is
    wide_slips: int = 0  # passes wide of the goal turned back for (wide_slip_turns)


TOWARDS_GOAL = (TO_GOAL, NARROW)  # the modes whose waypoints go to the goal
UNDER_WAY, SETTLING, ARRIVED = "under_way", "settling", "arrived"  # GuidanceState.phase


def to_goal(state: GuidanceState) -> bool:
    return state.mode in TOWARDS_GOAL


def head_ref(psi_rad: float, kh_per_deg: float, limit: int) -> int:
    """Eq. (9), HeadRef = Kh * psi, as the integer the thrust mapping takes, limited."""
    return int(max(-limit, min(limit, round(kh_per_deg * math.degrees(psi_rad)))))


def set_waypoints(state: GuidanceState, waypoints: np.ndarray, plan_id: int, stamp_s: float,
                  found: bool = True, picture_stamp_s: float | None = None, clearance_m: float = math.inf,
                  goal_unreachable: bool = False, mode: str = TO_GOAL) -> None:
    """Take the planner's latest answer. A new plan restarts at its first waypoint. A
    failed plan (the planner's previous waypoints again, paper step 12.4) keeps the
    waypoint being tracked, and never wipes the waypoints guidance holds: a planner that
    restarted has no previous waypoints to send, and stopping there, inside a protection
    zone, would leave the vehicle stuck where no path can start. A new plan out of a
    vessel's way undoes an arrival."""
    state.waypoints_stamp_s = stamp_s
    state.picture_stamp_s = stamp_s if picture_stamp_s is None else picture_stamp_s
    state.clearance_m = clearance_m
    state.goal_unreachable = goal_unreachable
    if found and mode != KEEP:  # a failed plan re-sends the waypoints of the last found one: what they are stays
        # back on the way to the goal from elsewhere (out of a vessel's way, say): the vehicle
        # is still turning away from it, which is no overshoot
        state.slip_rearm = state.slip_rearm or (mode in TOWARDS_GOAL and not to_goal(state))
        state.mode = mode
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    same = waypoints.shape == state.waypoints.shape and np.array_equal(waypoints, state.waypoints)
    if same or (not found and (len(waypoints) == 0 or plan_id == state.plan_id)):
        # plan ids restart with the planner, so only a failed plan is matched by id alone
        return
    state.waypoints = waypoints
    state.plan_id = plan_id
    state.active = 0
    if found and mode == CLEAR_WAY and state.phase == ARRIVED:
        # at the goal in a vessel's way: out of it, and back once it has passed (a vehicle that
        # holds at a goal on a vessel's track is run down)
        state.phase, state.arrived_by = UNDER_WAY, ""


def _advance(state: GuidanceState, position: np.ndarray, hit_radius_m: float) -> None:
    wps = state.waypoints
    while state.active < len(wps) - 1:
        p = wps[state.active]
        if np.hypot(*(position - p)) <= hit_radius_m:
            state.active += 1
            continue
        prev = wps[state.active - 1] if state.active > 0 else None
        leg = p - prev if prev is not None else wps[state.active + 1] - p
        if prev is not None and np.dot(position - p, leg) > 0:
            state.active += 1  # passed the capture line
            continue
        break


def _rearm_slip(state: GuidanceState, dist_goal: float, margin: float) -> None:
    """The slip radius judged afresh from here: no slip until nearer than now by `margin`."""
    state.closest_to_goal_m = dist_goal
    state.slip_below_m = dist_goal - margin


def update(state: GuidanceState, params: GuidanceParams, now: float, *, position: np.ndarray | None,
           pose_stamp_s: float, heading_rad: float | None, heading_stamp_s: float,
           goal_m: np.ndarray | None, surge_ref: int, hit_radius_m: float, active: bool = True,
           position_sigma_m: float = -1.0) -> Output:
    """One control step. `position_sigma_m`: the estimate's 1-sigma per axis (-1: unknown)."""
    if not active:
        return Output(0, 0, "stopped", heading_rad=heading_rad or 0.0)
    if goal_m is None or position is None or heading_rad is None:
        return Output(0, 0, "waiting")
    if now - pose_stamp_s > params.pose_timeout_s or now - heading_stamp_s > params.pose_timeout_s:
        return Output(0, 0, "stale_pose", heading_rad=heading_rad)
    dist_goal = float(np.hypot(*(position - goal_m)))
    margin = max(params.slip_margin_m, params.slip_sigmas * position_sigma_m)
    if state.slip_rearm:
        state.slip_rearm = False
        _rearm_slip(state, dist_goal, margin)
    # getting farther on a plan that does not go to the goal (out of a zone or a vessel's way,
    # or held off a blocked goal) is not an overshoot
    slipping = (state.closest_to_goal_m <= params.slip_radius_m and dist_goal > state.closest_to_goal_m + margin
                and to_goal(state) and state.closest_to_goal_m < state.slip_below_m)
    # an uncertain estimate aims inside the hit radius (aim_sigmas, aim_floor)
    goal_radius = max(params.aim_floor * hit_radius_m, hit_radius_m - params.aim_sigmas * max(0.0, position_sigma_m))
    if slipping and state.closest_to_goal_m > goal_radius and state.wide_slips < params.wide_slip_turns:
        state.wide_slips += 1  # wide of the goal: back for it
        _rearm_slip(state, dist_goal, margin)
        slipping = False
    # the nearest yet, on the way to the goal: a plan that takes the vehicle elsewhere restarts it
    state.closest_to_goal_m = min(state.closest_to_goal_m, dist_goal) if to_goal(state) else dist_goal
    held = _arrival(state, params, now, dist_goal, goal_radius, slipping, margin, hit_radius_m, position_sigma_m)
    if held:
        return Output(0, 0, held, heading_rad=heading_rad, distance_to_goal_m=dist_goal,
                      arrived_by=state.arrived_by if held == "arrived" else "")
    if len(state.waypoints) == 0:
        return Output(0, 0, "waiting", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    if now - state.waypoints_stamp_s > params.waypoints_timeout_s:
        return Output(0, 0, "stale_waypoints", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    if state.mode == STOP:  # no thrust until a plan goes on (astern of the vessel, once it has crossed)
        return Output(0, 0, "giving_way", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    _advance(state, position, hit_radius_m)
    clearing_way = state.mode == CLEAR_WAY
    wp = state.waypoints[state.active]
    last = state.active == len(state.waypoints) - 1
    if last and (np.hypot(*(wp - goal_m)) <= hit_radius_m or (to_goal(state) and dist_goal <= hit_radius_m)):
        # the path ends at the goal: steer for the goal itself, inside the hit radius; and so
        # within the hit radius of it, where a plan's end is no better than the goal (a goal just
        # astern of the sonar is planned to the fan's nearest cell, 0.5 m off: the vehicle held
        # there 0.3 m from the goal and drifted out by the slip radius, 0.52 m off)
        wp = np.asarray(goal_m, float)
    elif last and np.hypot(*(position - wp)) <= hit_radius_m:
        # the end of a path that stops short of the goal: wait there for a better plan
        return Output(0, 0, "goal_unreachable" if state.goal_unreachable else "holding", heading_rad=heading_rad,
                      active_waypoint=state.active, waypoint_m=(float(wp[0]), float(wp[1])),
                      distance_to_goal_m=dist_goal)
    psi_r = bearing(position, wp)
    psi = heading_deviation(heading_rad, psi_r)
    age = now - state.picture_stamp_s
    if age > params.stop_picture_age_s:
        return Output(0, 0, "stale_picture", psi, psi_r, heading_rad, state.active, (float(wp[0]), float(wp[1])),
                      dist_goal, "lag")
    # the approach is judged on the way left to go: a goal 3 m away behind a wall is not near;
    # a path that stops short of the goal ends where the vehicle will hold, approached alike
    legs = state.waypoints[state.active:]
    to_go = float(np.hypot(*(position - wp)) + np.sum(np.hypot(*np.diff(legs, axis=0).T)))
    if np.hypot(*(legs[-1] - goal_m)) <= hit_radius_m:
        to_go += float(np.hypot(*(legs[-1] - goal_m)))
    scale, slowed = surge_scale(params, age, state.clearance_m, to_go, hit_radius_m, psi,
                                approach_fraction=min(1.0, params.approach_surge_ref / max(1, abs(surge_ref))),
                                clearing_way=clearing_way, narrow=state.mode == NARROW)
    surge = int(round(surge_ref * scale))
    return Output(surge, head_ref(psi, params.kh_per_deg, params.head_ref_limit), "tracking",
                  psi, psi_r, heading_rad, state.active, (float(wp[0]), float(wp[1])), dist_goal, slowed)


def _arrival(state: GuidanceState, params: GuidanceParams, now: float, dist_goal: float, goal_radius: float,
             slipping: bool, margin: float, hit_radius_m: float, position_sigma_m: float) -> str:
    """Whether the vehicle holds at the goal: "settling" (the thrust off to confirm it with an
    uncertain estimate, settle_s), "arrived", or "" (on). Out of a vessel's way comes first,
    before an arrival or its confirmation."""
    clearing_way = state.mode == CLEAR_WAY
    if state.phase == SETTLING and clearing_way:
        state.phase = UNDER_WAY
    if state.phase == SETTLING:
        if now - state.settling_since_s < params.settle_s and now >= state.settling_since_s:
            return SETTLING
        state.phase = UNDER_WAY  # settled: the estimate, averaged at rest, decides
        if dist_goal <= goal_radius:
            state.phase, state.arrived_by = ARRIVED, "hit_radius"
        else:  # on again: turning back for the goal is no overshoot, until it has come nearer
            _rearm_slip(state, dist_goal, margin)
            slipping = False
    elif (state.phase != ARRIVED and dist_goal <= hit_radius_m and params.settle_s > 0 and state.settles == 0
          and position_sigma_m >= params.settle_sigma_m and not clearing_way):
        state.phase, state.settling_since_s = SETTLING, now
        state.settles += 1
        return SETTLING
    if state.phase != ARRIVED and (dist_goal <= goal_radius or slipping) and not clearing_way:
        state.phase = ARRIVED  # hold: no surge, no turning (the paper's vehicle has no brakes)
        state.arrived_by = "hit_radius" if dist_goal <= goal_radius else "slip_radius"
    return ARRIVED if state.phase == ARRIVED else ""


def surge_scale(params: GuidanceParams, picture_age_s: float, clearance_m: float, dist_goal_m: float,
                hit_radius_m: float, psi_rad: float, *, approach_fraction: float,
                clearing_way: bool = False, narrow: bool = False) -> tuple[float, str]:
    """The fraction of SurgeRef to drive at, and why it is below 1 (the strongest reason).
    `psi_rad`: the waypoint off the bow; `approach_fraction`: the fraction to reach the hit
    radius at. `clearing_way`: the plan is out of a moving vessel's way, which comes nearer
    however slowly the vehicle goes: neither a near obstacle nor the short way left slows it.
    `narrow`: the plan goes through a passage the protection zones close, at min_surge_fraction
    all the way (the plan's clearance is where the vehicle is; at 0.9 m/s the vehicle turned
    into a narrow passage's pile before the next plan saw it near)."""
    reasons = []
    if picture_age_s > params.slow_picture_age_s:
        reasons.append(((params.stop_picture_age_s - picture_age_s)
                        / (params.stop_picture_age_s - params.slow_picture_age_s), "lag"))
    low = params.min_surge_fraction
    if params.slow_clearance_m > 0 and clearance_m < params.slow_clearance_m and not clearing_way:
        reasons.append((low + (1 - low) * max(0.0, clearance_m) / params.slow_clearance_m, "clearance"))
    if params.approach_distance_m > hit_radius_m and dist_goal_m < params.approach_distance_m and not clearing_way:
        f = (dist_goal_m - hit_radius_m) / (params.approach_distance_m - hit_radius_m)
        reasons.append((approach_fraction + (1 - approach_fraction) * max(0.0, f), "approach"))
    if params.slow_turn_deg > 0 and abs(math.degrees(psi_rad)) > params.slow_turn_deg:
        reasons.append((low, "turn"))
    if narrow:
        reasons.append((low, "clearance"))
    if not reasons:
        return 1.0, ""
    scale, why = min(reasons)
    return max(0.0, min(1.0, scale)), why
