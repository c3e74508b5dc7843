"""planner: re-plans with A* in the sonar view as obstacle frames arrive (paper §3),
every `replan_period_s` of the mission (1.6 s, the paper's) or on every frame (0).

The shell: it finds the pose each ping was taken at, feeds the tracker, and passes the
picture to `decide.decide`, whose decision it publishes; the decisions live in the cores
(scene: the tracks and the picture; decide: the plan and the verdict on the goal)."""

from __future__ import annotations

import logging
import math
import time

import numpy as np

from ...schemas import messages as m
from ..shared.fan import FanGeometry
from ..shared.geodesy import latlon_to_local
from ..shared.geometry import world_to_vehicle
from ..shell.runtime import Service
from ..tracking.core import Tracker, restore_tracker, tracker_record
from . import astar, decide, scene
from .memory import ObstacleMemory, restore_record, state_record
from .params import PlannerServiceParams
from .poses import PoseHistory
from .search import PlannerState, plan
from .sides import passing_sides_of
from .zones import Pose

log = logging.getLogger(__name__)
STATE_FILE = "planner-state.msgpack"  # in the runtime's state_dir: survives a crash and restart
STATE_VERSION = 1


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
        # search's arrays), and the sides it passes tracks on (loading the compiled code)
        plan(self.geometry, PlannerState(), [], Pose(0.0, 0.0, 0.0), np.array([0.0, 10.0]), 1.3)
        passing_sides_of(np.array([[0.0, 0.0], [0.0, 10.0]]), np.array([[1.0, 5.0]]), np.array([2.0]))
        self.poses = PoseHistory(params.pose_history_s)
        self._start_afresh()
        self.counts = {"skipped_no_pose": 0, "unconfirmed": 0, "side_kept": 0, "side_switched": 0,
                       "colregs_kept": 0, "colregs_yielded": 0, "cleared_way": 0, "gave_way": 0}
        self.last_ms = 0.0
        self.restored_zones = 0
        self.ais_reports = {"taken": 0, "too_far": 0, "no_pose": 0}
        self.ais_vessels: set[int] = set()

    def _start_afresh(self) -> None:
        self.mind = decide.Mind()
        self.memory = ObstacleMemory(self.geometry, self.params.obstacle_memory_s)
        self.tracker = Tracker(self.params.tracking)
        self.scene = scene.Scene()
        self.last_plan_stamp: float | None = None

    def on_message(self, suffix, msg, now):
        if suffix == "mission/current":
            if self.take_mission(msg):
                self._start_afresh()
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
        report = scene.ais_report(msg, xy, pose, mission.protection_radius_m, use)
        if report is None:
            self.ais_reports["too_far"] += 1
            return
        track = self.tracker.report(report)
        if msg.mmsi not in self.ais_vessels:
            self.ais_vessels.add(msg.mmsi)
            log.info("planner: AIS vessel %d at (%.1f, %.1f) m, %.2f m/s: track %d", msg.mmsi, *xy, msg.speed_m_s,
                     track.id)
        self.ais_reports["taken"] += 1

    def _on_obstacles(self, msg: m.Obstacles) -> None:
        mission = self.mission
        if mission is None:
            return
        self._take_view(FanGeometry(msg.view_max_range_m, msg.view_half_angle_rad, self.geometry.resolution_m))
        pose = self.poses.at(msg.stamp_s, self.params.max_pose_gap_s)
        if pose is None:
            self.counts["skipped_no_pose"] += 1
            return
        assigned = self._track(msg, pose)  # every ping, for the velocities
        if self.last_plan_stamp is not None and msg.stamp_s < self.last_plan_stamp:
            self.last_plan_stamp = None  # the clock restarted
        if self.last_plan_stamp is not None and msg.stamp_s - self.last_plan_stamp < mission.replan_period_s - 1e-6:
            return
        if self.params.drill_delay_s > 0:
            time.sleep(self.params.drill_delay_s)
        t0 = time.perf_counter()
        own_v = self.poses.velocity()
        picture = scene.picture(msg.obstacles, assigned, self.tracker, self.scene, self.memory, pose, own_v,
                                msg.stamp_s, mission.vehicle_radius_m, self.params)
        goal = decide.Goal(np.array(mission.goal_m, float), mission.waypoint_spacing_m)
        decision, self.mind = decide.decide(self.geometry, picture, pose, goal, self.mind, msg.stamp_s,
                                            float(np.hypot(*own_v)), self.params)
        self.last_ms = (time.perf_counter() - t0) * 1e3
        self.last_plan_stamp = msg.stamp_s
        self._count(picture, decision)
        self._save()
        result = decision.plan
        self.bus.publish("planning/path", m.Path(
            stamp_s=msg.stamp_s, ping_number=msg.ping_number, plan_id=result.plan_id, path_found=result.found,
            reason=decision.reason, mode=decision.mode, sonar_path_px=result.path_px.astype("<i4"),
            waypoints_world_m=np.asarray(result.waypoints_world_m, dtype="<f8").reshape(-1, 2),
            goal_view_px=result.goal_px, pose_x_m=pose.x_m, pose_y_m=pose.y_m, pose_heading_rad=pose.heading_rad,
            path_length_m=result.path_length_m, plan_time_ms=self.last_ms, expanded=result.expanded,
            clearance_m=min(1e6, decision.clearance_m) if math.isfinite(decision.clearance_m) else -1.0,
            goal_unreachable=self.mind.reach.unreachable))

    def _take_view(self, view: FanGeometry) -> None:
        """Plans are made in the view the obstacles were found in: the head's."""
        if view == self.geometry:
            return
        log.info("planner: the head's view is %.1f m, %.1f degrees either side", view.max_range_m,
                 math.degrees(view.half_angle_rad))
        self.geometry = self.memory.geometry = view

    def _count(self, picture: scene.Picture, decision: decide.Decision) -> None:
        self.counts["unconfirmed"] += picture.unconfirmed
        for name, what in (("side", decision.side), ("colregs", decision.rules)):
            if what:
                self.counts[f"{name}_{what}"] += 1
        self.counts["cleared_way"] += decision.cleared_way
        self.counts["gave_way"] += decision.gave_way
        if decision.verdict_changed and self.mind.reach.unreachable:
            log.warning("planner: goal %s unreachable: every plan for %.0f s found it %s; holding at (%.1f, %.1f) m",
                        list(self.mission.goal_m), self.params.unreachable_after_s, self.mind.reach.evidence.value,
                        *self.mind.hold_w)
        elif decision.verdict_changed:
            log.info("planner: goal %s reachable again", list(self.mission.goal_m))

    def _track(self, msg: m.Obstacles, pose: Pose) -> list:
        """Carries the ping's obstacles to the world, updates the tracks, judges them, and
        publishes them; returns the track of each obstacle."""
        beam = msg.beam_width_rad if msg.beam_width_rad > 0 else math.radians(self.params.beam_width_deg)
        meas = scene.measurements(msg.obstacles, pose, self.params.tracking.measurement_noise_m, beam)
        # a pile half out of the sector beside the boat is not learnt to move from its sliding
        # centre; what the planner takes for a vessel is tracked on what is seen of it
        tracker, params, last = self.tracker, self.params, self.scene
        assigned = tracker.update(
            meas, msg.stamp_s, lambda xy: self.memory.in_view(world_to_vehicle(xy, pose.position, pose.heading_rad)),
            lambda t: last.placed(tracker, t, params), static=lambda t: not t.mmsi and not last.moving(tracker, t, params),
            pose_sigma_m=pose.sigma_m)
        self.scene = now = scene.judge(tracker, last, pose, self.poses.velocity(), params)
        self.bus.publish("perception/tracks", m.Tracks(stamp_s=msg.stamp_s, ping_number=msg.ping_number, tracks=[
            m.Track(id=t.id, x_m=float(t.x[0]), y_m=float(t.x[1]), vx_m_s=float(t.x[2]), vy_m_s=float(t.x[3]),
                    covariance=t.P.astype("<f8"), semi_axes_m=t.semi_axes_m,
                    protection_semi_axes_m=t.protection_semi_axes_m, hits=t.hits, misses=t.misses,
                    moving=now.moving(tracker, t, params), last_seen_s=t.last_seen_s,
                    encounter=(e := now.encounters.get(t.id, scene.NO_ENCOUNTER)).situation,
                    cpa_m=min(e.cpa_m, 1e6), tcpa_s=min(e.tcpa_s, 1e6), mmsi=t.mmsi) for t in tracker.tracks]))
        return assigned

    def _save(self) -> None:
        self.keep_state(STATE_FILE, {"version": STATE_VERSION, **state_record(self.mind.search, self.memory),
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
            search, self.memory.zones = restore_record(record, self.mind.search)
        except ValueError as exc:
            log.warning("planner: ignoring state file %s: %s", path, exc)
            return
        self.tracker, self.mind = tracker, decide.Mind(search=search)
        self.restored_zones = len(self.memory.zones) + len(self.tracker.tracks)
        log.info("planner: restored %d remembered zone(s), %d track(s) and %d fall-back waypoint(s) of mission %s "
                 "from %s", len(self.memory.zones), len(self.tracker.tracks), len(search.previous_waypoints),
                 mission_id, path)

    def detail(self):
        search = self.mind.search
        return {"plans": search.plans, "no_path": search.no_path, "last_ms": self.last_ms,
                "restored_zones": self.restored_zones, "goal_unreachable": float(self.mind.reach.unreachable),
                "state_errors": self.state_errors, "tracks": len(self.tracker.tracks),
                "moving_tracks": sum(self.scene.moving(self.tracker, t, self.params) for t in self.tracker.tracks),
                "encounters": sum(bool(e.situation) for e in self.scene.encounters.values()),
                "ais_vessels": len(self.ais_vessels), **self.counts,
                **{f"ais_reports_{k}": v for k, v in self.ais_reports.items()}}
