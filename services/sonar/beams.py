"""The realistic model's loops over its rays and the cells of a ping, compiled with numba: each
ray's nearest disc, forming the beams from the rays that meet an obstacle, and speckle, noise
and quantisation.

All three were numpy: the nearest discs every disc against every ray at once, the beams two
matrix products (beams x rays by rays x bins) whose right factors are nearly all zeros (an echo
covers a few bins of a ray, a shadow is a step), the finish a dozen passes over the ping. Here
each cell is visited once: a ping with ten piles in view renders in 1.24-1.30 ms against
1.95-2.03 ms. The nearest discs are numpy's float64 arithmetic and the finish its float32
operations in its order, so their bits are the same; the beams are the same sums in another
order, so their last bits differ.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def nearest_discs(ux, uy, ox, oy, radius, c, hit, cos_inc, which):
    """Each ray (unit vector ux, uy) against every disc (centre ox, oy, `radius`, and c = r^2 -
    |centre|^2): where a disc nearer than `hit` meets it, `hit` gets the range, `cos_inc` the
    cosine of the incidence and `which` (if not empty) the disc's index; the first of equal
    ranges keeps the ray, and a sonar inside a disc meets it at 0."""
    for i in range(ux.shape[0]):
        best, k_best = np.inf, 0
        for k in range(ox.shape[0]):
            proj = ux[i] * ox[k] + uy[i] * oy[k]
            disc = c[k] + proj * proj
            t = proj - np.sqrt(disc) if disc >= 0 else np.inf
            if not t >= 0:
                t = 0.0 if disc >= 0 and proj >= 0 else np.inf
            if t < best:
                best, k_best = t, k
        if best < hit[i]:
            nx = (best * ux[i] - ox[k_best]) / radius[k_best]
            ny = (best * uy[i] - oy[k_best]) / radius[k_best]
            cos_inc[i] = abs(nx * ux[i] + ny * uy[i])
            hit[i] = best
            if which.shape[0] > 0:
                which[i] = k_best


@njit(cache=True)
def form_beams(pattern, rays, cols, values, shadow_start, seabed_profile, texture):
    """(beams, lit): each beam's echo, the seabed's (`seabed_profile` by bin, times `texture`
    (beams x bins) where it is not empty) less what the obstacles shadow, and how much of each
    cell's footprint is unshadowed.

    The echo of ray `rays[j]` is `values[j, k]` at bin `cols[j, k]` (repeats add), weighted by
    `pattern[beam, rays[j]]`; its shadow starts at bin `shadow_start[j]` (past the last bin:
    none; -1 for every ray: no shadows at all)."""
    n_beams, n_bins = pattern.shape[0], seabed_profile.shape[0]
    textured = texture.shape[0] > 0
    beams = np.empty((n_beams, n_bins), np.float32)
    lit = np.empty((n_beams, n_bins), np.float32)
    echo = np.empty(n_bins, np.float32)
    steps = np.empty(n_bins + 1, np.float32)
    zero, one = np.float32(0.0), np.float32(1.0)
    for b in range(n_beams):
        echo[:] = zero
        steps[:] = zero
        for j in range(rays.shape[0]):
            w = pattern[b, rays[j]]
            for k in range(cols.shape[1]):
                echo[cols[j, k]] += w * values[j, k]
            if shadow_start[j] >= 0:
                steps[min(shadow_start[j], n_bins)] += w
        shade = zero
        for i in range(n_bins):
            seabed = seabed_profile[i] * texture[b, i] if textured else seabed_profile[i]
            shade += steps[i]
            beams[b, i] = (seabed + echo[i]) - shade * seabed
            lit[b, i] = one - shade
    return beams, lit


@njit(cache=True)
def finish(image, speckle_u, table, lit, noise_floor, receiver_var, log_u):
    """The ping as uint8: `image` times the speckle (drawn by its quantile `table` at the
    uniform draws `speckle_u`; none when that is empty), plus the Rayleigh noise of the
    variance (lit cells' reverberation, `noise_floor` clipped to [0, 1] of the footprint,
    squared, plus `receiver_var` by bin) at `log_u` = ln(1 - u) (none when empty), clipped to
    0-255: numpy's operations on float32, in numpy's order."""
    n_beams, n_bins = image.shape
    speckled, noisy = speckle_u.shape[0] > 0, log_u.shape[0] > 0
    levels = np.float32(table.shape[0])
    last = table.shape[0] - 1
    floor, minus_two = np.float32(noise_floor), np.float32(-2.0)
    zero, one, top = np.float32(0.0), np.float32(1.0), np.float32(255.0)
    out = np.empty((n_beams, n_bins), np.uint8)
    for b in range(n_beams):
        for i in range(n_bins):
            v = image[b, i]
            if speckled:
                v *= table[min(np.int32(speckle_u[b, i] * levels), last)]
            if noisy:
                f = min(max(lit[b, i], zero), one) * floor
                var = f * f + receiver_var[i]
                var *= minus_two
                var *= log_u[b, i]
                v += np.sqrt(var)
            out[b, i] = np.uint8(min(max(v, zero), top))
    return out
