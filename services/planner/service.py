"""planner: re-plans with A* in the sonar view as obstacle frames arrive (paper §3),
every `replan_period_s` of the mission (1.6 s, the paper's) or on every frame (0)."""

from __future__ import annotations

import bisect
import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ...schemas import messages as m
from ..fan import FanGeometry
from ..geometry import bearing, vehicle_to_world, world_to_vehicle
from ..runtime import Service
from ..estimator.core import latlon_to_local
from ..tracking.core import (Measurement, Report, Tracker, TrackerParams, restore_tracker, sonar_covariance,
                             to_avoid, tracker_record)
from . import astar, colregs, core

log = logging.getLogger(__name__)
STATE_FILE = "planner-state.msgpack"  # in the runtime's state_dir: survives a crash and restart
STATE_VERSION = 1
FACING_MARGIN_M = 1.0  # a goal out of the sector this much inside the view's range is judged facing it


@dataclass(frozen=True)
class AisUse:
    """How other vessels' AIS reports (`sensors/ais/report`) feed the tracker."""

    enabled: bool = True
    # a report's position is the vessel's own GNSS, at its antenna, not its centre: a metre
    # or two off (its zone, r_pro from that position, is not grown for it: grown by two
    # sigma, a zone took in the vehicle that had just overtaken the vessel, and no way out
    # of the vessel's way was found)
    position_sigma_m: float = 1.5
    # speed over ground to 0.1 knot, from the vessel's GNSS; a track is moving when its speed
    # is three of these (at 0.15, a vessel at 0.3 m/s that ran into the vehicle was not)
    velocity_sigma_m_s: float = 0.05
    default_length_m: float = 5.0  # a vessel that has not sent its size is taken for this long
    range_m: float = 150.0  # reports from farther off are ignored

    def __post_init__(self):
        for name in ("position_sigma_m", "velocity_sigma_m_s", "default_length_m", "range_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)}")


@dataclass(frozen=True)
class PlannerServiceParams:
    pose_history_s: float = 5.0  # poses kept to find the one each ping was taken at
    max_pose_gap_s: float = 1.0  # no pose within this of a ping: do not plan on it
    neighbours: int = 8  # 8: the paper's 4-geometry; 16 or 24: its 8-geometry (the 5x5 neighbourhood)
    smooth_path: bool = True  # line-of-sight shortening of the A* path before placing waypoints
    approach_blocked_goal: bool = True  # a blocked or walled-off goal: go as near as is safe, then hold
    # inside a protection zone (a start at a berth, a cut-in while rounding): plan the way out,
    # never into the obstacle grown by the vehicle's radius; false: the paper's "no path"
    leave_zones: bool = True
    obstacle_memory_s: float = 60.0  # zones outside the sonar's sector are kept this long; 0: the current frame only
    # beyond the paper's snapshots: a tracked moving obstacle's zone covers where it will be
    # over `horizon_s`; `min_speed_m_s` (and three times its uncertainty, and against the
    # rest of the scene) is what counts as moving
    velocity_aware: bool = True
    horizon_s: float = 10.0
    min_speed_m_s: float = 0.05
    # a plan may pass a tracked obstacle on the other side than the last plan did only if
    # holding to the old side makes the path this much longer (a fraction); 0: no commitment
    side_hysteresis: float = 0.15
    beam_width_deg: float = 1.0  # the sonar's: a detection's bearing is known to a beam
    # fault drills only: sleep this long before each plan, as a computer too slow for the
    # pipeline would take (0 in any real use)
    drill_delay_s: float = 0.0
    # the goal is declared unreachable (Path.goal_unreachable; the mission service tells the
    # shore) after this long of plans finding it blocked or walled off in view; 0: never
    unreachable_after_s: float = 30.0
    tracking: TrackerParams = TrackerParams()
    # the rules of the road for tracked vessels (head-on: port to port; crossing from
    # starboard: give way astern); a plan that cannot keep them is made without
    colregs: colregs.ColregsParams = colregs.ColregsParams()
    # with persistence on (tracking.persist_hits > 1), an obstacle this close is avoided from
    # its first ping: there is no time to wait for a second
    one_ping_within_m: float = 5.0
    # a zone reaches at least this far beyond the obstacle grown by the vehicle's radius: the
    # paper's r_pro is counted from an obstacle's centre, so round a big one (a pontoon's face
    # fitted with one circle) it would end at the obstacle's own surface
    min_clearance_m: float = 0.5
    # a goal the protection zones put out of reach is planned to through a passage the
    # standing obstacles leave room in, their zones narrowed to their core plus
    # narrow_clearance_m (core.NARROW_PASSAGE), once the full zones have kept it out of reach,
    # and the vehicle held as near as they allow, for narrow_after_s (core.Reachability.squeeze;
    # tried at once, a goal inside a ring of piles was no longer found out of reach, and the
    # quay's berth was left nearer the pontoon than it lay). Not once the goal is found out of
    # reach, and given up when squeezing brings the vehicle no nearer. At 0.5 m of clearance,
    # with 0.3-1 m of GPS noise, a channel's fairway pile and a ring's piles were touched; at
    # 0.8 m over the Monte Carlo draws' channels and rings none was (docs/harbour.md)
    narrow_passages: bool = True
    narrow_clearance_m: float = 0.8
    narrow_after_s: float = 10.0
    # giving way by taking the way off (see core.GIVING_WAY): the vehicle, its thrust off,
    # comes to rest within about this many seconds of its speed (the hull's surge time constant)
    stop_coast_s: float = 3.0
    ais: AisUse = AisUse()

    def __post_init__(self):
        if self.neighbours not in astar.NEIGHBOURHOODS:
            raise ValueError(f"neighbours must be one of {sorted(astar.NEIGHBOURHOODS)}, not {self.neighbours}")
        for name in ("horizon_s", "min_speed_m_s", "side_hysteresis", "drill_delay_s", "unreachable_after_s",
                     "min_clearance_m", "stop_coast_s", "narrow_after_s", "narrow_clearance_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")


@dataclass
class Picture:
    """What one plan is made with, vehicle frame of the ping: the zones, for each the id of
    the track it stands for (None for the extra circles of a swept zone and for zones without
    a track), the barriers the rules of the road put by vessels, and, where the vehicle is in
    a moving vessel's way, that vessel's zone swept over the whole horizon and its centre and
    velocity (in way_sides for the rules' port-side vessels, in way_stay_sides for the others)."""

    zones: list
    ids: list
    moving: list = field(default_factory=list)  # for each zone: it stands for a moving track (or sweeps one)
    barriers: list = field(default_factory=list)
    way_zones: list = field(default_factory=list)
    way_sides: list = field(default_factory=list)
    way_stay_sides: list = field(default_factory=list)  # the other vessels in whose way it is
    give_way: list = field(default_factory=list)  # (centre, velocity, zone radius) of each vessel we give way to


class PoseHistory:
    """Pose estimates by stamp, to carry each ping's view to the world with the pose the
    vehicle had when the ping was taken (eq. 5), not the one it has when planning ends."""

    def __init__(self, keep_s: float):
        self.keep_s = keep_s
        self.stamps: deque[float] = deque()
        self.poses: deque[core.Pose] = deque()

    def add(self, msg: m.PoseEstimate) -> None:
        if self.stamps and msg.stamp_s < self.stamps[-1]:
            self.stamps.clear()  # time went backwards: a new simulation
            self.poses.clear()
        self.stamps.append(msg.stamp_s)
        self.poses.append(core.Pose(msg.x_m, msg.y_m, msg.heading_rad))
        while self.stamps and self.stamps[0] < msg.stamp_s - self.keep_s:
            self.stamps.popleft()
            self.poses.popleft()

    def velocity(self, span_s: float = 3.0) -> np.ndarray:
        """The vehicle's velocity over the last `span_s` of poses (world frame, m/s); zero
        with less than a second of them."""
        if not self.stamps or self.stamps[-1] - self.stamps[0] < 1.0:
            return np.zeros(2)
        i = bisect.bisect_left(self.stamps, self.stamps[-1] - span_s)
        dt = self.stamps[-1] - self.stamps[i]
        return (self.poses[-1].position - self.poses[i].position) / dt

    def at(self, stamp_s: float, max_gap_s: float) -> core.Pose | None:
        if not self.stamps:
            return None
        i = bisect.bisect_left(self.stamps, stamp_s)
        best = min((j for j in (i - 1, i) if 0 <= j < len(self.stamps)), key=lambda j: abs(self.stamps[j] - stamp_s))
        return self.poses[best] if abs(self.stamps[best] - stamp_s) <= max_gap_s else None


class Planner(Service):
    name = "planner"
    Params = PlannerServiceParams
    subscribes = ("perception/obstacles", "nav/pose", "mission/current", "sensors/ais/report")
    publishes = ("planning/path", "perception/tracks")

    def __init__(self, params: PlannerServiceParams, bus):
        super().__init__(params, bus)
        astar.warm_up()
        astar.smooth_path(np.ones((3, 3), np.uint8), np.array([[0, 0], [1, 1], [2, 2]], np.int32))
        self.geometry = FanGeometry()
        # a first plan here, so that the first ping's is not late (the view's tables, the
        # search's arrays)
        core.plan(self.geometry, core.PlannerState(), [], core.Pose(0.0, 0.0, 0.0), np.array([0.0, 10.0]), 1.3)
        # and the sides it passes tracks on, which that plan has none of (6 ms, loading the compiled code)
        core.passing_sides_of(np.array([[0.0, 0.0], [0.0, 10.0]]), np.array([[1.0, 5.0]]), np.array([2.0]))
        self.state = core.PlannerState()
        self.poses = PoseHistory(params.pose_history_s)
        self.memory = core.ObstacleMemory(self.geometry, params.obstacle_memory_s)
        self.tracker = Tracker(params.tracking)
        self.commitments: dict[int, int] = {}  # track id -> the side the last plan passed it on
        self.sides = {"kept": 0, "switched": 0}
        self.encounters: dict[int, colregs.Encounter] = {}  # track id -> its encounter, this ping
        self.rules = {"kept": 0, "yielded": 0}  # plans made under the rules of the road, and without them
        self.against_scene: set[int] = set()  # confirmed tracks moving against the scene's median (this ping)
        self.cleared_way = 0  # plans out of a vessel's way
        self.gave_way = 0  # plans that took the way off for a vessel (core.GIVING_WAY)
        self.last_plan_stamp: float | None = None
        self.skipped_no_pose = 0
        self.unconfirmed = 0  # detections not avoided: not yet persistent, and not close
        self.last_ms = 0.0
        self.restored_zones = 0
        self.reach = core.Reachability()
        self.hold_w: np.ndarray | None = None  # where to hold while the goal is out of reach
        self.ais_reports = {"taken": 0, "too_far": 0, "no_pose": 0}
        self.ais_vessels: set[int] = set()

    def on_message(self, suffix, msg, now):
        if suffix == "mission/current":
            if self.take_mission(msg):
                self.state = core.PlannerState()
                self.memory = core.ObstacleMemory(self.geometry, self.params.obstacle_memory_s)
                self.tracker = Tracker(self.params.tracking)
                self.commitments = {}
                self.encounters = {}
                self.last_plan_stamp = None
                self.reach = core.Reachability()
                self.hold_w = None
                self._restore(msg.mission_id)
        elif suffix == "nav/pose":
            self.poses.add(msg)
        elif suffix == "perception/obstacles":
            self._on_obstacles(msg)
        elif suffix == "sensors/ais/report":
            self._on_ais(msg)

    def _on_ais(self, msg: m.AisReport) -> None:
        """Another vessel's report, to its track (world frame, the mission's origin)."""
        use, mission = self.params.ais, self.mission
        if not use.enabled or mission is None:
            return
        pose = self.poses.at(msg.stamp_s, self.params.max_pose_gap_s)
        if pose is None:
            self.ais_reports["no_pose"] += 1
            return
        xy = np.array(latlon_to_local(msg.latitude_deg, msg.longitude_deg, mission.origin_lat_deg,
                                      mission.origin_lon_deg))
        if float(np.hypot(*(xy - pose.position))) > use.range_m:
            self.ais_reports["too_far"] += 1
            return
        radius = 0.5 * max(msg.length_m, msg.beam_m) if msg.length_m > 0 else 0.5 * use.default_length_m
        velocity = msg.speed_m_s * np.array([math.sin(msg.course_rad), math.cos(msg.course_rad)])
        track = self.tracker.report(Report(msg.mmsi, msg.stamp_s, tuple(xy), tuple(velocity), use.position_sigma_m,
                                           use.velocity_sigma_m_s, radius, mission.protection_radius_m))
        if msg.mmsi not in self.ais_vessels:
            self.ais_vessels.add(msg.mmsi)
            log.info("planner: AIS vessel %d at (%.1f, %.1f) m, %.2f m/s: track %d", msg.mmsi, *xy, msg.speed_m_s,
                     track.id)
        self.ais_reports["taken"] += 1

    def _on_obstacles(self, msg: m.Obstacles) -> None:
        mission = self.mission
        if mission is None:
            return
        pose = self.poses.at(msg.stamp_s, self.params.max_pose_gap_s)
        if pose is None:
            self.skipped_no_pose += 1
            return
        tracks = self._track(msg, pose)  # every ping, for the velocities
        if self.last_plan_stamp is not None and msg.stamp_s < self.last_plan_stamp:
            self.last_plan_stamp = None  # the clock restarted
        if self.last_plan_stamp is not None and msg.stamp_s - self.last_plan_stamp < mission.replan_period_s - 1e-6:
            return
        if self.params.drill_delay_s > 0:
            time.sleep(self.params.drill_delay_s)
        t0 = time.perf_counter()
        picture = self._zones(msg, pose, tracks)
        zones, ids, rule_barriers = picture.zones, picture.ids, picture.barriers
        # what stands still at its least, for a passage its full zones close (core.NARROW_PASSAGE);
        # not once the goal is found out of reach: only the full zones undo that (a ring's
        # passages, tried from its hold point, undid the verdict, and the boat went round the
        # ring, seeing other gaps, to the time limit)
        narrow = ([core.narrowed(z, self.params.narrow_clearance_m) if not moving else z
                   for z, moving in zip(zones, picture.moving)]
                  if self.params.narrow_passages and self.reach.squeeze and not self.reach.unreachable else None)
        options = dict(smooth=self.params.smooth_path, approach=self.params.approach_blocked_goal,
                       neighbours=self.params.neighbours, leave_zones=self.params.leave_zones, narrow_zones=narrow)
        goal_w = np.array(mission.goal_m, float)
        holding = self.hold_w is not None  # set exactly while the goal is declared unreachable
        # a goal out of reach: plan to the hold point (round the zones, as to any goal)
        args = (self.geometry, self.state, zones, ids, self.commitments, pose, self.hold_w if holding else goal_w,
                mission.waypoint_spacing_m, self.params.side_hysteresis)
        result = core.plan_clear_of(self.geometry, self.state, zones, picture.way_zones, pose,
                                    mission.waypoint_spacing_m, picture.way_sides, self.params.neighbours,
                                    self.params.smooth_path, picture.way_stay_sides) if picture.way_zones else None
        if result is not None:  # in a vessel's way: out of it first
            outcome, rule_barriers = "", []
            self.cleared_way += 1
            goal_evidence = core.goal_reason(self.geometry, zones, pose, goal_w, narrow)
        else:
            result, outcome = core.plan_with_commitment(*args, barriers=rule_barriers, **options)
            goal_evidence = result.reason
        # a vessel on or before the goal is passing: whether the goal is out of reach is a
        # matter for what stands still (a slow vessel that sailed over the goal for 30 s had
        # the goal declared unreachable, and the boat held 3 m off it)
        standing = [z for z, m in zip(zones, picture.moving) if not m]
        narrow_standing = [z for z, m in zip(narrow, picture.moving) if not m] if narrow is not None else None
        if any(picture.moving) and goal_evidence in core.GOAL_OUT_OF_REACH:
            goal_evidence = core.goal_reason(self.geometry, standing, pose, goal_w, narrow_standing)
        if rule_barriers:
            kept = result.found
            # the rules, not the zones, keep the plan from the goal (it stops short, by the
            # vessel's course ahead of it, where the vessel will be)
            barred = not kept or (result.reason in core.GOAL_OUT_OF_REACH and
                                  core.goal_reason(self.geometry, zones, pose, goal_w, narrow)
                                  not in core.GOAL_OUT_OF_REACH)
            if barred and self._stop_keeps_clear(picture, zones):
                # no way in view keeps the rules (astern of a vessel from abeam is outside the
                # sonar's sector): take the way off and let it cross (rule 8(e)), rather than
                # turn away ahead of it, where it is then the one overtaking us
                result, outcome, kept = core.stop_plan(self.geometry, self.state, pose), "", True
                self.gave_way += 1
            elif not kept:  # no way that keeps the rules: not hitting anything comes first
                result, outcome = core.plan_with_commitment(*args, **options)
            elif result.reason in core.GOAL_OUT_OF_REACH:
                # the rules bar the way for now, not the zones: that is no evidence that the
                # goal is out of reach (nor are the vessels, as above)
                goal_evidence = core.goal_reason(self.geometry, standing, pose, goal_w, narrow_standing)
            self.rules["kept" if kept else "yielded"] += 1
        if outcome:
            self.sides[outcome] += 1
        self.last_ms = (time.perf_counter() - t0) * 1e3
        self.last_plan_stamp = msg.stamp_s
        self._save()
        _, clamped = core.goal_in_view(self.geometry, goal_w, pose)
        goal_reason = core.goal_reason(self.geometry, zones, pose, goal_w, narrow) if holding else goal_evidence
        distance_m = float(np.hypot(*(pose.position - goal_w)))
        judged_in_view = not clamped
        if clamped and distance_m < self.geometry.max_range_m - FACING_MARGIN_M:
            # a goal in range but abeam or astern: what stands still, held round the vehicle and
            # seen facing the goal, may wall it off (beside a ring, its goal mostly out of the
            # sector, the vehicle gathered no evidence and went round it to the time limit). It
            # cannot open a way: what was never seen looks free
            facing = bearing(pose.position, goal_w)
            facing_reason = core.goal_reason(
                self.geometry, core.turned(standing, pose.heading_rad, facing), core.Pose(pose.x_m, pose.y_m, facing),
                goal_w, None if narrow_standing is None else core.turned(narrow_standing, pose.heading_rad, facing))
            if facing_reason in core.GOAL_OUT_OF_REACH:
                goal_reason, judged_in_view = facing_reason, True
        if self.reach.update(goal_reason, judged_in_view, msg.stamp_s, self.params.unreachable_after_s,
                             distance_m, self.params.narrow_after_s):
            if self.reach.unreachable:
                # where the vehicle is, or if that is inside a zone, the end of the approach
                inside = any(core.inside_zone(np.zeros(2), z) for z in zones)
                self.hold_w = result.waypoints_world_m[-1] if inside and result.found else pose.position
                log.warning("planner: goal %s unreachable: every plan for %.0f s found it %s; holding at (%.1f, %.1f) m",
                            list(mission.goal_m), self.params.unreachable_after_s, self.reach.evidence, *self.hold_w)
            else:
                self.hold_w = None
                log.info("planner: goal %s reachable again", list(mission.goal_m))
        reason = result.reason
        if holding and result.found and goal_reason in (core.GOAL_BLOCKED, core.UNREACHABLE):
            # the path goes to the hold point: what it says of the goal is that it stops short
            reason = core.APPROACH_BLOCKED if goal_reason == core.GOAL_BLOCKED else core.APPROACH_UNREACHABLE
        # where obstacles are now, not where a moving one's swept zone says it will be
        gap = core.clearance(zones if not self.params.velocity_aware else
                             [z for z, i in zip(zones, ids) if i is not None])
        self.bus.publish("planning/path", m.Path(
            stamp_s=msg.stamp_s, ping_number=msg.ping_number, plan_id=result.plan_id, path_found=result.found,
            reason=reason, sonar_path_px=result.path_px.astype("<i4"),
            waypoints_world_m=np.asarray(result.waypoints_world_m, dtype="<f8").reshape(-1, 2),
            goal_view_px=result.goal_px, pose_x_m=pose.x_m, pose_y_m=pose.y_m, pose_heading_rad=pose.heading_rad,
            path_length_m=result.path_length_m, plan_time_ms=self.last_ms, expanded=result.expanded,
            clearance_m=min(1e6, gap) if math.isfinite(gap) else -1.0, goal_unreachable=self.reach.unreachable))

    def _stop_keeps_clear(self, picture: Picture, zones: list) -> bool:
        """Whether the vehicle, its way taken off, stays clear: outside every zone, and every
        vessel it gives way to passing where it comes to rest by more than that vessel's zone."""
        if not picture.give_way or any(core.inside_zone(np.zeros(2), z) for z in zones):
            return False
        rest = np.array([0.0, float(np.hypot(*self.poses.velocity())) * self.params.stop_coast_s])
        return all(colregs.closest_approach(centre - rest, velocity)[0] > radius
                   for centre, velocity, radius in picture.give_way)

    def _track(self, msg: m.Obstacles, pose: core.Pose) -> list:
        """Carries the ping's obstacles to the world, updates the tracks, publishes them;
        returns the track of each obstacle."""
        sigma, beam = self.params.tracking.measurement_noise_m, math.radians(self.params.beam_width_deg)
        meas = []
        for o in msg.obstacles:
            bearing, range_m = pose.heading_rad + math.atan2(o.center_m[0], o.center_m[1]), math.hypot(*o.center_m)
            meas.append(Measurement(
                tuple(vehicle_to_world(np.asarray(o.center_m), pose.position, pose.heading_rad)), tuple(o.semi_axes_m),
                tuple(o.protection_semi_axes_m), o.orientation_rad + pose.heading_rad,
                sonar_covariance(bearing, range_m, sigma, beam), o.extended,
                sonar_covariance(bearing, range_m, sigma, beam, at_edge=True) if o.at_edge else None))
        # a pile half out of the sector beside the boat is not learnt to move from its sliding
        # centre; what the planner takes for a vessel is tracked on what is seen of it
        assigned = self.tracker.update(
            meas, msg.stamp_s, lambda xy: self.memory.in_view(world_to_vehicle(xy, pose.position, pose.heading_rad)),
            self._placed, static=lambda t: not t.mmsi and not self._moving(t))
        own_v = self.poses.velocity()
        confirmed = [t for t in self.tracker.tracks if t.hits >= self.params.tracking.confirm_hits]
        # moving against the rest of the scene, not with the pose estimate's drift; a vessel
        # that reports itself (AIS) reports its velocity over the ground, which no drift is in
        sonar = [t for t in confirmed if not t.mmsi]
        speed_of = dict(zip((t.id for t in sonar), colregs.speeds_against_scene([t.velocity for t in sonar])))
        speed_of.update({t.id: float(np.hypot(*t.velocity)) for t in confirmed if t.mmsi})
        speeds = np.array([speed_of[t.id] for t in confirmed])
        self.against_scene = {t.id for t, s in zip(confirmed, speeds) if s >= self.params.min_speed_m_s}
        # under way: a sonar track over min_vessel_speed_m_s (slower is its jitter); a vessel
        # that reports its own speed, at two of that speed's sigma (a vessel at 0.13-0.17 m/s,
        # below the sonar's threshold, came up on a vehicle holding at its goal and ran it down)
        ais_under_way = 2.0 * self.params.ais.velocity_sigma_m_s
        vessels = np.array([s >= (min(ais_under_way, self.params.colregs.min_vessel_speed_m_s) if t.mmsi
                                  else self.params.colregs.min_vessel_speed_m_s) for t, s in zip(confirmed, speeds)],
                           dtype=bool)
        # the vessels under way, and only they, are met by the rules and cleared the way of
        self.encounters = {t.id: colregs.carried_on(self.encounters.get(t.id), colregs.classify(
            pose.position, pose.heading_rad, own_v, t.position, t.velocity, self.params.colregs),
            self._bow_clear_m(t))
            for t, vessel in zip(confirmed, vessels) if vessel and self._moving(t) and t.persistent}
        none = colregs.Encounter("", -1.0, -1.0, 0)
        self.bus.publish("perception/tracks", m.Tracks(stamp_s=msg.stamp_s, ping_number=msg.ping_number, tracks=[
            m.Track(id=t.id, x_m=float(t.x[0]), y_m=float(t.x[1]), vx_m_s=float(t.x[2]), vy_m_s=float(t.x[3]),
                    covariance=t.P.astype("<f8"), semi_axes_m=t.semi_axes_m,
                    protection_semi_axes_m=t.protection_semi_axes_m, hits=t.hits, misses=t.misses,
                    moving=self._moving(t), last_seen_s=t.last_seen_s,
                    encounter=(e := self.encounters.get(t.id, none)).situation,
                    cpa_m=min(e.cpa_m, 1e6), tcpa_s=min(e.tcpa_s, 1e6), mmsi=t.mmsi) for t in self.tracker.tracks]))
        return assigned

    def _moving(self, track) -> bool:
        """Confidently moving (the tracker's test), and against the rest of the scene: a pose
        estimate that settles or drifts moves every static pile at once, and a pile swept or
        carried on by that false velocity is lost (a berth's pile, seen at the sector's edge
        while the filter settled, was carried off the boat's side in two seconds)."""
        return self.tracker.moving(track, self.params.min_speed_m_s) and track.id in self.against_scene

    def _zones(self, msg: m.Obstacles, pose: core.Pose, tracks: list) -> Picture:
        """What to plan with, in the vehicle frame of the ping (see `Picture`).

        Snapshot mode (velocity_aware false): this ping's zones, and the obstacle memory for
        those out of the view. Velocity-aware: every track — this ping's detections where
        they were seen, the others where their tracks put them — and a moving one's zone is
        swept over the horizon."""
        detected = [self._zone(o.center_m, o.semi_axes_m, o.protection_semi_axes_m, o.orientation_rad)
                    for o in msg.obstacles]
        # persistence: what has not been seen often enough yet (a fish, a speckle) is not avoided
        real = [to_avoid(t, math.hypot(*z.center_m), self.params.one_ping_within_m) for z, t in zip(detected, tracks)]
        self.unconfirmed += real.count(False)
        detected = [z for z, ok in zip(detected, real) if ok]
        tracks = [t for t, ok in zip(tracks, real) if ok]
        if not self.params.velocity_aware:
            zones = self.memory.update(detected, pose, msg.stamp_s)
            return Picture(zones, [t.id for t in tracks] + [None] * (len(zones) - len(detected)))
        out = Picture([], [])
        zones, ids = out.zones, out.ids

        def add(zone, track):
            if self._moving(track):
                velocity_v = self._velocity_v(track, pose)
                swept = core.swept_zones_clear_of(zone, velocity_v, self.params.horizon_s)
                zones.extend(swept)
                ids.extend([track.id] + [None] * (len(swept) - 1))
                out.moving.extend([True] * len(swept))
                encounter = self.encounters.get(track.id)
                if encounter is not None:
                    # the bow's barrier: for a vessel we overtake, and for any other near one whose
                    # motion is its own report (a sonar track of a quay's piece that seemed to move with
                    # the estimate's drift put one across the way: harbour-quay took 238 s, not 91)
                    ruled = encounter.situation == colregs.OVERTAKING or (bool(track.mmsi) and (
                        encounter.situation or float(np.hypot(*zone.center_m)) < self.params.colregs.risk_cpa_m))
                    barrier = colregs.rule_barrier(zone.center_m, velocity_v, encounter,
                                                   bow_m=self._bow_clear_m(track) if ruled else 0.0)
                    if barrier is not None:
                        out.barriers.append(barrier)
                    if encounter.situation == colregs.GIVE_WAY:
                        out.give_way.append((np.asarray(zone.center_m, float), velocity_v, max(zone.semi_axes_m)))
                    closing = encounter.tcpa_s > 0
                elif track.mmsi:  # too slow for the rules, but coming on all the same by its own report
                    own_v = world_to_vehicle(self.poses.velocity(), np.zeros(2), pose.heading_rad)
                    closing = colregs.closest_approach(np.asarray(zone.center_m, float), velocity_v - own_v)[1] > 0
                else:  # a sonar track this slow may be a pile in the estimate's drift (the tank's dead reckoning)
                    closing = False
                if closing and any(
                        core.inside_zone(np.zeros(2), z) for z in core.swept_zones(zone, velocity_v,
                                                                                   self.params.horizon_s)):
                    # the vehicle is in its way, and it is closing (a vessel astern that we draw
                    # away from is not): out of its way is off the line it sails (three
                    # horizons of it), not only past the end of its sweep, where it would come on
                    out.way_zones.extend(core.swept_zones(zone, velocity_v, 3 * self.params.horizon_s))
                    port = encounter is not None and encounter.side == colregs.PORT
                    (out.way_sides if port else out.way_stay_sides).append(
                        (np.asarray(zone.center_m, float), velocity_v))
            else:
                zones.append(zone)
                ids.append(track.id)
                out.moving.append(False)

        for zone, track in zip(detected, tracks):
            add(zone, track)
        seen = {t.id for t in tracks}
        for t in self.tracker.tracks:
            if t.id in seen or not t.persistent:
                continue
            c = world_to_vehicle(self._placed(t), pose.position, pose.heading_rad)
            add(self._zone(c, t.semi_axes_m, t.protection_semi_axes_m, t.orientation_w_rad - pose.heading_rad), t)
        return out

    def _placed(self, track) -> np.ndarray:
        """Where a track not in this ping (out of the sector, or missed) is avoided, and missed:
        a static one where it was last seen, a moving one where its velocity has taken it."""
        return track.position if self._moving(track) else track.seen_position

    def _bow_clear_m(self, track) -> float:
        """How far ahead of a vessel its bow may be crossed: its way in `bow_clear_s`, and its zone."""
        speed = float(np.hypot(*track.velocity))
        return speed * self.params.colregs.bow_clear_s + max(track.protection_semi_axes_m)

    def _zone(self, center, semi_axes, protection, orientation_rad: float) -> core.Zone:
        """An obstacle's zone in the vehicle frame: its protection, but at least `min_clearance_m`
        beyond the obstacle grown by the vehicle's radius (its core, which no path enters)."""
        r, margin = self.mission.vehicle_radius_m, self.params.min_clearance_m
        core_axes = (semi_axes[0] + r, semi_axes[1] + r)
        return core.Zone((float(center[0]), float(center[1])),
                         (max(protection[0], core_axes[0] + margin), max(protection[1], core_axes[1] + margin)),
                         orientation_rad, core_axes)

    @staticmethod
    def _velocity_v(track, pose: core.Pose) -> np.ndarray:
        return world_to_vehicle(track.velocity, np.zeros(2), pose.heading_rad)

    def _save(self) -> None:
        self.keep_state(STATE_FILE, {"version": STATE_VERSION, **core.state_record(self.state, self.memory),
                                     "tracker": tracker_record(self.tracker)})

    def _restore(self, mission_id: str) -> None:
        """After a restart mid-mission: take back the obstacles remembered and the previous
        waypoints, if the state file is this mission's."""
        record = self.take_state(STATE_FILE, mission_id)
        if record is None or record.get("version") != STATE_VERSION:
            return  # nothing, another mission's, or another format's: start afresh
        path = self.state_dir / STATE_FILE
        try:
            tracker = Tracker(self.params.tracking)
            if "tracker" in record:
                restore_tracker(record["tracker"], tracker)
            core.restore_record(record, self.state, self.memory)  # last: it leaves nothing half done
            self.tracker = tracker
        except ValueError as exc:
            log.warning("planner: ignoring state file %s: %s", path, exc)
            return
        self.restored_zones = len(self.memory.zones) + len(self.tracker.tracks)
        log.info("planner: restored %d remembered zone(s), %d track(s) and %d fall-back waypoint(s) of mission %s "
                 "from %s", len(self.memory.zones), len(self.tracker.tracks), len(self.state.previous_waypoints),
                 mission_id, path)

    def detail(self):
        return {"plans": self.state.plans, "no_path": self.state.no_path, "skipped_no_pose": self.skipped_no_pose,
                "unconfirmed": self.unconfirmed,
                "last_ms": self.last_ms,
                "restored_zones": self.restored_zones, "goal_unreachable": float(self.reach.unreachable),
                "state_errors": self.state_errors,
                "tracks": len(self.tracker.tracks), "moving_tracks": sum(self._moving(t) for t in self.tracker.tracks),
                "side_kept": self.sides["kept"], "side_switched": self.sides["switched"],
                "colregs_kept": self.rules["kept"], "colregs_yielded": self.rules["yielded"],
                "encounters": sum(bool(e.situation) for e in self.encounters.values()),
                "cleared_way": self.cleared_way, "gave_way": self.gave_way, "ais_vessels": len(self.ais_vessels),
                **{f"ais_reports_{k}": v for k, v in self.ais_reports.items()}}
