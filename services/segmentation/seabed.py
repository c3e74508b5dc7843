"""What stands up from the seabed, told from the seabed itself.

A forward-looking sonar tilted down sees the seabed as a textured band over most of its fan:
bright patches and dark pits as bright as any obstacle's echo, so no threshold on brightness
alone keeps them out. What tells an object from the seabed is its acoustic shadow: the seabed
behind an object that stands up from it is hidden, so along each of its beams the echo is
followed by a stretch darker than the seabed at those ranges. A bright patch of seabed is
followed by more seabed. This is the highlight-and-shadow test of sonar target recognition.

Where no seabed is seen (water over a deep bottom, the paper's clean images), there is no
shadow to look for, and an echo standing out of dark water is an obstacle as before.

Pure: arrays in, verdicts out.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

SEABED_PERCENTILE = 75  # the seabed's level at a range: most beams see seabed, an object's shadow covers a few
SEABED_BEAM_STEP = 4  # the level is taken on every 4th beam (the texture is wider than a beam)
SHADOW_EXTENT_SLACK = 0.2
LIT_MIN = 0.7  # lit seabed in front of a shadow: most of the seabed's samples are over this share of its level
LIT_BEFORE_M = 1.0  # and lit for this far: longer than the gaps speckle opens in a shadow


class SeabedReference:
    """The seabed's level at each range of one ping: the SEABED_PERCENTILE-th percentile across
    beams of the ping's (filtered) samples, smoothed along range; with its running sum, so that
    the mean level over any stretch of range is two look-ups."""

    def __init__(self, filtered: np.ndarray, range_resolution_m: float, smooth_m: float = 0.3):
        beams = filtered[::SEABED_BEAM_STEP] if filtered.shape[0] >= 4 * SEABED_BEAM_STEP else filtered
        k = (beams.shape[0] - 1) * SEABED_PERCENTILE // 100
        # an order statistic along each range, on float32 rows: numpy selects in float32 three
        # times faster than in uint8, and along a row faster than down a column
        level = np.partition(beams.T.astype(np.float32), k, axis=1)[:, k]
        k = max(1, int(round(smooth_m / range_resolution_m))) | 1
        self.level = cv2.blur(level[None, :], (k, 1), borderType=cv2.BORDER_REPLICATE)[0]
        self._sum = np.concatenate([[0.0], np.cumsum(self.level, dtype=np.float64)])

    def mean(self, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """The mean level over bins [start, stop) (arrays, stop > start)."""
        return (self._sum[stop] - self._sum[start]) / (stop - start)


class ShadowTest:
    """The highlight-and-shadow test on one ping (beams x bins, filtered).

    `stands_up`: for each sample, whether it may be part of an object: somewhere within
    `reach_m` behind it on its beam (after `guard_bins`: an object's own body lies between its
    front and its shadow), a stretch of `shadow_length_m` is at most `ratio_max` of the seabed's
    level over those ranges (its shadow); or that cannot be told: no seabed is seen anywhere in
    reach (the level under `seabed_min`). Near the ping's end the stretches are what is left of
    it: an echo there is judged on fewer samples, and one with none behind it (the last
    `guard_bins`) stands up only over dark water.

    `shadows_of`: which shadow lies behind each component: the pieces of one object that speckle
    broke apart share it, and are one obstacle."""

    def __init__(self, filtered: np.ndarray, range_resolution_m: float, shadow_length_m: float, reach_m: float,
                 guard_bins: int, ratio_max: float, seabed_min: float):
        n_beams, n_bins = filtered.shape
        seabed = SeabedReference(filtered, range_resolution_m)
        window = max(1, int(round(shadow_length_m / range_resolution_m)))
        self.reach = reach = max(0, int(round(reach_m / range_resolution_m)))
        self.lead = lead = 1 + guard_bins
        # each stretch starting at bin k: its mean against the seabed's, where it can be judged.
        # A stretch is dark when its sum is at most `ratio` x its length x the seabed's level
        # there: one comparison of integer sums against a limit per bin, no ratios divided out.
        start = np.arange(n_bins)
        stop = np.minimum(start + window, n_bins)
        level = seabed.mean(start, stop)
        judged = level >= seabed_min
        # each stretch's sum (OpenCV's box filter, anchored at its first bin; past the ping's end
        # it sums what is left), exact in float32 for 8-bit samples
        totals = cv2.boxFilter(filtered, cv2.CV_32F, (window, 1), anchor=(0, 0), normalize=False,
                               borderType=cv2.BORDER_CONSTANT)
        seabed_sum = (stop - start) * level

        def dark_under(ratio: float) -> np.ndarray:
            return totals <= np.where(judged, ratio * seabed_sum, -1.0).astype(np.float32)[None, :]

        # a shadow's extent, to tell which pieces share one: looser than the test, since speckle
        # lightens parts of a shadow that are still one
        self.shadow = dark_under(ratio_max + SHADOW_EXTENT_SLACK).view(np.uint8)
        self._strict = dark_under(ratio_max)
        self._filtered, self._seabed = filtered, seabed
        self._seabed_min, self._res = seabed_min, range_resolution_m
        # a dark stretch starting from `lead` to `lead + reach` bins behind each sample (a
        # dilation anchored at its first cell takes the maximum over the cells after it)
        dark_ahead = cv2.dilate(self._strict.view(np.uint8), np.ones((1, reach + 1), np.uint8), anchor=(0, 0),
                                borderType=cv2.BORDER_CONSTANT, borderValue=0)
        behind = np.zeros((n_beams, n_bins), bool)
        behind[:, :n_bins - lead] = dark_ahead[:, lead:]
        # nothing in reach can be judged: dark water behind, or the ping's end with dark water at it
        counts = np.concatenate([[0], np.cumsum(judged)])
        first, last = np.minimum(start + lead, n_bins), np.minimum(start + lead + reach + 1, n_bins)
        unjudged = (counts[last] == counts[first]) & ((first < n_bins) | ~judged)
        self.stands_up = behind | unjudged[None, :]
        self._shadow_labels: np.ndarray | None = None

    def casters(self, min_length_m: float, front_m: float, echoed: frozenset = frozenset(),
                min_beams: int = 2) -> list[tuple]:
        """What casts a shadow though its echo is lost in the seabed's (a weak echo over a bright
        seabed): each shadow at least `min_length_m` long that starts on lit seabed, and the
        `front_m` in front of it on its beams, where the object stands; but for the shadows
        `echoed` (labels as `shadows_of` gives them), whose objects' echoes are found. Returns
        (box, own, shadow): the box b0:b1, j0:j1 of those samples in the ping, which of them are
        the caster's, and the shadow's label."""
        n_bins = self._strict.shape[1]
        # (BBDT: the same labels as the default, its statistics gathered three times faster)
        n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(self._strict.view(np.uint8), 8, cv2.CV_32S,
                                                                            cv2.CCL_BBDT)
        front = max(1, int(round(front_m / self._res)))
        least = int(round(min_length_m / self._res))
        long_enough = np.nonzero((stats[1:, cv2.CC_STAT_HEIGHT] >= min_beams)
                                 & (stats[1:, cv2.CC_STAT_WIDTH] >= least))[0] + 1
        if not len(long_enough):
            return []
        shadow_labels, seabed = self._labels_of_shadows(), self._seabed
        found = []
        for i in long_enough:
            b0, j0 = int(stats[i, cv2.CC_STAT_TOP]), int(stats[i, cv2.CC_STAT_LEFT])
            b1, j1 = b0 + int(stats[i, cv2.CC_STAT_HEIGHT]), j0 + int(stats[i, cv2.CC_STAT_WIDTH])
            # the looser shadow it lies in (the test's dark samples are the extent's too): the
            # label at any of its samples, one on its first beam
            shadow = int(shadow_labels[b0, j0 + int(np.argmax(labels[b0, j0:j1] == i))])
            if shadow in echoed:
                continue
            own = labels[b0:b1, j0:j1] == i  # (on every beam of its box: 8-connected, its beams are contiguous)
            near = j0 + np.argmax(own, axis=1)  # each beam's first shadow sample
            lit = near - front >= 0
            if lit.sum() < min_beams:
                continue
            beams = np.arange(b0, b1)[lit]
            starts = near[lit] - front
            # the shadow starts on lit seabed, not on the water before the seabed is seen
            if float(np.add.reduce(seabed.level[starts])) < self._seabed_min * len(starts):
                continue
            # lit seabed for LIT_BEFORE_M in front: not a dark patch, nor a piece of a longer shadow
            first = np.maximum(near[lit] - int(round(LIT_BEFORE_M / self._res)), 0)
            span = np.maximum(near[lit] - first, 1)
            sums = np.zeros((len(beams), n_bins + 1), np.int32)
            np.cumsum(self._filtered[beams], axis=1, dtype=np.int32, out=sums[:, 1:])
            rows = np.arange(len(beams))
            before = float(((sums[rows, near[lit]] - sums[rows, first]) / span).mean())
            level = float(seabed.mean(first, near[lit]).mean())  # (first < near: lit has front >= 1 before it)
            if before < LIT_MIN * level:
                continue
            box = (int(beams.min()), int(beams.max()) + 1, int(starts.min()), int(near[lit].max()))
            mask = np.zeros((box[1] - box[0], box[3] - box[2]), bool)
            for b, k in zip(beams, starts):
                mask[b - box[0], k - box[2]:k - box[2] + front] = True
            found.append((box, mask, shadow))
        return found

    def shadows_of(self, labels: np.ndarray, n: int) -> np.ndarray:
        """For each of `n` components (`labels`, as OpenCV's connected components give them),
        the shadow most of its beams meet within reach behind it (a label of the ping's
        shadows, ties to the lowest), 0 for none: the pieces of one object that speckle broke
        apart share it. All at once, from the components' samples: a few in a thousand."""
        shadow_labels = self._labels_of_shadows()
        n_beams, n_bins = labels.shape
        # (np.flatnonzero of bools: numpy's 2-d nonzero, or on labels, takes ten times as long)
        at = np.flatnonzero(labels > 0)
        beam, bin_ = np.divmod(at, n_bins)
        # each component's farthest sample on each of its beams
        far = np.full(n * n_beams, -1, np.int64)
        np.maximum.at(far, labels.ravel()[at] * n_beams + beam, bin_)
        met_at = np.flatnonzero(far >= 0)
        component, beam = np.divmod(met_at, n_beams)
        bins = np.minimum(far[met_at][:, None] + np.arange(self.lead, self.lead + self.reach + 1)[None, :],
                          n_bins - 1)
        met = shadow_labels[beam[:, None], bins]
        first = met[np.arange(len(met)), np.argmax(met > 0, axis=1)]  # each beam's first shadow, or 0
        # the votes of its beams: argmax takes the lowest of the most voted, and 0 where none is met
        votes = np.zeros((n, int(first.max(initial=0)) + 1), np.int32)
        np.add.at(votes, (component, first), 1)
        votes[:, 0] = 0
        return votes.argmax(axis=1)

    def _labels_of_shadows(self) -> np.ndarray:
        if self._shadow_labels is None:
            self._shadow_labels = cv2.connectedComponentsWithAlgorithm(self.shadow, 8, cv2.CV_32S, cv2.CCL_BBDT)[1]
        return self._shadow_labels


def merge_groups(blobs: list[np.ndarray], gap_px: float, shadows: list[int] | None = None) -> list[list[int]]:
    """Groups of blobs (each its pixels as N x 2 points) that lie within `gap_px` of each other
    or share a shadow (`shadows`: one per blob, 0 for none), transitively: the pieces of one
    echo that speckle broke apart. The gap is measured between the vertices of the blobs'
    convex hulls, which are never nearer than the blobs themselves."""
    n = len(blobs)
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if n > 1 and gap_px > 0:
        points = [b.astype(np.float32) for b in blobs]
        hulls: dict[int, np.ndarray] = {}  # (only of the blobs in a pair that may be near)

        def hull(i: int) -> np.ndarray:
            if i not in hulls:
                hulls[i] = cv2.convexHull(points[i]).reshape(-1, 2)
            return hulls[i]

        # the pairs whose boxes, grown by the gap, overlap: the only ones that may be that near
        x, y, w, h = np.array([cv2.boundingRect(b) for b in points], np.float64).T  # (x + w is past the last)
        x0, y0, x1, y1 = x - gap_px, y - gap_px, x + w + gap_px, y + h + gap_px
        overlap = (x0[:, None] <= x1[None, :]) & (x1[:, None] >= x0[None, :]) & (y0[:, None] <= y1[None, :]) \
            & (y1[:, None] >= y0[None, :])
        for i, j in zip(*(ix.tolist() for ix in np.nonzero(overlap))):
            if i >= j or root(i) == root(j):
                continue
            d = hull(i)[:, None, :] - hull(j)[None, :, :]
            if math.sqrt(float((d * d).sum(axis=-1).min())) <= gap_px + 1.0:
                parent[root(j)] = root(i)
    if shadows is not None:
        first: dict[int, int] = {}
        for i, shadow in enumerate(shadows):
            if shadow:
                if shadow in first:
                    parent[root(i)] = root(first[shadow])
                else:
                    first[shadow] = i
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())
