"""guidance: tracks the planner's waypoints with constant surge and P heading control;
holds at the goal; stops when the pose, the heading or the waypoints go stale."""

from __future__ import annotations

import math

import numpy as np

from ...schemas import messages as m
from ..shell.runtime import Service
from . import core


class Guidance(Service):
    name = "guidance"
    Params = core.GuidanceParams
    subscribes = ("nav/pose", "sensors/ahrs/heading", "planning/path", "mission/current")
    publishes = ("control/guidance",)
    period_s = 0.1

    def __init__(self, params: core.GuidanceParams, bus):
        super().__init__(params, bus)
        self.state = core.GuidanceState()
        self.position = None
        self.pose_at = -math.inf
        self.heading = None
        self.heading_at = -math.inf
        self.plan_ping = -1
        self.sigma = -1.0
        self.last_state = ""

    def on_message(self, suffix, msg, now):
        if suffix == "mission/current":
            if self.take_mission(msg):
                self.state = core.GuidanceState()
        elif suffix == "nav/pose":
            self.position = np.array([msg.x_m, msg.y_m])
            self.pose_at = now
            self.sigma = msg.sigma_m
        elif suffix == "sensors/ahrs/heading":
            self.heading = msg.heading_rad
            self.heading_at = now
        elif suffix == "planning/path":
            core.set_waypoints(self.state, msg.waypoints_world_m, msg.plan_id, now, found=msg.path_found,
                               picture_stamp_s=msg.stamp_s,
                               clearance_m=msg.clearance_m if msg.clearance_m >= 0 else math.inf,
                               goal_unreachable=msg.goal_unreachable,
                               mode=msg.mode)
            self.plan_ping = msg.ping_number
            self.iterate(now)  # answer a new plan at once, not at the next tick

    def iterate(self, now):
        mission = self.mission
        out = core.update(self.state, self.params, now, position=self.position, pose_stamp_s=self.pose_at,
                          heading_rad=self.heading, heading_stamp_s=self.heading_at,
                          goal_m=np.array(mission.goal_m) if mission else None,
                          surge_ref=mission.surge_ref if mission else 0,
                          hit_radius_m=mission.waypoint_radius_m if mission else 0.5,
                          active=mission.active if mission else True, position_sigma_m=self.sigma)
        self.last_state = out.state
        self.bus.publish("control/guidance", m.GuidanceCommand(
            stamp_s=max(0.0, now), surge_ref=out.surge_ref, head_ref=out.head_ref, state=out.state,
            psi_rad=out.psi_rad, psi_r_rad=out.psi_r_rad, heading_rad=out.heading_rad,
            active_waypoint=out.active_waypoint, waypoint_m=out.waypoint_m,
            distance_to_goal_m=out.distance_to_goal_m, ping_number=self.plan_ping, slowed_for=out.slowed_for,
            arrived_by=out.arrived_by,
            picture_age_s=max(-1.0, min(1e6, now - self.state.picture_stamp_s))
            if math.isfinite(self.state.picture_stamp_s) else -1.0))

    def shutdown(self, now):
        if now is not None:
            self.bus.publish("control/guidance", m.GuidanceCommand(stamp_s=max(0.0, now), surge_ref=0, head_ref=0,
                                                                   state="stopped", ping_number=self.plan_ping))
