"""Waypoint tracking (paper §4.2): constant surge (eq. 7) and a P heading controller
(eq. 2 and 9) toward the active waypoint, with a hit radius around each waypoint.

Beyond the paper: a waypoint also counts as reached when the vehicle has passed the line
through it square to the leg (MOOS-IvP's capture line), so an overshoot never makes the
vehicle turn back; the goal also when the vehicle, within the slip radius of it, starts to
get farther (MOOS-IvP's slip radius); and the controller stops when its inputs go stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import bearing, heading_deviation


@dataclass(frozen=True)
class GuidanceParams:
    kh_per_deg: float = 2.0  # Kh of eq. 9: HeadRef per degree of psi
    head_ref_limit: int = 100
    pose_timeout_s: float = 1.0  # no pose (or heading) for this long: stop
    waypoints_timeout_s: float = 10.0  # no path message for this long: stop
    # MOOS-IvP's slip radius: within it of the goal, getting farther counts as arrived (a
    # fast vehicle that turns wider than the hit radius would otherwise circle the goal)
    slip_radius_m: float = 2.0
    # The picture the waypoints come from (the ping the latest plan was made on) ages when the
    # computer falls behind or the sonar drops pings: beyond slow_picture_age_s the surge is
    # scaled down, linearly to nothing at stop_picture_age_s, where the vehicle stops until a
    # fresher plan comes. (Normally a plan's picture is at most the re-plan period old.)
    slow_picture_age_s: float = 3.0
    stop_picture_age_s: float = 6.0

    def __post_init__(self):
        if not (0 < self.slow_picture_age_s < self.stop_picture_age_s):
            raise ValueError("slow_picture_age_s must be positive and below stop_picture_age_s")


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
    slowed_for: str = ""  # "lag": the surge was scaled down because the picture is old


@dataclass
class GuidanceState:
    waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    plan_id: int = -1
    active: int = 0
    waypoints_stamp_s: float = -math.inf
    arrived: bool = False
    closest_to_goal_m: float = math.inf
    picture_stamp_s: float = -math.inf  # stamp of the ping the latest plan was made on


def head_ref(psi_rad: float, kh_per_deg: float, limit: int) -> int:
    """Eq. (9), HeadRef = Kh * psi, as the integer the thrust mapping takes, limited."""
    return int(max(-limit, min(limit, round(kh_per_deg * math.degrees(psi_rad)))))


def set_waypoints(state: GuidanceState, waypoints: np.ndarray, plan_id: int, stamp_s: float,
                  found: bool = True, picture_stamp_s: float | None = None) -> None:
    """Take the planner's latest answer. A new plan restarts at its first waypoint. A
    failed plan (the planner's previous waypoints again, paper step 12.4) keeps the
    waypoint being tracked, and never wipes the waypoints guidance holds: a planner that
    restarted has no previous waypoints to send, and stopping there, inside a protection
    zone, would leave the vehicle stuck where no path can start."""
    state.waypoints_stamp_s = stamp_s
    state.picture_stamp_s = stamp_s if picture_stamp_s is None else picture_stamp_s
    waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    same = waypoints.shape == state.waypoints.shape and np.array_equal(waypoints, state.waypoints)
    if same or (not found and (len(waypoints) == 0 or plan_id == state.plan_id)):
        # plan ids restart with the planner, so only a failed plan is matched by id alone
        return
    state.waypoints = waypoints
    state.plan_id = plan_id
    state.active = 0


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


def update(state: GuidanceState, params: GuidanceParams, now: float, *, position: np.ndarray | None,
           pose_stamp_s: float, heading_rad: float | None, heading_stamp_s: float,
           goal_m: np.ndarray | None, surge_ref: int, hit_radius_m: float, active: bool = True) -> Output:
    """One control step."""
    if not active:
        return Output(0, 0, "stopped", heading_rad=heading_rad or 0.0)
    if goal_m is None or position is None or heading_rad is None:
        return Output(0, 0, "waiting")
    if now - pose_stamp_s > params.pose_timeout_s or now - heading_stamp_s > params.pose_timeout_s:
        return Output(0, 0, "stale_pose", heading_rad=heading_rad)
    dist_goal = float(np.hypot(*(position - goal_m)))
    slipping = state.closest_to_goal_m <= params.slip_radius_m and dist_goal > state.closest_to_goal_m + 0.05
    state.closest_to_goal_m = min(state.closest_to_goal_m, dist_goal)
    if state.arrived or dist_goal <= hit_radius_m or slipping:
        state.arrived = True  # hold: no surge, no turning (the paper's vehicle has no brakes)
        return Output(0, 0, "arrived", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    if len(state.waypoints) == 0:
        return Output(0, 0, "waiting", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    if now - state.waypoints_stamp_s > params.waypoints_timeout_s:
        return Output(0, 0, "stale_waypoints", heading_rad=heading_rad, distance_to_goal_m=dist_goal)
    _advance(state, position, hit_radius_m)
    wp = state.waypoints[state.active]
    if state.active == len(state.waypoints) - 1 and np.hypot(*(position - wp)) <= hit_radius_m:
        # the end of a path that stops short of the goal: wait there for a better plan
        return Output(0, 0, "holding", heading_rad=heading_rad, active_waypoint=state.active,
                      waypoint_m=(float(wp[0]), float(wp[1])), distance_to_goal_m=dist_goal)
    psi_r = bearing(position, wp)
    psi = heading_deviation(heading_rad, psi_r)
    age = now - state.picture_stamp_s
    if age > params.stop_picture_age_s:
        return Output(0, 0, "stale_picture", psi, psi_r, heading_rad, state.active, (float(wp[0]), float(wp[1])),
                      dist_goal, "lag")
    surge, slowed = int(surge_ref), ""
    if age > params.slow_picture_age_s:
        scale = (params.stop_picture_age_s - age) / (params.stop_picture_age_s - params.slow_picture_age_s)
        surge, slowed = int(round(surge_ref * scale)), "lag"
    return Output(surge, head_ref(psi, params.kh_per_deg, params.head_ref_limit), "tracking",
                  psi, psi_r, heading_rad, state.active, (float(wp[0]), float(wp[1])), dist_goal, slowed)
