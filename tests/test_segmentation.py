"""Simulated sonar -> fan image -> segmented obstacles, against the truth."""

import dataclasses
import math

import numpy as np
import pytest

from sonarnav.services.shared.fan import FanGeometry
from sonarnav.services.segmentation.core import SegmentationParams, Segmenter, protection_axes
from sonarnav.services.sonar.core import SonarParams, render_ping

GEOM = FanGeometry()
SONAR = SonarParams(model="clean")  # the paper's images, with its fixed threshold and circles
PAPER = SegmentationParams(threshold_mode="fixed", circle_fit="enclosing", beam_width_deg=0.0, extended_piece_m=0.0)
REALISTIC = SonarParams()


DOMAINS = pytest.mark.parametrize("domain", ["polar", "fan"])


def segment(obstacles, params=PAPER, seed=0, sonar=SONAR, pose=((0.0, 0.0), 0.0), domain="polar"):
    rng = np.random.default_rng(seed)
    ping = render_ping(sonar, np.array(pose[0]), pose[1], obstacles, rng)
    seg = Segmenter(GEOM, dataclasses.replace(params, domain=domain))
    fan = seg.fan_image(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m)
    return seg.segment_ping(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m, 3.5)[0], ping, fan


def test_ping_geometry_is_the_deltat_s():
    assert SONAR.beam_angles_rad.shape == (120,)
    assert math.degrees(SONAR.beam_angles_rad[-1] - SONAR.beam_angles_rad[0]) == pytest.approx(119.0)
    assert SONAR.range_resolution_m == pytest.approx(0.06)


def test_fan_image_shape_and_empty_outside():
    _, ping, fan = segment([])
    assert ping.shape == (120, 500) and ping.dtype == np.uint8
    assert fan.shape == (500, 866)
    assert fan[GEOM.mask == 0].max() == 0


@pytest.mark.parametrize("x, y, r", [(0.0, 10.0, 0.5), (-4.0, 15.0, 1.0), (6.0, 22.0, 0.5), (2.0, 5.0, 0.2)])
@DOMAINS
def test_one_obstacle_found_where_it_is(x, y, r, domain):
    dets, _, _ = segment([(x, y, r)], seed=int(abs(10 * x) + y), domain=domain)
    assert len(dets) == 1
    d = dets[0]
    assert math.hypot(d.center_m[0] - x, d.center_m[1] - y) < 0.15
    assert d.semi_axes_m[0] == pytest.approx(r, abs=0.15)
    assert d.protection_semi_axes_m == pytest.approx((3.5, 3.5))


@pytest.mark.parametrize("x, y, r", [(0.0, 10.0, 0.5), (-4.0, 15.0, 1.0), (6.0, 22.0, 0.5), (1.0, 3.0, 0.5)])
@pytest.mark.parametrize("depth", [0.0, 1.5])
@DOMAINS
def test_realistic_sonar_obstacle_found_behind_its_front(x, y, r, depth, domain):
    # the sonar sees the near side only and its sides fade at oblique incidence: the radius
    # comes out short, and the centre short by as much. Ping by ping the speckle moves both;
    # over 8 pings the medians hold to a quarter metre, or 0.4 r (a 1 m pile at 15 m in deep
    # water is the worst here: 0.60 m and 0.37 m over 30 pings). Beyond 20 m a 0.5 m pile is
    # missed in some pings (docs/segmentation: recall 0.78 at 20 m); nothing else is found.
    sonar = SonarParams(water_depth_m=depth)
    radii, errors = [], []
    for k in range(8):
        dets, _, _ = segment([(x, y, r)], params=SegmentationParams(), sonar=sonar, seed=int(abs(10 * x) + y) + k,
                             domain=domain)
        assert len(dets) <= 1, [d.center_m for d in dets]
        if not dets:
            continue
        d = dets[0]
        radii.append(d.semi_axes_m[0])
        errors.append(math.hypot(d.center_m[0] - x, d.center_m[1] - y))
        footprint = math.hypot(*d.center_m) * math.radians(1.0)  # the bearing's uncertainty, at the echo
        assert d.protection_semi_axes_m[0] == pytest.approx(3.5 + footprint, abs=0.02)
    assert len(radii) >= 6
    assert np.median(errors) < max(0.25, 0.4 * r)
    assert r - 0.4 <= np.median(radii) < r + 0.15


def test_realistic_sonar_shows_shadow_seabed_and_ghost():
    deep, shallow = REALISTIC, SonarParams(water_depth_m=1.5)
    rng = np.random.default_rng(0)
    beam = int(np.argmin(np.abs(deep.beam_angles_rad)))
    r = deep.bin_ranges_m
    ping = render_ping(shallow, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], rng).astype(float)
    front = (r > 9.5) & (r < 9.8)
    behind = (r > 14.0) & (r < 29.0)
    aside = ping[beam - 20]
    assert ping[beam][front].max() > 150  # the echo of the near side
    assert ping[beam][behind].mean() < 0.3 * aside[behind].mean()  # its shadow on the lit seabed
    assert aside[(r > 20) & (r < 29)].mean() > 4 * aside[(r > 3) & (r < 6)].mean()  # the seabed far out
    flat = dataclasses.replace(shallow, ghost_level=0.0, speckle_looks=0.0, noise_floor=0.0, receiver_noise=0.0)
    with_ghost = dataclasses.replace(flat, ghost_level=0.3)
    g = render_ping(with_ghost, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], rng).astype(float)
    n = render_ping(flat, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], rng).astype(float)
    delay = math.hypot(9.5, 3.0) - 9.5  # the surface-seabed bounce: 2 x 1.5 m deep
    ghost = (r > 9.5 + delay) & (r < 9.5 + delay + 0.3)
    assert g[beam][ghost].max() > n[beam][ghost].max() + 20
    assert render_ping(dataclasses.replace(REALISTIC, model="clean"), np.zeros(2), 0.0, [], rng).max() < 100


def test_realistic_effects_switch_off():
    quiet = SonarParams(speckle_looks=0.0, noise_floor=0.0, receiver_noise=0.0, ghost_level=0.0)
    ping = render_ping(quiet, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], np.random.default_rng(0))
    assert ping[:, quiet.bin_ranges_m > 10.5].max() == 0  # no background, no ghost, nothing behind
    assert ping.max() > 150
    with pytest.raises(ValueError, match="model"):
        SonarParams(model="fancy")
    with pytest.raises(ValueError, match="water_depth_m"):
        SonarParams(water_depth_m=0.2)


@pytest.mark.parametrize("sonar, params", [(SONAR, PAPER), (REALISTIC, SegmentationParams()),
                                           (SonarParams(water_depth_m=1.5), SegmentationParams())],
                         ids=["paper", "realistic-deep", "realistic-shallow"])
@DOMAINS
def test_noise_alone_gives_nothing(sonar, params, domain):
    for seed in range(5):
        assert segment([], seed=seed, sonar=sonar, params=params, domain=domain)[0] == []


@DOMAINS
def test_several_obstacles_and_seen_from_a_moved_vehicle(domain):
    truth = [(1.0, 12.0, 0.5), (-3.0, 8.0, 0.8), (4.0, 20.0, 1.2)]
    pos, heading = (2.0, -1.0), math.radians(10)
    dets, _, _ = segment(truth, pose=(pos, heading), domain=domain)
    assert len(dets) == 3
    from sonarnav.services.shared.geometry import world_to_vehicle
    expected = [world_to_vehicle(np.array(t[:2]), np.array(pos), heading) for t in truth]
    for e in expected:
        assert min(math.hypot(d.center_m[0] - e[0], d.center_m[1] - e[1]) for d in dets) < 0.2


@DOMAINS
def test_ellipse_fit_of_a_wall(domain):
    # a row of touching discs across the view: a wide, shallow blob
    wall = [(x, 12.0, 0.4) for x in np.arange(-2.0, 2.01, 0.4)]
    dets, _, _ = segment(wall, params=SegmentationParams(shape="ellipse", extended_piece_m=0.0), domain=domain)
    assert len(dets) == 1
    d = dets[0]
    assert d.shape == "ellipse"
    assert d.semi_axes_m[0] == pytest.approx(2.4, abs=0.35) and d.semi_axes_m[1] == pytest.approx(0.4, abs=0.2)
    assert abs(abs(math.degrees(d.orientation_rad)) - 90) < 10  # major axis across the view (east-west)


def test_protection_axes():
    assert protection_axes(0.5, 0.5, 3.5) == (3.5, 3.5)
    assert protection_axes(2.0, 0.5, 1.5) == (3.0, 1.5)
    assert protection_axes(4.0, 2.0, 1.5) == (4.0, 2.0)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="shape"):
        Segmenter(GEOM, SegmentationParams(shape="blob"))
    with pytest.raises(ValueError, match="odd"):
        Segmenter(GEOM, SegmentationParams(median_kernel_px=4))
    with pytest.raises(ValueError, match="domain"):
        SegmentationParams(domain="cartesian")


@pytest.mark.parametrize("k", [3, 5, 7])
def test_the_median_along_range_is_the_median(k):
    from sonarnav.services.segmentation.core import median_along_range
    ping = np.random.default_rng(k).integers(0, 256, (7, 40), dtype=np.uint8)
    padded = np.pad(ping, ((0, 0), (k // 2, k // 2)), mode="edge")
    expected = np.median(np.lib.stride_tricks.sliding_window_view(padded, k, axis=1), axis=-1)
    assert np.array_equal(median_along_range(ping, k), expected.astype(np.uint8))


@pytest.mark.parametrize("threads", [1, 2])
def test_components_are_opencvs_default_labelling(threads):
    """BBDT, chosen for its speed, labels and measures as the default algorithm does: on
    speckle, blobs and a realistic ping's candidates, into a buffer of their own or not."""
    import cv2
    from sonarnav.services.segmentation.core import components
    rng = np.random.default_rng(threads)
    images = []
    for k in range(40):
        binary = (rng.random((rng.integers(1, 300), rng.integers(1, 500))) < rng.uniform(0.01, 0.6)).astype(np.uint8)
        images.append(cv2.medianBlur(binary * 255, 3) if k % 2 else binary)
    ping = render_ping(REALISTIC, np.zeros(2), 0.0, [(0.0, 10.0, 0.5), (-4.0, 18.0, 1.0)], rng)
    images.append(((ping > 60) * 255).astype(np.uint8))
    before = cv2.getNumThreads()
    cv2.setNumThreads(threads)
    try:
        for binary in images:
            expected = cv2.connectedComponentsWithStats(binary, connectivity=8)
            buffer = np.full(binary.size + 1, 7, np.int32)
            for got in (components(binary), components(binary, buffer[:-1].reshape(binary.shape))):
                assert got[0] == expected[0]
                for a, b in zip(got[1:], expected[1:]):
                    assert np.array_equal(a, b)
            assert np.array_equal(buffer[:-1], expected[1].ravel()) and buffer[-1] == 7
    finally:
        cv2.setNumThreads(before)


def _first_hits_disc_by_disc(ray_angles_rad, local):
    """The rays' nearest discs the plain way, one disc after another (the oracle)."""
    ux, uy = np.sin(ray_angles_rad), np.cos(ray_angles_rad)
    hit, cos_inc = np.full(ray_angles_rad.shape, np.inf), np.zeros(ray_angles_rad.shape)
    which = np.full(ray_angles_rad.shape, -1)
    for k, (ox, oy, radius) in enumerate(local):
        proj = ux * ox + uy * oy
        disc = radius * radius - (ox * ox + oy * oy) + proj * proj
        ok = disc >= 0
        t = np.where(ok, proj - np.sqrt(np.where(ok, disc, 0.0)), np.inf)
        t = np.where(t >= 0, t, np.where(ok & (proj >= 0), 0.0, np.inf))
        nearer = t < hit
        nx, ny = (t * ux - ox) / radius, (t * uy - oy) / radius
        cos_inc = np.where(nearer, np.abs(nx * ux + ny * uy), cos_inc)
        hit = np.where(nearer, t, hit)
        which[nearer] = k
    return hit, cos_inc, which


def test_first_hits_of_all_discs_at_once_are_those_disc_by_disc():
    from sonarnav.services.sonar.core import first_hits
    rays = REALISTIC.ray_angles_rad
    rng = np.random.default_rng(4)
    for k in range(60):
        local = [(float(rng.uniform(-15, 15)), float(rng.uniform(-2, 30)), float(rng.uniform(0.05, 2.0)))
                 for _ in range(rng.integers(1, 15))]
        if k % 3 == 0:
            local += [local[0], (0.0, 0.3, 0.5)]  # a disc twice (the first keeps its rays), the sonar inside one
        which = np.full(rays.shape, -1)
        with np.errstate(invalid="ignore"):
            hit, cos_inc = first_hits(rays, local, which)
            expected = _first_hits_disc_by_disc(rays, local)
        assert np.array_equal(hit, expected[0]) and np.array_equal(cos_inc, expected[1])
        assert np.array_equal(which, expected[2])


def test_on_the_papers_images_both_domains_find_the_same_obstacles():
    rng = np.random.default_rng(1)
    for _ in range(15):
        obstacles = [(rng.uniform(-8, 8), rng.uniform(3, 28), rng.uniform(0.3, 1.5)) for _ in range(3)]
        seed = int(rng.integers(1000))
        polar, _, _ = segment(obstacles, seed=seed)
        fan, _, _ = segment(obstacles, seed=seed, domain="fan")
        assert sorted(d.center_m + d.semi_axes_m for d in polar) == sorted(d.center_m + d.semi_axes_m for d in fan)


def test_on_realistic_pings_the_polar_domain_finds_what_the_fan_finds():
    """The polar pipeline is the fan's, run where there is something; on realistic shallow-water
    pings its detections are the fan's ones, give or take a marginal echo (the shadow test, which
    only the polar domain has, off)."""
    sonar = SonarParams(water_depth_m=1.5)
    rng = np.random.default_rng(3)
    same = total = 0
    for seed in range(20):
        obstacles = [(rng.uniform(-6, 6), rng.uniform(4, 24), 0.5) for _ in range(3)]
        echoes_only = SegmentationParams(shadow_ratio_max=0.0)
        polar, _, _ = segment(obstacles, params=echoes_only, sonar=sonar, seed=seed)
        fan, _, _ = segment(obstacles, params=echoes_only, sonar=sonar, seed=seed, domain="fan")
        for d in fan:
            total += 1
            same += any(math.hypot(d.center_m[0] - e.center_m[0], d.center_m[1] - e.center_m[1]) < 0.05 for e in polar)
        assert abs(len(polar) - len(fan)) <= 1
    assert same >= 0.95 * total and total >= 50


@DOMAINS
def test_small_blobs_are_judged_by_their_contrast_against_their_surroundings(domain):
    """A textured seabed: a bright patch among bright patches is not an obstacle; a pile in
    dark water is, however faint the rest of the scene."""
    sonar = SonarParams(water_depth_m=2.5, seabed_texture=0.6)
    rng = np.random.default_rng(4)
    pile = (2.0, 12.0, 0.5)
    adaptive = SegmentationParams(domain=domain, shadow_ratio_max=0.0)  # the contrast test alone
    judged = dataclasses.replace(adaptive, contrast_min=3.0)
    kept_piles, far_before, far_after = 0, 0, 0
    for k in range(10):
        ping = render_ping(sonar, np.array([0.0, 0.3 * k]), 0.0, [(pile[0], pile[1] + 0.3 * k, pile[2])], rng)
        for params, counts in ((adaptive, "before"), (judged, "after")):
            seg = Segmenter(GEOM, params)
            found = seg.segment_ping(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m, 3.5)[0]
            on_pile = [d for d in found if math.dist(d.center_m, pile[:2]) < 1.0]
            far = sum(math.hypot(*d.center_m) > 24 for d in found)  # the seabed's texture, where the beam meets it
            if counts == "before":
                far_before += far
            else:
                far_after += far
                kept_piles += len(on_pile) == 1
    assert kept_piles == 10
    assert far_before >= 30 and far_after <= far_before / 4, (far_before, far_after)


@DOMAINS
def test_an_extended_echo_keeps_its_extent_as_pieces(domain):
    """A quay face (28 piles of 0.3 m, 0.3 m apart, 8 m across): one circle round it leaves
    its ends outside every zone; in 1 m pieces, every part of the face is inside one."""
    sonar = SonarParams(water_depth_m=2.5)
    wall = [(-4 + 0.3 * k, 12.0 + 0.1 * k, 0.3) for k in range(28)]
    ping = render_ping(sonar, np.zeros(2), 0.0, wall, np.random.default_rng(1))

    def uncovered(piece, merge_gap_m=0.0):
        seg = Segmenter(GEOM, SegmentationParams(domain=domain, extended_piece_m=piece, merge_gap_m=merge_gap_m))
        found = seg.segment_ping(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m, 2.5)[0]
        return found, [p for p in wall if not any(math.dist(p[:2], d.center_m) <= d.protection_semi_axes_m[1]
                                                   for d in found)]

    whole, left_out = uncovered(0.0)
    assert len(whole) <= 3 and left_out  # the paper's one circle: the face's ends lie outside its zone
    pieces, left_out = uncovered(1.0)
    assert len(pieces) >= 8 and not left_out
    assert all(d.semi_axes_m[0] <= 1.0 for d in pieces)  # each piece about the size asked
    xs = sorted(d.center_m[0] for d in pieces)
    assert xs[0] < -3.5 and xs[-1] > 3.0  # the face's whole extent
    merged, left_out = uncovered(0.0, merge_gap_m=0.3)
    assert len(merged) == 1 and not left_out  # its pieces merged: one circle enclosing them all


def test_alone_the_shadow_test_keeps_the_textured_seabed_out_and_the_pile_in():
    """A pile on a textured seabed: a bright patch of seabed has more seabed behind it, the pile
    its shadow."""
    sonar = SonarParams(water_depth_m=2.5, seabed_texture=0.6)
    rng = np.random.default_rng(4)
    pile = (2.0, 12.0, 0.5)
    counts = {}
    for k in range(10):
        ping = render_ping(sonar, np.array([0.0, 0.3 * k]), 0.0, [(pile[0], pile[1] + 0.3 * k, pile[2])], rng)
        for ratio in (0.0, 0.5):
            seg = Segmenter(GEOM, SegmentationParams(shadow_ratio_max=ratio))
            found = seg.segment_ping(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m, 3.5)[0]
            on_pile = sum(math.dist(d.center_m, (pile[0], pile[1])) < 1.0 for d in found)
            far = sum(math.hypot(*d.center_m) > 24 for d in found)
            kept, seabed = counts.get(ratio, (0, 0))
            counts[ratio] = (kept + (on_pile == 1), seabed + far)
    assert counts[0.5][0] == 10 and counts[0.0][0] == 10
    assert counts[0.0][1] >= 30 and counts[0.5][1] <= counts[0.0][1] / 4, counts


@pytest.mark.parametrize("sonar, params", [(SONAR, PAPER), (REALISTIC, SegmentationParams())],
                         ids=["paper", "realistic"])
@DOMAINS
def test_an_obstacle_cut_by_the_sectors_edge_is_marked_at_edge(sonar, params, domain):
    """A 0.5 m pile that reaches the 60-degree edge (its bearing and range, degrees and metres)
    is marked: the rest of it may be out of view. The realistic sonar's pile on the edge
    beam 3 m off comes out 2 degrees inside it (the median and the opening), and is marked."""
    def marks(bearing_deg, range_m):
        b = math.radians(bearing_deg)
        dets, _, _ = segment([(range_m * math.sin(b), range_m * math.cos(b), 0.5)], params=params, seed=3,
                             sonar=sonar, domain=domain)
        assert len(dets) == 1, (bearing_deg, range_m, dets)
        return dets[0].at_edge

    assert not any(marks(b, r) for b, r in [(0, 8), (45, 3), (-50, 6), (53, 10)])
    assert all(marks(b, r) for b, r in [(56, 6), (-60, 3), (-58.5, 12)])


def test_the_edge_tests_shortcut_is_the_pixel_by_pixel_test():
    """`at_edge` answers most blobs from their box's corners; on 3000 random blobs anywhere
    in the fan (and beyond its edges) it says what the test of every pixel says."""
    seg = Segmenter(GEOM, SegmentationParams())
    p = seg.params
    reach = (p.median_kernel_px // 2 + p.open_kernel_px // 2 + 1) * GEOM.resolution_m
    rng = np.random.default_rng(5)
    answers = []
    for _ in range(3000):
        b, r = rng.uniform(-1.05, 1.05), rng.uniform(0.5, 30.0)
        xy = np.array([r * math.sin(b), r * math.cos(b)]) + rng.normal(0, rng.uniform(0.05, 1.0),
                                                                       (int(rng.integers(5, 200)), 2))
        ranges = np.maximum(np.hypot(xy[:, 0], xy[:, 1]), reach)
        every_pixel = bool((np.abs(np.arctan2(xy[:, 0], xy[:, 1]))
                            >= GEOM.half_angle_rad - math.radians(p.beam_width_deg) - reach / ranges).any())
        assert seg.at_edge(xy) == every_pixel
        answers.append(every_pixel)
    assert 0.1 < np.mean(answers) < 0.5  # both answers are tried
