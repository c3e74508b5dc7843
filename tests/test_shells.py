"""The service shells' wiring, each fed messages directly: what comes in reaches its core, and
what the core answers goes out on its key."""

import math

import numpy as np

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.estimator.core import EstimatorParams
from sonarnav.services.estimator.service import Estimator
from sonarnav.services.shared.geodesy import local_to_latlon
from sonarnav.services.guidance.core import GuidanceParams
from sonarnav.services.guidance.service import Guidance

MISSION = m.Mission(mission_id="s", start_m=(0.0, 0.0), goal_m=(0.0, 20.0), origin_lat_deg=43.0, origin_lon_deg=5.0)


def sent(bus, suffix):
    return [msg for s, msg in bus.sent if s == suffix]


def test_the_estimator_turns_heading_and_fixes_into_poses_and_refuses_a_fix_far_off():
    bus = RecordingBus()
    est = Estimator(EstimatorParams(mode="gps"), bus)
    est.on_message("mission/current", MISSION, 0.0)
    est.iterate(0.1)
    assert sent(bus, "nav/pose") == []  # no heading yet: no pose
    lat, lon = local_to_latlon(3.0, 4.0, 43.0, 5.0)
    est.on_message("sensors/ahrs/heading", m.Heading(stamp_s=0.2, heading_rad=0.5), 0.2)
    est.on_message("sensors/gps/fix", m.GpsFix(stamp_s=0.2, latitude_deg=lat, longitude_deg=lon), 0.2)
    est.iterate(0.3)
    (pose,) = sent(bus, "nav/pose")
    assert (round(pose.x_m, 6), round(pose.y_m, 6), pose.heading_rad) == (3.0, 4.0, 0.5) and pose.source == "gps"
    far_lat, far_lon = local_to_latlon(0.0, 5e6, 43.0, 5.0)  # 5000 km off
    est.on_message("sensors/gps/fix", m.GpsFix(stamp_s=0.4, latitude_deg=far_lat, longitude_deg=far_lon), 0.4)
    est.iterate(0.5)
    assert est.detail()["implausible_fixes"] == 1 and sent(bus, "nav/pose")[-1].y_m == pose.y_m


def guidance_under_way(bus, mode):
    g = Guidance(GuidanceParams(), bus)
    g.on_message("mission/current", MISSION, 0.0)
    g.on_message("nav/pose", m.PoseEstimate(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, source="gps"), 1.0)
    g.on_message("sensors/ahrs/heading", m.Heading(stamp_s=1.0, heading_rad=0.0), 1.0)
    g.on_message("planning/path", m.Path(stamp_s=1.0, ping_number=3, plan_id=1, path_found=True, mode=mode,
                                         sonar_path_px=np.zeros((0, 2), "<i4"),
                                         waypoints_world_m=np.array([[2.0, 5.0], [0.0, 20.0]])), 1.0)
    return g, sent(bus, "control/guidance")[-1]


def test_guidance_answers_a_plan_at_once_by_its_mode_and_stops_when_it_stops():
    bus = RecordingBus()
    g, cmd = guidance_under_way(bus, m.TO_GOAL)
    assert cmd.state == "tracking" and cmd.surge_ref > 0 and cmd.ping_number == 3
    assert math.isclose(cmd.psi_r_rad, math.atan2(2.0, 5.0)) and cmd.head_ref > 0  # to starboard, for the waypoint
    g.shutdown(1.5)
    assert (sent(bus, "control/guidance")[-1].state, sent(bus, "control/guidance")[-1].surge_ref) == ("stopped", 0)
    _, stop = guidance_under_way(RecordingBus(), m.STOP)
    assert (stop.state, stop.surge_ref, stop.head_ref) == ("giving_way", 0, 0)
