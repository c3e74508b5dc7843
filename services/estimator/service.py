"""estimator: pose estimate from dead reckoning (eq. 24-25) and GPS fixes."""

from __future__ import annotations

import logging
import math

from ...schemas import messages as m
from ..shared.geodesy import latlon_to_local
from ..shell.runtime import Service
from . import core

log = logging.getLogger("sonarnav")


STATE_FILE = "estimator-state.msgpack"  # the last estimate, for a restart mid-mission


class Estimator(Service):
    name = "estimator"
    Params = core.EstimatorParams
    subscribes = ("sensors/ahrs/heading", "sensors/gps/fix", "control/guidance", "mission/current")
    publishes = ("nav/pose",)

    def __init__(self, params: core.EstimatorParams, bus):
        super().__init__(params, bus)
        self.period_s = params.dt_s
        self.state: core.EstimatorState | None = None
        self.heading = None
        self.heading_at = -math.inf
        self.withheld_for = ""
        self.withheld = 0
        self.surge_ref = 0
        self.surge_at = -math.inf
        self.fix_xy = None
        self.fix_at = -math.inf
        self.fix_sigma = -1.0
        self.fixed = False
        self.implausible_fixes = 0
        self.kept_at = -math.inf

    def on_message(self, suffix, msg, now):
        if suffix == "mission/current":
            if self.take_mission(msg):
                self.state = core.EstimatorState(*msg.start_m)
                self.fixed = False
                kept = self.take_state(STATE_FILE, msg.mission_id)
                if kept is not None:  # restarted mid-mission: go on from where the vehicle was, not its start
                    try:
                        self.state.place(float(kept["x_m"]), float(kept["y_m"]))
                    except (KeyError, TypeError, ValueError):
                        log.warning("estimator: ignoring a state file without a position")
                    else:
                        log.info("estimator: restarted mid-mission %s: the estimate goes on from (%.2f, %.2f) m",
                                 msg.mission_id, self.state.x_m, self.state.y_m)
        elif suffix == "sensors/ahrs/heading":
            self.heading, self.heading_at = msg.heading_rad, now
        elif suffix == "control/guidance":
            self.surge_ref, self.surge_at = msg.surge_ref, now
        elif suffix == "sensors/gps/fix" and self.mission is not None:
            xy = latlon_to_local(msg.latitude_deg, msg.longitude_deg, self.mission.origin_lat_deg,
                                      self.mission.origin_lon_deg)
            if math.hypot(*xy) > self.params.max_fix_distance_m:
                self.implausible_fixes += 1
                if self.implausible_fixes <= 5 or self.implausible_fixes % 100 == 0:
                    log.warning("estimator: fix (%.6f, %.6f) is %.0f km from the mission's origin: refused (%d so far)",
                                msg.latitude_deg, msg.longitude_deg, math.hypot(*xy) / 1e3, self.implausible_fixes)
                return
            self.fix_xy = xy
            self.fix_at = msg.stamp_s
            self.fix_sigma = msg.sigma_m
            if self.params.mode != "dead_reckoning" and not self.fixed:
                # the first fix tells whether the boat is where the mission starts; if it is
                # far from it (a restart mid-mission), the estimate starts at the fix instead
                self.fixed = True
                if math.hypot(xy[0] - self.state.x_m, xy[1] - self.state.y_m) > self.params.reinit_distance_m:
                    self.state.place(*xy)

    def iterate(self, now):
        if self.state is None or self.heading is None:
            return
        surge = self.surge_ref if now - self.surge_at <= 1.0 else 0  # no command: the vehicle is not driven
        source = core.step(self.state, self.params, now, surge_ref=surge, heading_rad=self.heading,
                           fix_xy=self.fix_xy, fix_at_s=self.fix_at, fix_sigma_m=self.fix_sigma)
        if now - self.kept_at >= 1.0:
            self.kept_at = now
            self.keep_state(STATE_FILE, {"x_m": self.state.x_m, "y_m": self.state.y_m, "stamp_s": now})
        why = core.withheld(self.params, now, self.heading_at, self.state.gps_used_at_s)
        if why != self.withheld_for:
            if why == "stale_heading":
                log.warning("estimator: no heading for %.1f s: no pose until it returns (guidance stops)",
                            now - self.heading_at)
            elif why == "no_gps":
                log.warning("estimator: no usable GPS fix for %.1f s: no pose until one arrives (guidance stops)",
                            self.params.max_dead_reckoning_s)
            else:
                log.info("estimator: %s back: publishing the pose again",
                         "heading" if self.withheld_for == "stale_heading" else "GPS")
            self.withheld_for = why
        if why:
            self.withheld += 1
            return
        gps_age = now - self.state.gps_used_at_s if self.state.gps_used_at_s >= 0 else -1.0
        self.bus.publish("nav/pose", m.PoseEstimate(stamp_s=max(0.0, now), x_m=self.state.x_m, y_m=self.state.y_m,
                                                    heading_rad=self.heading, source=source,
                                                    gps_age_s=max(-1.0, gps_age),
                                                    sigma_m=min(1e4, self.state.sigma_m)))

    def detail(self):
        d = {"implausible_fixes": self.implausible_fixes, "poses_withheld": self.withheld}
        kf = self.state.kf if self.state is not None else None
        if kf is not None:
            d.update(sigma_m=round(kf.sigma_m, 3), thrust_scale=round(float(kf.s[3]), 3), fixes_refused=kf.refused,
                     filter_resets=kf.resets)
        return d
