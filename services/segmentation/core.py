"""Segmentation of a sonar ping into obstacles (paper §5): scan conversion to the fan
image, filtering ("remove short outliers"), a threshold, connected components, and circle
or ellipse fitting; each obstacle is wrapped in its protection zone.

The threshold is the paper's fixed one, or adaptive: a pixel must stand above the mean of
its neighbourhood by a margin (and above a floor). A real sonar's image is not black around
its targets: the seabed, seen where the tilted beam meets it, fills whole range rings, and
the adaptive threshold does not report it, because it is as bright as its surroundings.
Sizes are corrected for the beam's width (an echo is smeared across by the beam's footprint
at its range) and the protection zone is grown by that footprint, the bearing's uncertainty.
Where the seabed itself is seen, in the polar domain, an echo must have its acoustic shadow
behind it to be an obstacle, and a shadow with no echo found marks one (seabed.py); pieces of
one echo are merged into one obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ...schemas.messages import Obstacle  # what segmentation finds is what it publishes
from ..shared.fan import FanGeometry, ScanConverter
from .seabed import ShadowTest, merge_groups


THRESHOLDS = ("fixed", "adaptive")
DOMAINS = ("polar", "fan")
# In the polar domain a ping's samples are thresholded this much below the fan's criteria to
# find candidates; the median and the interpolation into the fan move an echo's level by a few
# counts, and the fan's own pixels have the last word.
CANDIDATE_SLACK = 15
SEED_SLACK = 5
COARSE = 4  # the adaptive threshold's background is found on a fan this many times coarser


def components(binary: np.ndarray, labels: np.ndarray | None = None):
    """cv2.connectedComponentsWithStats, 8-connected, by the BBDT algorithm: the same labels and
    stats as the default (Spaghetti; tests hold them to it), whose statistics OpenCV 5.1 gathers
    three times slower on one thread (250 against 90 µs on a ping's 120 x 500 samples; on two
    threads both take 150 µs).
    `labels`: an int32 array of the image's shape to write the labels into."""
    return cv2.connectedComponentsWithStatsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_BBDT, labels)


@dataclass(frozen=True)
class SegmentationParams:
    # "fixed": the paper's; "adaptive": a margin above the local background (on a sonar's
    # log-compressed intensities, a factor: a cell-averaging CFAR)
    threshold_mode: str = "adaptive"
    threshold: int = 100  # the fixed threshold on the filtered fan image (0-255)
    adaptive_block_px: int = 61  # odd; the neighbourhood whose mean is the local background (3.7 m)
    adaptive_margin: int = 60  # how far above the local background an echo must stand
    adaptive_floor: int = 80  # and the least it must be, whatever the background
    median_kernel_px: int = 5  # odd; 1 disables the filter
    open_kernel_px: int = 3  # morphological opening; 1 disables it
    min_area_px: int = 12  # smaller blobs are noise (a 0.2 m disc covers ~35 px)
    shape: str = "circle"  # "circle" or "ellipse"
    # "front": radius from the width across, centre that far behind the echo's front (a
    # sonar sees only an obstacle's near side); "enclosing": the paper's enclosing circle
    circle_fit: str = "front"
    beam_width_deg: float = 1.0  # the sonar's horizontal beam width; 0: no size correction or margin
    # where a ping is filtered and thresholded: "polar", on its beams x bins (60 000 samples), only
    # what is found carried into the fan; "fan", on the whole 500 x 866 fan image (433 000 pixels)
    domain: str = "polar"
    # small blobs (textured seabed, speckle) judged by their contrast against their surroundings:
    # a blob under `contrast_area_px` must be `contrast_min` times brighter than the ring of
    # `contrast_ring_m` around it (a pile stands out of dark water and its shadow; a bright patch
    # of seabed does not stand out of the seabed); 0 disables the test
    contrast_min: float = 0.0
    contrast_area_px: int = 150
    contrast_ring_m: float = 0.6
    # an extended echo (a wall, a quay) longer than twice this comes out as circles over
    # pieces of it this size, keeping its extent; 0: one circle or ellipse per blob (the
    # paper's, which its scenarios keep): one circle round a 10 m pontoon face left most of it bare
    extended_piece_m: float = 1.0
    # what stands up from the seabed (seabed.py): where seabed is seen behind a candidate, the
    # `shadow_length_m` behind it on its beams must be at most `shadow_ratio_max` of the seabed's
    # level there (its acoustic shadow); a bright patch of seabed has none. 0 disables the test.
    # Polar domain only: it follows the beams.
    shadow_ratio_max: float = 0.5
    shadow_length_m: float = 1.5
    shadow_reach_m: float = 1.0  # how far behind an echo its shadow may start (the object's own depth)
    seabed_min: float = 30.0  # the seabed's level (0-255) below which none is seen: dark water
    # what casts a shadow this long, starting on lit seabed, stands there even when its echo is lost
    # in the seabed's: the `caster_front_m` in front of the shadow is an obstacle. 0: echoes only
    caster_shadow_m: float = 1.5
    caster_front_m: float = 0.3
    # blobs closer than this are one obstacle (speckle breaks an echo into pieces); 0: never merged
    merge_gap_m: float = 0.3

    def __post_init__(self):
        if self.domain not in DOMAINS:
            raise ValueError(f"domain must be one of {', '.join(DOMAINS)}, not {self.domain!r}")
        if self.threshold_mode not in THRESHOLDS:
            raise ValueError(f"threshold_mode must be one of {', '.join(THRESHOLDS)}, not {self.threshold_mode!r}")
        if self.shape not in ("circle", "ellipse"):
            raise ValueError(f"shape must be 'circle' or 'ellipse', not {self.shape!r}")
        if self.circle_fit not in ("front", "enclosing"):
            raise ValueError(f"circle_fit must be 'front' or 'enclosing', not {self.circle_fit!r}")
        for name in ("median_kernel_px", "adaptive_block_px"):
            v = getattr(self, name)
            if v < 1 or v % 2 != 1:
                raise ValueError(f"{name} must be odd and positive, not {v}")
        if not 0 <= self.threshold <= 255:
            raise ValueError(f"threshold must be in 0-255, not {self.threshold}")
        if self.beam_width_deg < 0:
            raise ValueError(f"beam_width_deg must not be negative, not {self.beam_width_deg}")
        if self.extended_piece_m < 0:
            raise ValueError(f"extended_piece_m must not be negative, not {self.extended_piece_m}")
        if self.shadow_ratio_max < 0 or self.merge_gap_m < 0 or self.seabed_min < 0:
            raise ValueError("shadow_ratio_max, merge_gap_m and seabed_min must not be negative")
        if self.shadow_length_m <= 0 or self.shadow_reach_m < 0:
            raise ValueError("shadow_length_m must be positive and shadow_reach_m not negative")
        if self.contrast_min < 0 or self.contrast_area_px < 0 or self.contrast_ring_m <= 0:
            raise ValueError("contrast_min and contrast_area_px must not be negative, contrast_ring_m must be positive")


class Segmenter:
    def __init__(self, geometry: FanGeometry, params: SegmentationParams):
        self.geometry = geometry
        self.params = params
        self.scan_convert = ScanConverter(geometry)
        k = max(1, params.open_kernel_px)
        self._open_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        self._across_beams = np.ones((3, 1), np.uint8)  # a sample and its neighbours on either beam
        self._one_pixel = np.ones((3, 3), np.uint8)
        self._fan_mask = geometry.mask.astype(np.float32)
        self._polar_key = None
        self._polar: PolarTables | None = None
        self._labels_or_none: np.ndarray | None = None

    def fan_image(self, intensities, beam_angles_rad, start_range_m, range_resolution_m) -> np.ndarray:
        return self.scan_convert(intensities, beam_angles_rad, start_range_m, range_resolution_m)

    def segment_ping(self, intensities: np.ndarray, beam_angles_rad: np.ndarray, start_range_m: float,
                     range_resolution_m: float, protection_radius_m: float) -> tuple[list[Obstacle], np.ndarray]:
        """Obstacles in one ping, in the domain the params name, and the binary mask they came
        from (beams x bins in the polar domain, the fan image in the fan domain)."""
        if self.params.domain == "fan":
            fan = self.fan_image(intensities, beam_angles_rad, start_range_m, range_resolution_m)
            return self.segment(fan, protection_radius_m)
        return self._segment_polar(intensities, beam_angles_rad, start_range_m, range_resolution_m,
                                   protection_radius_m)

    def segment(self, fan: np.ndarray, protection_radius_m: float) -> tuple[list[Obstacle], np.ndarray]:
        """Obstacles in a fan image (vehicle frame, metres), and the binary mask they came
        from; each gets its protection zone from `protection_axes`."""
        p = self.params
        filtered = cv2.medianBlur(fan, p.median_kernel_px) if p.median_kernel_px > 1 else fan
        binary = self.threshold(filtered)
        if p.open_kernel_px > 1:
            binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, self._open_kernel)
        n, labels, stats, _ = components(binary)
        blobs = []
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if area < p.min_area_px:
                continue
            x0, y0, w, h = (int(stats[i, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                        cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
            if p.contrast_min > 0 and area < p.contrast_area_px:
                ring = int(math.ceil(p.contrast_ring_m / self.geometry.resolution_m))
                if contrast(filtered, labels, i, (y0, y0 + h, x0, x0 + w), ring, ring) < p.contrast_min:
                    continue
            blob = (labels[y0:y0 + h, x0:x0 + w] == i)
            ys, xs = np.nonzero(blob)
            pts = np.column_stack([xs + x0, ys + y0]).astype(np.float32)
            blobs.append((pts, area, float(filtered[y0:y0 + h, x0:x0 + w][blob].mean())))
        return self._merged_detections(blobs, protection_radius_m), binary

    def _segment_polar(self, intensities, beam_angles_rad, start_range_m, range_resolution_m,
                       protection_radius_m) -> tuple[list[Obstacle], np.ndarray]:
        """The fan pipeline, run only where there is something to find. On the ping's own
        samples: a median along each beam, the threshold against the fan's local background
        (found on a coarse fan), components. Each component big enough is then scan-converted
        alone and segmented in its fan pixels as `segment` would, and fitted the same way."""
        p = self.params
        tables = self._tables(beam_angles_rad, start_range_m, range_resolution_m, intensities.shape)
        strong, weak, background, shadows = self._polar_criteria(intensities, tables, range_resolution_m)
        binary = weak.astype(np.uint8) * 255
        # the labels are written into a buffer one longer, whose last entry stays 0: fan pixels
        # off the ping point there (a copy of the labels with a 0 appended cost 35 µs a ping)
        size = binary.size
        if self._labels_or_none is None or self._labels_or_none.size != size + 1:
            self._labels_or_none = np.zeros(size + 1, np.int32)
        labels_or_none = self._labels_or_none
        n, labels, stats, centroids = components(binary, labels_or_none[:size].reshape(binary.shape))
        blobs, blob_shadows = [], []
        if n > 1:
            if not np.shares_memory(labels, labels_or_none):  # (OpenCV wrote them elsewhere)
                labels_or_none = np.append(labels.ravel(), 0)
            # a component's area in fan pixels (samples x their mean range x the beam spacing): the
            # small ones are dropped here
            # (and so are those whose seeds cover less: the fan's blob grows from them)
            sample_area = tables.area_px_at_bin(centroids[:, 0])
            area = stats[:, cv2.CC_STAT_AREA] * sample_area
            seed_area = np.bincount(labels[strong], minlength=n) * sample_area
            candidates = np.nonzero((area >= p.min_area_px) & (seed_area >= p.min_area_px))[0]
            candidates = candidates[candidates > 0]
            pad = p.median_kernel_px // 2 + p.open_kernel_px // 2 + 1
            ring = int(math.ceil(p.contrast_ring_m / self.geometry.resolution_m))
            if p.contrast_min > 0:
                pad = max(pad, ring)  # the contrast test looks that far round a blob
            behind = shadows.shadows_of(labels, n) if shadows is not None and len(candidates) else None
            for i, box in zip(candidates, tables.fan_boxes(stats[candidates], pad)):
                for pts, n_px, mean in self._fan_blobs(int(i), box, intensities, tables, background, labels_or_none,
                                                       ring):
                    blobs.append((pts, n_px, mean))
                    blob_shadows.append(int(behind[i]) if behind is not None else 0)
        if shadows is not None and p.caster_shadow_m:
            # what casts a shadow whose echo is not among those found: the shadow is its obstacle
            for box, own, shadow in shadows.casters(p.caster_shadow_m, p.caster_front_m, frozenset(blob_shadows)):
                pts = self._caster_pixels(tables, box, own, intensities.shape)
                if len(pts) >= 3:
                    blobs.append((pts, len(pts), 0.0))  # (no echo of its own to measure)
                    blob_shadows.append(shadow)
        if not blobs:
            return [], binary
        return self._merged_detections(blobs, protection_radius_m, blob_shadows), binary

    def _polar_criteria(self, intensities, tables: "PolarTables", range_resolution_m: float):
        """The samples that may be part of an obstacle, on the ping's own samples: `strong`
        (seeds) and `weak` (grown into), the fan's local background (None with a fixed
        threshold), and the seabed's shadow test (None when off)."""
        p = self.params
        background = None
        # Near the sonar the fan's median reaches across beams, and an echo on two neighbouring
        # beams survives it: the candidates' filter takes each sample with its neighbours across
        # (their maximum) before the median along range, to miss none of what the fan keeps.
        across = cv2.dilate(intensities, self._across_beams)
        filtered = median_along_range(across, p.median_kernel_px)
        smoothed = median_along_range(intensities, p.median_kernel_px)  # the background's: as the fan's
        shadows = None
        if p.shadow_ratio_max > 0:
            # where seabed is seen, only what has its shadow behind it (seabed.py)
            shadows = ShadowTest(smoothed, range_resolution_m, p.shadow_length_m, p.shadow_reach_m,
                                 p.median_kernel_px // 2 + 1, p.shadow_ratio_max, p.seabed_min)
        # Candidates: components of the samples within some slack of the fan's criteria that hold
        # at least one sample meeting them (hysteresis); the fan decides, on its own pixels.
        slack = CANDIDATE_SLACK
        if p.threshold_mode == "fixed":
            strong = (filtered > p.threshold - SEED_SLACK) & (smoothed > p.threshold - slack)
            weak = filtered > p.threshold - slack
            if shadows is not None:
                weak &= shadows.stands_up
                strong &= shadows.stands_up
        else:
            background = tables.background(smoothed)
            # the background is looked up only where the floor is met and something may stand up
            # (a few in a hundred samples over a seabed: the lookup is a third of the ping's time)
            maybe = filtered > p.adaptive_floor - slack
            if shadows is not None:
                maybe &= shadows.stands_up
            at = np.flatnonzero(maybe)
            strong, weak = np.zeros(filtered.shape, bool), np.zeros(filtered.shape, bool)
            if not len(at):
                return strong, weak, background, shadows
            local = tables.background_at_samples(background, at)
            there, there_smoothed = filtered.ravel()[at], smoothed.ravel()[at]
            excess = there - local
            # seeds: the criteria nearly met with the neighbours across (the fan's median, taken
            # after interpolation, can stand a little above any one beam's), while the beam's own
            # median comes within the slack of them
            seed = SEED_SLACK
            strong.ravel()[at] = (excess > p.adaptive_margin - seed) & (there > p.adaptive_floor - seed) \
                & (there_smoothed > local + (p.adaptive_margin - slack)) & (there_smoothed > p.adaptive_floor - slack)
            weak.ravel()[at] = excess > p.adaptive_margin - slack  # (the floor is met, and it stands up, there)
        return strong, weak, background, shadows

    def _fan_blobs(self, i: int, box, intensities, tables: "PolarTables", background, labels_or_none,
                   ring: int) -> list:
        """Candidate component `i` into the fan: the ping scan-converted on its pixels (and a
        margin `box`), and there the fan pipeline itself: median, threshold (against the local
        mean found in the ping), opening, on the pixels whose nearest sample is the component's.
        Its blobs, as (fan pixels, their number, their mean intensity)."""
        p = self.params
        r0, r1, c0, c1 = box
        map_bin, map_beam = tables.map_bin[r0:r1, c0:c1], tables.map_beam[r0:r1, c0:c1]
        samples = tables.sample_of_pixel[r0:r1, c0:c1]
        values = cv2.remap(intensities, map_bin, map_beam, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        if p.median_kernel_px > 1:
            # the same median; OpenCV's float path (a sorting network) is 10x its 8-bit one
            # on small images, whose histograms cost as much as a whole row of the fan's
            values = cv2.medianBlur(values.astype(np.float32), p.median_kernel_px) \
                if p.median_kernel_px <= 5 else cv2.medianBlur(values, p.median_kernel_px)
        if p.threshold_mode == "fixed":
            above = values > p.threshold
        else:
            near = tables.background_at_pixels(background, r0, r1, c0, c1)
            above = values > cv2.max(cv2.add(near, float(p.adaptive_margin)), float(p.adaptive_floor))
        # the blob is some of these pixels (an opening only takes more away): most
        # candidates, a patch of seabed, have none, and need go no further
        if cv2.countNonZero(above.view(np.uint8)) < p.min_area_px:
            return []
        # the component's own pixels, and one more all round (an opening must not lose its
        # edge, which another sample may show)
        own = cv2.dilate((labels_or_none[samples] == i).view(np.uint8), self._one_pixel)
        blob = cv2.bitwise_and(above.view(np.uint8), own)
        if p.open_kernel_px > 1:
            blob = cv2.morphologyEx(blob, cv2.MORPH_OPEN, self._open_kernel)
        if cv2.countNonZero(blob) < p.min_area_px:
            return []
        # the fan may see apart what the ping's samples joined: each of its blobs is one
        n_fan, fan_labels, fan_stats, _ = components(blob)
        out = []
        for j in range(1, n_fan):
            fan_area = fan_stats[j, cv2.CC_STAT_AREA]
            if fan_area < p.min_area_px:
                continue
            if p.contrast_min > 0 and fan_area < p.contrast_area_px:
                x0, y0 = int(fan_stats[j, cv2.CC_STAT_LEFT]), int(fan_stats[j, cv2.CC_STAT_TOP])
                box = (y0, y0 + int(fan_stats[j, cv2.CC_STAT_HEIGHT]), x0, x0 + int(fan_stats[j, cv2.CC_STAT_WIDTH]))
                if contrast(values, fan_labels, j, box, ring, ring) < p.contrast_min:
                    continue
            mine = blob if n_fan == 2 else (fan_labels == j).view(np.uint8)  # (one blob: the opened mask is it)
            pts = cv2.findNonZero(mine).reshape(-1, 2).astype(np.float32) + np.float32((c0, r0))
            out.append((pts, len(pts), cv2.mean(values, mine)[0]))
        return out

    def _caster_pixels(self, tables: "PolarTables", box, own, shape) -> np.ndarray:
        """The fan pixels (x = col, y = row) whose nearest samples are a caster's."""
        b0, b1, j0, j1 = box
        n_beams, n_bins = shape
        mine = np.zeros(n_beams * n_bins + 1, bool)
        flat = np.zeros((n_beams, n_bins), bool)
        flat[b0:b1, j0:j1] = own
        mine[:-1] = flat.ravel()
        stats = np.array([[j0, b0, j1 - j0, b1 - b0, int(own.sum())]])
        r0, r1, c0, c1 = tables.fan_boxes(stats, 1)[0]
        ys, xs = np.nonzero(mine[tables.sample_of_pixel[r0:r1, c0:c1]])
        return np.column_stack([xs + c0, ys + r0]).astype(np.float32)

    def _merged_detections(self, blobs: list, protection_radius_m: float,
                           shadows: list[int] | None = None) -> list[Obstacle]:
        """One obstacle per group of blobs (pts, area, mean intensity) within `merge_gap_m` of
        each other or sharing a shadow (`shadows`, one per blob, 0 for none)."""
        gap_px = self.params.merge_gap_m / self.geometry.resolution_m
        detections = []
        for group in merge_groups([b[0] for b in blobs], gap_px, shadows):
            if len(group) == 1:
                pts, area, mean_intensity = blobs[group[0]]
                detections.extend(self._detections(pts, area, mean_intensity, protection_radius_m))
                continue
            # pieces: their enclosing circle (the front's circle assumes one round echo)
            pts = np.vstack([blobs[k][0] for k in group])
            area = sum(blobs[k][1] for k in group)
            mean_intensity = sum(blobs[k][1] * blobs[k][2] for k in group) / area
            detections.extend(self._detections(pts, area, mean_intensity, protection_radius_m, "enclosing"))
        return detections

    def prepare(self, beam_angles_rad, start_range_m, range_resolution_m, shape) -> None:
        """Compute the tables of a ping geometry ahead of its first ping (scan conversion too)."""
        self._tables(np.asarray(beam_angles_rad, np.float32), start_range_m, range_resolution_m, tuple(shape))
        self.scan_convert(np.zeros(shape, np.uint8), np.asarray(beam_angles_rad, np.float32), start_range_m,
                          range_resolution_m)

    def _tables(self, beam_angles_rad, start_range_m, range_resolution_m, shape) -> "PolarTables":
        key = (beam_angles_rad.tobytes(), start_range_m, range_resolution_m, shape)
        if key != self._polar_key:
            self._polar = PolarTables(self.geometry, self.params, beam_angles_rad, start_range_m,
                                      range_resolution_m, shape)
            self._polar_key = key
        return self._polar

    def _detections(self, pts: np.ndarray, area: int, mean_intensity: float, protection_radius_m: float,
                    circle_fit: str | None = None) -> list[Obstacle]:
        """The blob's circle or ellipse; an extended echo (a wall, a quay) longer than twice
        `extended_piece_m`, as circles over pieces of it that size, so that it keeps its extent
        and its zones follow it (one ellipse round a quay's face would close the water off it)."""
        piece = self.params.extended_piece_m
        xy = self.geometry.points_to_vehicle(pts)
        box = self.geometry.points_box_m(pts)
        if piece <= 0 or math.hypot(box[1] - box[0], box[3] - box[2]) <= 2 * piece:
            return [self._detection(pts, area, mean_intensity, protection_radius_m, circle_fit=circle_fit, xy=xy,
                                    at_edge=self.at_edge(xy, box))]
        cells = np.floor(xy / piece).astype(np.int64)
        group = np.unique(cells, axis=0, return_inverse=True)[1].ravel()
        least = max(3, self.params.min_area_px // 4)
        found = []
        for g, n in enumerate(np.bincount(group)):  # (each piece's pixel count, counted once)
            if n >= least:
                part = group == g
                found.append(self._detection(pts[part], int(n), mean_intensity, protection_radius_m, shape="circle",
                                             circle_fit="enclosing", xy=xy[part], extended=True,
                                             at_edge=self.at_edge(xy[part])))
        return found

    def at_edge(self, xy: np.ndarray, box: tuple[float, float, float, float] | None = None) -> bool:
        """Whether a blob (its pixels in metres, vehicle frame) reaches the sector's side edge:
        the rest of the obstacle may be beyond it, unseen, and the blob's centre slides across
        the beam as the obstacle leaves the sector (a channel's pile, half out of view beside
        the boat, seemed to move at 0.1 m/s and coasted onto it). Within the outermost beam
        and the filters' reach: the median and the opening wear a blob's edge down by their
        half-widths, and a pile on the edge beam, 3 m off, came out 2 degrees inside it.
        `box`: the blob's (x0, x1, y0, y1), when the caller has it."""
        p = self.params
        reach_m = (p.median_kernel_px // 2 + p.open_kernel_px // 2 + 1) * self.geometry.resolution_m
        edge = self.geometry.half_angle_rad - math.radians(p.beam_width_deg)
        # most blobs are far from the edges: their box's corners, the widest bearings in it,
        # and its nearest row, no nearer than any of its pixels, say so
        x, y = xy[:, 0], xy[:, 1]  # (of 1000 pixels, these four reductions take 10 us; min(axis=0) 75)
        x0, x1, y0, y1 = box or (float(x.min()), float(x.max()), float(y.min()), float(y.max()))
        widest = max(abs(math.atan2(a, b)) for a in (x0, x1) for b in (y0, y1))
        if widest < edge - reach_m / max(y0, reach_m):
            return False
        rng = np.maximum(np.hypot(x, y), reach_m)
        return bool((np.abs(np.arctan2(x, y)) >= edge - reach_m / rng).any())

    def _detection(self, pts: np.ndarray, area: int, mean_intensity: float, protection_radius_m: float,
                   shape: str | None = None, circle_fit: str | None = None,
                   xy: np.ndarray | None = None, extended: bool = False, at_edge: bool = False) -> Obstacle:
        """The fitted circle or ellipse of a blob given as fan pixels (x = col, y = row);
        `shape` and `circle_fit` override the params' (an extended echo's pieces); `xy`: the
        pixels in metres, when the caller has them already; `extended` and `at_edge` as the
        obstacle's flags say."""
        p = self.params
        fit_shape, circle_fit = shape or p.shape, circle_fit or p.circle_fit
        res = self.geometry.resolution_m
        if fit_shape == "ellipse" and len(pts) >= 5:
            (cx, cy), (d1, d2), angle = cv2.fitEllipse(pts)
            # cv2 gives full axis lengths; the pixel grid adds half a pixel all round
            a, b = (max(d1, d2) / 2 + 0.5) * res, (min(d1, d2) / 2 + 0.5) * res
            # angle of the first axis (d1) from image +x, clockwise on screen; ours is
            # the major axis from +y (up on screen), clockwise
            major_angle = angle if d1 >= d2 else angle + 90.0
            orientation = math.radians(major_angle + 90.0)
            orientation = (orientation + math.pi / 2) % math.pi - math.pi / 2
            shape = "ellipse"
            centre = self.geometry.pixel_to_vehicle(np.array([cy, cx]))
            footprint = self.footprint_m(float(np.hypot(*centre)))
        elif circle_fit == "enclosing":
            (cx, cy), r = cv2.minEnclosingCircle(pts)
            a = b = (r + 0.5) * res
            centre = self.geometry.pixel_to_vehicle(np.array([cy, cx]))
            footprint = self.footprint_m(float(np.hypot(*centre)))
            orientation = 0.0
            shape = "circle"
        else:
            centre, a, footprint = self._circle_behind_front(pts, xy)
            b = a
            orientation = 0.0
            shape = "circle"
        protection = protection_axes(a, b, protection_radius_m)
        protection = (protection[0] + footprint, protection[1] + footprint)
        return Obstacle(shape=shape, center_m=(float(centre[0]), float(centre[1])), semi_axes_m=(float(a), float(b)),
                        orientation_rad=float(orientation), protection_semi_axes_m=protection, area_px=area,
                        mean_intensity=mean_intensity, extended=extended, at_edge=at_edge)

    def _circle_behind_front(self, pts: np.ndarray, xy: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
        """A sonar sees the near side of an obstacle (the far side is in its own shadow), so
        the circle is not the one enclosing the blob: its radius is half the blob's width
        across the bearing, less the beam's smear, and its centre lies that radius behind the
        blob's front. On a filled disc (the paper's clean images) this is the disc itself.
        Returns (centre, radius, beam footprint) in metres."""
        res = self.geometry.resolution_m
        if xy is None:
            xy = self.geometry.points_to_vehicle(pts)
        mx, my = self.geometry.points_to_vehicle(np.array(cv2.mean(pts.reshape(-1, 1, 2))[:2]))  # (numpy's mean
        # down the points' axis takes fifteen times OpenCV's)
        beta = math.atan2(mx, my)
        sb, cb = math.sin(beta), math.cos(beta)
        along, across = (xy @ np.array([[sb, cb], [cb, -sb]])).T
        ordered = np.sort(along)  # its median and 2nd percentile, as np.median and np.percentile give them
        n = len(ordered)
        median = float(ordered[n // 2]) if n % 2 else float(ordered[n // 2 - 1] + ordered[n // 2]) / 2
        k, frac = divmod(0.02 * (n - 1), 1.0)
        k = int(k)
        second_percentile = float(ordered[k] + frac * (ordered[min(k + 1, n - 1)] - ordered[k]))
        footprint = self.footprint_m(median)
        lo, hi = float(across.min()), float(across.max())
        radius = max((hi - lo + res) / 2, res)
        front = second_percentile - res / 2
        u, c = front + radius, (hi + lo) / 2
        return np.array([u * sb + c * cb, u * cb - c * sb]), float(radius), footprint

    def threshold(self, filtered: np.ndarray) -> np.ndarray:
        p = self.params
        if p.threshold_mode == "fixed":
            return cv2.threshold(filtered, p.threshold, 255, cv2.THRESH_BINARY)[1]
        # above the mean of its neighbourhood inside the fan (outside it is no background)
        k = (p.adaptive_block_px, p.adaptive_block_px)
        total = cv2.boxFilter(filtered.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
        count = cv2.boxFilter(self._fan_mask, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
        local = total / np.maximum(count, 1.0)
        return ((filtered > local + p.adaptive_margin) & (filtered > p.adaptive_floor)).astype(np.uint8) * 255

    def footprint_m(self, range_m: float) -> float:
        """Width across of one beam at `range_m`."""
        return range_m * math.radians(self.params.beam_width_deg)


REACTION_S = 3.0  # a ping to see it, a plan, and the heading loop's turn: the way the boat makes before it veers
TYPICAL_OBSTACLE_RADIUS_M = 0.5  # the paper's piles: zones are drawn about centres, this much inside


@dataclass(frozen=True)
class ProtectionZone:
    """The protection radius (paper §4.3, r_pro) for a given boat and sonar, instead of the
    paper's fixed 3.5 m: the obstacle's own radius, the boat's, the way it makes at its speed
    before it steers clear, and two of the sonar's pixels for where the echo's edge falls."""

    vehicle_radius_m: float = 0.5
    speed_m_s: float = 0.5
    resolution_m: float = 0.06
    obstacle_radius_m: float = TYPICAL_OBSTACLE_RADIUS_M

    def __post_init__(self):
        for name in ("vehicle_radius_m", "speed_m_s", "resolution_m", "obstacle_radius_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")

    @property
    def radius_m(self) -> float:
        return (self.obstacle_radius_m + self.vehicle_radius_m + self.speed_m_s * REACTION_S
                + 2 * self.resolution_m)

    def describe(self) -> str:
        return (f"protection zone {self.radius_m:.2f} m = obstacle {self.obstacle_radius_m:g} m + vehicle "
                f"{self.vehicle_radius_m:g} m + {self.speed_m_s:g} m/s x {REACTION_S:g} s + 2 pixels of "
                f"{self.resolution_m * 100:.1f} cm")


def contrast(image: np.ndarray, labels: np.ndarray, label: int, box: tuple[int, int, int, int],
             pad_rows: int, pad_cols: int) -> float:
    """How many times brighter a component is (its mean) than the ring of `pad_rows` rows and
    `pad_cols` columns around its bounding box `box` (r0, r1, c0, c1), itself left out."""
    r0, r1, c0, c1 = box
    R0, R1 = max(0, r0 - pad_rows), min(image.shape[0], r1 + pad_rows)
    C0, C1 = max(0, c0 - pad_cols), min(image.shape[1], c1 + pad_cols)
    window = image[R0:R1, C0:C1].astype(np.float32)
    own = labels[R0:R1, C0:C1] == label
    around = window[~own]
    if not around.size:
        return math.inf
    return float(window[own].mean()) / max(float(around.mean()), 1.0)


def protection_axes(a_m: float, b_m: float, protection_radius_m: float) -> tuple[float, float]:
    """The protection zone (paper §4.3, r_pro): a circle of the mission's protection radius
    around a circular obstacle; around an ellipse, the ellipse grown so that its minor
    semi-axis is at least that radius, its major axis grown by as much."""
    grow = max(0.0, protection_radius_m - b_m)
    return (a_m + grow, b_m + grow)


def median_along_range(intensities: np.ndarray, k: int) -> np.ndarray:
    """The median of `k` bins along each beam (edges repeated): the fan's k x k median seen from
    the ping, where beyond 3.4 m a beam is already wider than a fan pixel, so the fan's median
    barely reaches across beams."""
    if k <= 1:
        return intensities
    n = intensities.shape[1]
    padded = cv2.copyMakeBorder(intensities, 0, 0, k // 2, k // 2, cv2.BORDER_REPLICATE)
    if k == 5:  # a min/max network: 7 comparisons, no sort (OpenCV's min and max: numpy's take a fifth longer)
        a0, a1, a2, a3, a4 = (padded[:, i:i + n] for i in range(5))
        lo, hi = cv2.min, cv2.max
        c0 = hi(lo(a0, a1), lo(a2, a3))
        c1 = lo(hi(a0, a1), hi(a2, a3))
        return hi(lo(c0, c1), lo(hi(c0, c1), a4))
    windows = np.lib.stride_tricks.sliding_window_view(padded, k, axis=1)
    return np.partition(windows, k // 2, axis=-1)[..., k // 2]


class PolarTables:
    """What the polar pipeline needs of a ping's geometry, computed once: each sample's area in
    fan pixels, a coarse fan for the adaptive threshold's background, and for each fan pixel the
    sample it shows."""

    def __init__(self, geometry: FanGeometry, params: SegmentationParams, beam_angles_rad: np.ndarray,
                 start_range_m: float, range_resolution_m: float, shape: tuple[int, int]):
        n_beams, n_bins = shape
        self.geometry = geometry
        angles = np.asarray(beam_angles_rad, dtype=float)
        spacing = np.gradient(angles) if n_beams > 1 else np.array([1.0])
        self.edges = np.concatenate([[angles[0] - spacing[0] / 2], (angles[1:] + angles[:-1]) / 2,
                                     [angles[-1] + spacing[-1] / 2]])
        self.start_m, self.step_m = start_range_m, range_resolution_m
        centres = start_range_m + (np.arange(n_bins) + 0.5) * range_resolution_m
        res = geometry.resolution_m
        self._beam_spacing, self._pixel_area = float(np.mean(np.abs(spacing))), res ** 2
        # The adaptive threshold's background is the fan's: the mean of a block of fan pixels
        # inside the fan, here on a fan COARSE times coarser, drawn from the ping.
        rows, cols = geometry.shape
        self._coarse_shape = (-(-rows // COARSE), -(-cols // COARSE))
        k = max(1, int(round(params.adaptive_block_px / COARSE)))
        self._coarse_block = (k + 1 - k % 2,) * 2  # odd
        offset = (COARSE - 1) / 2  # a coarse pixel's centre, in fine pixels
        rc = np.stack(np.meshgrid(np.arange(self._coarse_shape[0]) * COARSE + offset,
                                  np.arange(self._coarse_shape[1]) * COARSE + offset, indexing="ij"), axis=-1)
        xy = geometry.pixel_to_vehicle(rc)
        rng, brg = np.hypot(xy[..., 0], xy[..., 1]), np.arctan2(xy[..., 0], xy[..., 1])
        self._coarse_beam = np.interp(brg, angles, np.arange(n_beams), left=-10.0, right=-10.0).astype(np.float32)
        coarse_bin = (rng - start_range_m) / range_resolution_m - 0.5
        coarse_bin[coarse_bin > n_bins - 0.5] = -10.0
        self._coarse_bin = coarse_bin.astype(np.float32)
        inside = ((rng <= geometry.max_range_m) & (np.abs(brg) <= geometry.half_angle_rad)).astype(np.float32)
        self._coarse_count = np.maximum(cv2.boxFilter(inside, -1, self._coarse_block, normalize=False,
                                                      borderType=cv2.BORDER_CONSTANT), 1.0)
        # where each sample lies on the coarse fan
        sample_xy = np.stack([centres[None, :] * np.sin(angles)[:, None], centres[None, :] * np.cos(angles)[:, None]],
                             axis=-1)
        sample_rc = (geometry.vehicle_to_pixel(sample_xy) - offset) / COARSE
        self._sample_row, self._sample_col = sample_rc[..., 0].astype(np.float32), sample_rc[..., 1].astype(np.float32)
        # and where each fan pixel does
        self._pixel_row = np.repeat(((np.arange(rows, dtype=np.float32) - offset) / COARSE)[:, None], cols, axis=1)
        self._pixel_col = np.repeat(((np.arange(cols, dtype=np.float32) - offset) / COARSE)[None, :], rows, axis=0)
        # each fan pixel's nearest sample, as a flat index; n_beams * n_bins for none
        map_bin, map_beam = geometry.remap_tables(angles.astype(np.float32), start_range_m, range_resolution_m,
                                                  n_bins)
        self.map_bin, self.map_beam = map_bin, map_beam
        beam = np.rint(map_beam).astype(np.int64)
        bin_ = np.rint(map_bin).astype(np.int64)
        inside = (map_beam >= -0.5) & (beam >= 0) & (beam < n_beams) & (map_bin >= -0.5) & (bin_ < n_bins) \
            & (geometry.mask > 0)
        self.sample_of_pixel = np.where(inside, beam * n_bins + bin_, n_beams * n_bins).astype(np.int32)

    def area_px_at_bin(self, bin_: np.ndarray) -> np.ndarray:
        """The area in fan pixels of a sample at (fractional) bin `bin_`, beams evenly spaced."""
        return (self.start_m + (bin_ + 0.5) * self.step_m) * self._beam_spacing * self.step_m / self._pixel_area

    def background(self, filtered: np.ndarray) -> np.ndarray:
        """The local background on the coarse fan: the mean of each block inside the fan."""
        coarse = cv2.remap(filtered, self._coarse_bin, self._coarse_beam, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_CONSTANT).astype(np.float32)
        return cv2.boxFilter(coarse, -1, self._coarse_block, normalize=False,
                             borderType=cv2.BORDER_CONSTANT) / self._coarse_count

    def background_at_samples(self, background: np.ndarray, at: np.ndarray) -> np.ndarray:
        """The background at the samples of flat indices `at` (not empty)."""
        width = -(-len(at) // 32767)  # (OpenCV maps fewer than 32 767 rows)
        block = np.pad(at, (0, -len(at) % width), mode="edge").reshape(-1, width)
        return cv2.remap(background, self._sample_col.ravel()[block], self._sample_row.ravel()[block],
                         cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()[:len(at)]

    def background_at_pixels(self, background: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        return cv2.remap(background, self._pixel_col[r0:r1, c0:c1], self._pixel_row[r0:r1, c0:c1], cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)

    def fan_boxes(self, stats: np.ndarray, pad: int) -> np.ndarray:
        """The fan pixels (rows r0:r1, cols c0:c1, one row each) that components' beams x bins
        boxes cover, `pad` more all round."""
        j0, b0 = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_TOP]
        j1, b1 = j0 + stats[:, cv2.CC_STAT_WIDTH], b0 + stats[:, cv2.CC_STAT_HEIGHT]
        th0, th1 = self.edges[b0], self.edges[b1]
        r_lo, r_hi = self.start_m + j0 * self.step_m, self.start_m + j1 * self.step_m
        nearest_ahead = np.where((th0 < 0) & (th1 > 0), 0.0, np.minimum(np.abs(th0), np.abs(th1)))
        y_max = r_hi * np.cos(nearest_ahead)
        y_min = r_lo * np.cos(np.maximum(np.abs(th0), np.abs(th1)))
        x_max = np.where(th1 > 0, r_hi, r_lo) * np.sin(th1)
        x_min = np.where(th0 < 0, r_hi, r_lo) * np.sin(th0)
        g = self.geometry
        rows, cols = g.shape
        r0 = np.floor(rows - 0.5 - y_max / g.resolution_m).astype(int) - pad
        r1 = np.ceil(rows - 0.5 - y_min / g.resolution_m).astype(int) + pad + 1
        c0 = np.floor(x_min / g.resolution_m + cols / 2 - 0.5).astype(int) - pad
        c1 = np.ceil(x_max / g.resolution_m + cols / 2 - 0.5).astype(int) + pad + 1
        boxes = np.column_stack([r0, r1, c0, c1])
        np.maximum(boxes, 0, out=boxes)  # (np.clip on a few boxes took four times as long)
        return np.minimum(boxes, (rows, rows, cols, cols), out=boxes)
