"""Frames of the paper, eq. (2)-(6), in the compass convention."""

import math

import numpy as np
import pytest

from sonarnav.services.shared import geometry as g


@pytest.mark.parametrize("psi", [0.0, 0.3, -1.2, math.pi / 2, 3.0])
def test_rotation_of_eq6_is_orthonormal_and_eq4_is_its_transpose(psi):
    r = g.rotation_paper(psi)
    rt = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])  # eq. (4) as printed
    np.testing.assert_allclose(r.T, rt)
    np.testing.assert_allclose(r @ rt, np.eye(2), atol=1e-15)
    assert np.linalg.det(r) == pytest.approx(1.0)


@pytest.mark.parametrize("heading_deg, world, vehicle", [
    (0.0, (0.0, 10.0), (0.0, 10.0)),  # north-bound: straight ahead
    (90.0, (10.0, 0.0), (0.0, 10.0)),  # east-bound: east is ahead
    (90.0, (0.0, -10.0), (10.0, 0.0)),  # east-bound: south is to starboard
    (-90.0, (0.0, 10.0), (10.0, 0.0)),  # west-bound: north is to starboard
    (180.0, (0.0, -5.0), (0.0, 5.0)),
])
def test_world_to_vehicle_eq3(heading_deg, world, vehicle):
    got = g.world_to_vehicle(np.array(world), np.zeros(2), math.radians(heading_deg))
    np.testing.assert_allclose(got, vehicle, atol=1e-12)


def test_eq5_inverts_eq3_with_an_offset_vehicle():
    rng = np.random.default_rng(3)
    pts = rng.uniform(-50, 50, (20, 2))
    pos = np.array([3.0, -7.5])
    for heading in rng.uniform(-math.pi, math.pi, 10):
        back = g.vehicle_to_world(g.world_to_vehicle(pts, pos, heading), pos, heading)
        np.testing.assert_allclose(back, pts, atol=1e-9)


def test_paper_matrix_with_negated_heading_is_our_vehicle_to_world():
    h = 0.7
    pv = np.array([1.0, 2.0])
    np.testing.assert_allclose(g.vehicle_to_world(pv, np.zeros(2), h), g.rotation_paper(-h) @ pv)


@pytest.mark.parametrize("heading_deg, bearing_deg, psi_deg", [
    (0, 30, 30),  # waypoint to starboard: positive, a starboard turn
    (30, 0, -30),
    (170, -170, 20),  # across the +-180 seam
    (-170, 170, -20),
])
def test_eq2_deviation(heading_deg, bearing_deg, psi_deg):
    psi = g.heading_deviation(math.radians(heading_deg), math.radians(bearing_deg))
    assert math.degrees(psi) == pytest.approx(psi_deg)


def test_bearing_is_compass():
    assert math.degrees(g.bearing((0, 0), (1, 1))) == pytest.approx(45)
    assert math.degrees(g.bearing((0, 0), (-1, 0))) == pytest.approx(-90)


def test_wrap_angle_range():
    for a in np.linspace(-20, 20, 101):
        w = g.wrap_angle(a)
        assert -math.pi <= w < math.pi
        assert math.cos(w) == pytest.approx(math.cos(a)) and math.sin(w) == pytest.approx(math.sin(a))
