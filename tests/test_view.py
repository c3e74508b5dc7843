"""The view obstacles are found and planned in is the head's: it travels on the bus with them."""

import math

import numpy as np
import pytest

from helpers import RecordingBus
from sonarnav.schemas import messages as m
from sonarnav.services.shared.fan import FanGeometry, view_of_ping
from sonarnav.services.planner.service import Planner, PlannerServiceParams
from sonarnav.services.segmentation.service import Segmentation, SegmentationServiceParams
from sonarnav.services.sonar.core import SonarParams


@pytest.mark.parametrize("head, beams, half_deg, bins, bin_m, range_m", [
    ("the simulated head and the DeltaT: the paper's view", 120, 59.5, 500, 0.06, 30.0),
    ("a 130-degree Oculus at 20 m", 512, 64.873, 1000, 0.02, 20.0),
    ("a head out to 100 m: planned to 30 m", 256, 44.8, 2000, 0.05, 30.0),
])
def test_the_view_of_a_ping_is_its_heads(head, beams, half_deg, bins, bin_m, range_m):
    angles = np.linspace(-math.radians(half_deg), math.radians(half_deg), beams).astype("<f4")
    view = view_of_ping(angles, 0.0, bin_m, bins, max_range_m=30.0)
    spacing = 2 * half_deg / (beams - 1)
    assert view.max_range_m == range_m, head
    assert math.degrees(view.half_angle_rad) == pytest.approx(round(half_deg + spacing / 2, 1), abs=1e-9), head


def test_the_simulators_ping_is_seen_in_the_papers_view():
    s = SonarParams()
    assert view_of_ping(s.beam_angles_rad, 0.0, s.range_resolution_m, s.n_bins) == FanGeometry()


def test_a_wider_heads_obstacles_carry_its_view_and_the_planner_plans_in_it():
    bus = RecordingBus()
    seg = Segmentation(SegmentationServiceParams(), bus)
    angles = np.linspace(-math.radians(64.87), math.radians(64.87), 256).astype("<f4")
    intensities = np.zeros((256, 1000), np.uint8)
    intensities[120:136, 600:620] = 220  # an echo 12 m ahead
    seg.on_message("sensors/sonar/ping", m.SonarPing(stamp_s=1.0, ping_number=1, intensities=intensities,
                                                     beam_angles_rad=angles, range_resolution_m=0.02,
                                                     sound_speed_m_s=1500.0), 1.0)
    (_, obstacles), = bus.sent
    assert obstacles.view_max_range_m == 20.0 and math.degrees(obstacles.view_half_angle_rad) == pytest.approx(65.1)
    (found,) = obstacles.obstacles  # its front at 12 m, its centre behind it
    assert abs(found.center_m[0]) < 0.3 and 12.0 < found.center_m[1] < 12.0 + 2 * found.semi_axes_m[1]

    planner = Planner(PlannerServiceParams(), bus)
    planner.on_message("mission/current", m.Mission(mission_id="v", start_m=(0.0, 0.0), goal_m=(0.0, 25.0),
                                                    replan_period_s=0.0), 0.0)
    planner.on_message("nav/pose", m.PoseEstimate(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, source="gps"), 1.0)
    planner.on_message("perception/obstacles", obstacles, 1.0)
    assert planner.geometry == FanGeometry(20.0, obstacles.view_half_angle_rad)
    path = bus.sent[-1][1]
    assert path.path_found and max(path.sonar_path_px[:, 0]) < planner.geometry.rows  # pixels of that view


def test_the_heads_beam_width_goes_with_its_pings_to_the_obstacles_and_the_tracker():
    """A head of 0.5-degree beams: segmentation narrows its edge margin to them, and the
    planner's tracker knows a detection's bearing to half a degree, with no setting of theirs."""
    bus = RecordingBus()
    seg = Segmentation(SegmentationServiceParams(), bus)
    s = SonarParams()
    intensities = np.zeros((s.n_beams, s.n_bins), np.uint8)
    intensities[58:62, 300:310] = 220  # an echo 18 m ahead
    seg.on_message("sensors/sonar/ping", m.SonarPing(stamp_s=1.0, ping_number=1, intensities=intensities,
                                                     beam_angles_rad=s.beam_angles_rad,
                                                     range_resolution_m=s.range_resolution_m, sound_speed_m_s=1500.0,
                                                     beam_width_rad=math.radians(0.5)), 1.0)
    (_, obstacles), = bus.sent
    assert obstacles.beam_width_rad == math.radians(0.5) and seg.segmenter.params.beam_width_deg == pytest.approx(0.5)
    planner = Planner(PlannerServiceParams(), bus)
    planner.on_message("mission/current", m.Mission(mission_id="b", start_m=(0.0, 0.0), goal_m=(0.0, 25.0),
                                                    replan_period_s=0.0), 0.0)
    planner.on_message("nav/pose", m.PoseEstimate(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, source="gps"), 1.0)
    planner.on_message("perception/obstacles", obstacles, 1.0)
    (track,) = planner.tracker.tracks
    across = math.sqrt(track.P[0, 0])  # east of an obstacle dead ahead: across the beam
    assert across == pytest.approx(18.0 * math.radians(0.5), rel=0.2)  # half of the planner's own 1 degree
