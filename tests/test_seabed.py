"""The highlight-and-shadow test: what stands up from the seabed is told from the seabed by the
shadow behind it; over dark water there is nothing to tell, and everything is kept."""

import numpy as np
import pytest

from sonarnav.services.segmentation.seabed import ShadowTest, merge_groups

RES = 0.02  # m per sample


def seabed_ping(seed=3, beams=64, bins=400, level=120):
    rng = np.random.default_rng(seed)
    ping = rng.normal(level, 15, (beams, bins)).clip(0, 255).astype(np.uint8)
    ping[:, :60] = 10  # water before the seabed starts
    return ping


def shadow_test(ping, **kw):
    args = dict(shadow_length_m=1.5, reach_m=1.0, guard_bins=3, ratio_max=0.5, seabed_min=30.0)
    args.update(kw)
    return ShadowTest(ping.astype(np.float32), RES, **args)


def test_an_echo_with_its_shadow_stands_up_and_a_bright_patch_of_seabed_does_not():
    ping = seabed_ping()
    ping[20:30, 150:160] = 230  # an object's echo, and its shadow to the end of the ping
    ping[20:30, 160:] = 15
    ping[40:50, 150:160] = 230  # a bright patch of seabed, seabed behind it
    t = shadow_test(ping)
    assert t.stands_up[20:30, 150:158].all()
    assert not t.stands_up[40:50, 150:158].any()


@pytest.mark.parametrize("body_m, kept", [(0.4, True), (0.9, True), (1.5, False)])
def test_the_shadow_may_start_behind_the_objects_own_body_within_reach(body_m, kept):
    ping = seabed_ping()
    start = 150 + int(body_m / RES)
    ping[20:30, 150:start] = 200  # the object's front and body
    ping[20:30, start:] = 15
    assert shadow_test(ping).stands_up[20:30, 150].all() == kept


def test_over_dark_water_nothing_can_be_told_and_all_is_kept():
    ping = np.full((32, 300), 8, np.uint8)
    ping[10:14, 100:106] = 200
    assert shadow_test(ping).stands_up.all()


def test_at_the_pings_end_an_echo_is_judged_on_what_is_left():
    ping = seabed_ping()
    ping[20:30, 390:394] = 230  # a bright patch 6 samples from the end, seabed behind
    up = shadow_test(ping).stands_up
    assert not up[20:30, 390:394].any()
    assert not up[20:30, -1].any()  # nothing behind, seabed at it: not an object


def test_pieces_sharing_a_shadow_or_within_the_gap_are_one():
    a = np.array([[0, 0], [0, 5], [5, 0], [5, 5]], float)
    table = [
        ([a, a + [7, 0]], 3.0, None, [[0, 1]]),  # 2 px apart, within 3
        ([a, a + [20, 0]], 3.0, None, [[0], [1]]),
        ([a, a + [20, 0]], 3.0, [4, 4], [[0, 1]]),  # one shadow behind both
        ([a, a + [20, 0], a + [40, 0]], 3.0, [4, 0, 0], [[0], [1], [2]]),
        ([a, a + [7, 0]], 0.0, None, [[0], [1]]),  # no merging
    ]
    for blobs, gap, shadows, groups in table:
        assert sorted(merge_groups(blobs, gap, shadows)) == groups
