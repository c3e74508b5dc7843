"""The vehicle's pose estimates by stamp, for the pose each ping was taken at."""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np

from ...schemas import messages as m
from .zones import Pose


class PoseHistory:
    """Pose estimates by stamp, to carry each ping's view to the world with the pose the
    vehicle had when the ping was taken (eq. 5), not the one it has when planning ends."""

    def __init__(self, keep_s: float):
        self.keep_s = keep_s
        self.stamps: deque[float] = deque()
        self.poses: deque[Pose] = deque()

    def add(self, msg: m.PoseEstimate) -> None:
        if self.stamps and msg.stamp_s < self.stamps[-1]:
            self.stamps.clear()  # time went backwards: a new simulation
            self.poses.clear()
        self.stamps.append(msg.stamp_s)
        self.poses.append(Pose(msg.x_m, msg.y_m, msg.heading_rad, max(msg.sigma_m, 0.0)))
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

    def at(self, stamp_s: float, max_gap_s: float) -> Pose | None:
        if not self.stamps:
            return None
        i = bisect.bisect_left(self.stamps, stamp_s)
        best = min((j for j in (i - 1, i) if 0 <= j < len(self.stamps)), key=lambda j: abs(self.stamps[j] - stamp_s))
        return self.poses[best] if abs(self.stamps[best] - stamp_s) <= max_gap_s else None
