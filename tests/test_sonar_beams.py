"""The realistic model's compiled loops against the numpy they replace."""

import numpy as np
import pytest

from sonarnav.services.sonar import beams
from sonarnav.services.sonar.core import NO_ARRAY, NO_TABLE, SonarParams, _pulse_samples, speckle_quantiles


def dense_beams(pattern, rays, cols, values, shadow_start, profile, texture):
    """The two matrix products of the numpy model: echo and shadows as dense rays x bins."""
    n_bins = len(profile)
    echo = np.zeros((len(rays), n_bins), np.float32)
    np.add.at(echo, (np.arange(len(rays))[:, None], cols), values)
    seabed = profile[None, :] * texture if texture.size else np.broadcast_to(profile[None, :], (len(pattern), n_bins))
    sub = pattern[:, rays]
    out = seabed + sub @ echo
    step = (np.arange(n_bins)[None, :] >= shadow_start[:, None]) & (shadow_start[:, None] >= 0)
    shade = sub @ step.astype(np.float32)
    return out - shade * seabed, 1 - shade


@pytest.mark.parametrize("textured", [False, True])
@pytest.mark.parametrize("shadows", [True, False])
def test_beams_are_the_matrix_products(textured, shadows):
    p = SonarParams(water_depth_m=2.5)
    rng = np.random.default_rng(5)
    rays = np.sort(rng.choice(len(p.ray_angles_rad), 80, replace=False))
    r = p.bin_ranges_m.astype(np.float32)
    start = rng.uniform(0.5, 31.0, (80, 1)).astype(np.float32)  # some past the last bin
    cols, values = _pulse_samples(r, start, rng.uniform(20, 200, (80, 1)), p.pulse_length_m)
    shadow_start = np.searchsorted(r, (start + p.pulse_length_m)[:, 0]) if shadows else np.full(80, -1)
    texture = rng.lognormal(0, 0.3, (p.n_beams, p.n_bins)).astype(np.float32) if textured else NO_ARRAY
    got, lit = beams.form_beams(p.beam_pattern, rays, cols, values, shadow_start, p.seabed_profile, texture)
    want, want_lit = dense_beams(p.beam_pattern, rays, cols, values, shadow_start, p.seabed_profile, texture)
    # the same sums in another order: equal to float32's rounding
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(lit, want_lit, rtol=1e-5, atol=1e-5)


def test_no_rays_is_the_open_scene():
    p = SonarParams(water_depth_m=2.5)
    got, lit = beams.form_beams(p.beam_pattern, np.zeros(0, np.int64), np.zeros((0, 1), np.int64),
                                np.zeros((0, 1), np.float32), np.zeros(0, np.int64), p.seabed_profile, NO_ARRAY)
    assert np.array_equal(got, np.broadcast_to(p.seabed_profile, got.shape)) and (lit == 1).all()


def numpy_finish(image, u, table, lit, noise_floor, receiver_var, log_u):
    """The numpy model's speckle, noise and quantisation, as it was."""
    image = image.copy()
    if u.size:
        scaled = u * np.float32(len(table))
        index = np.minimum(scaled.astype(np.int32), len(table) - 1)
        image *= table.take(index)
    if log_u.size:
        var = np.clip(lit, 0.0, 1.0)
        var *= np.float32(noise_floor)
        np.square(var, out=var)
        var += receiver_var[None, :]
        var *= -2.0
        var *= log_u
        image += np.sqrt(var)
    return np.clip(image, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("speckle, noise", [(True, True), (True, False), (False, True), (False, False)])
def test_finish_is_numpys_to_the_bit(speckle, noise):
    p = SonarParams(water_depth_m=2.5)
    rng = np.random.default_rng(9)
    image = rng.uniform(-20, 300, (p.n_beams, p.n_bins)).astype(np.float32)
    lit = rng.uniform(-0.2, 1.2, image.shape).astype(np.float32)
    u = rng.random(image.shape, dtype=np.float32) if speckle else NO_ARRAY
    table = speckle_quantiles(4.0) if speckle else NO_TABLE
    log_u = np.log(np.float32(1) - rng.random(image.shape, dtype=np.float32)) if noise else NO_ARRAY
    got = beams.finish(image, u, table, lit, 12.0, p.receiver_noise_var[0], log_u)
    want = numpy_finish(image, u, table, lit, 12.0, p.receiver_noise_var[0], log_u)
    assert got.dtype == np.uint8 and np.array_equal(got, want)


def test_a_real_heads_sonar_service_loads_no_compiler():
    """numba (some 70 MB) is for simulated pings: the service an 83B or Oculus head feeds goes without."""
    import subprocess
    import sys

    code = "import sys, sonarnav.services.sonar.service; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    assert out.stdout.strip() == "False"
