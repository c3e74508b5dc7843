"""segmentation: sonar ping -> obstacles with protection zones, per ping."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

from ...schemas import messages as m
from ..shared.fan import FanGeometry, even_beams, view_of_ping
from ..shell.runtime import Service
from .core import SegmentationParams, Segmenter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SegmentationServiceParams:
    default_protection_radius_m: float = 3.5  # until a mission says otherwise
    # the view obstacles are found and planned in is the head's sector out to its range, but
    # no farther than this (the planner's grid grows with the range's square: 30 m at 6 cm is
    # 500 x 866 cells, 120 m would be sixteen times as many)
    max_view_range_m: float = 30.0
    # its beam_width_deg is for pings that do not say their head's (SonarPing.beam_width_rad), and
    # 0 turns the size correction and the margin off whatever the head
    segmentation: SegmentationParams = SegmentationParams()

    def __post_init__(self):
        if not self.max_view_range_m > 0:
            raise ValueError(f"max_view_range_m must be positive, not {self.max_view_range_m}")


class Segmentation(Service):
    name = "segmentation"
    Params = SegmentationServiceParams
    subscribes = ("sensors/sonar/ping", "mission/current")
    publishes = ("perception/obstacles",)

    def __init__(self, params: SegmentationServiceParams, bus):
        super().__init__(params, bus)
        self.segmenter = Segmenter(FanGeometry(), params.segmentation)  # the view of the head it hears
        # the tables for the usual ping (the DeltaT's, and the simulator's: 120 beams over the
        # view, 500 bins), so that the first ping is not late: a late ping is a service behind its sonar
        view = self.segmenter.geometry
        self.segmenter.prepare(even_beams(2 * view.half_angle_rad, 120), 0.0, view.max_range_m / 500, (120, 500))
        self.pings = 0
        self.last_ms = 0.0

    def on_message(self, suffix, msg, now):
        if suffix == "mission/current":
            self.take_mission(msg)
            return
        t0 = time.perf_counter()
        view = view_of_ping(msg.beam_angles_rad, msg.start_range_m, msg.range_resolution_m, msg.intensities.shape[1],
                            self.segmenter.geometry.resolution_m, self.params.max_view_range_m)
        seg = self.params.segmentation
        width_deg = math.degrees(msg.beam_width_rad) if msg.beam_width_rad > 0 and seg.beam_width_deg > 0 \
            else seg.beam_width_deg  # the head's, when it says
        if view != self.segmenter.geometry or width_deg != self.segmenter.params.beam_width_deg:
            log.info("segmentation: the head's view is %.1f m, %.1f degrees either side, its beams %.2f degrees wide",
                     view.max_range_m, math.degrees(view.half_angle_rad), width_deg)
            self.segmenter = Segmenter(view, replace(seg, beam_width_deg=width_deg))
        r_pro = self.mission.protection_radius_m if self.mission else self.params.default_protection_radius_m
        detections, _ = self.segmenter.segment_ping(msg.intensities, msg.beam_angles_rad, msg.start_range_m,
                                                    msg.range_resolution_m, r_pro)
        self.last_ms = (time.perf_counter() - t0) * 1e3
        self.pings += 1
        self.bus.publish("perception/obstacles", m.Obstacles(
            stamp_s=msg.stamp_s, ping_number=msg.ping_number, threshold=self.params.segmentation.threshold,
            process_time_ms=self.last_ms, view_max_range_m=view.max_range_m, view_half_angle_rad=view.half_angle_rad,
            beam_width_rad=msg.beam_width_rad,
            obstacles=detections))

    def detail(self):
        return {"pings": self.pings, "last_ms": self.last_ms}
