"""Eq. (10)-(12): the inoffensive distance."""

import math

import numpy as np
import pytest

from sonarnav.services.shared.evaluation import collided, inoffensive_distance, inoffensive_distance_eq12


def test_clearance_between_discs():
    assert inoffensive_distance((0, 0), 0.5, (0, 10), 0.5) == pytest.approx(9.0)
    assert collided(inoffensive_distance((0, 9.2), 0.5, (0, 10), 0.5))


@pytest.mark.parametrize("r_pro, c", [(3.5, 1.3), (1.5, 1.3), (3.5, 0.5)])
def test_eq12_predicts_the_chord_between_waypoints_on_the_protection_circle(r_pro, c):
    # Two waypoints C apart on the protection circle (angle 2 theta, eq. 10); the vehicle's
    # centre runs the chord between them. Its closest approach is what eq. 12 predicts.
    theta = c / (2 * r_pro)
    a, b = np.array([r_pro * math.sin(-theta), r_pro * math.cos(theta)]), np.array(
        [r_pro * math.sin(theta), r_pro * math.cos(theta)])
    chord = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
    closest = min(inoffensive_distance(p, 0.5, (0, 0), 0.5) for p in chord)
    assert closest == pytest.approx(inoffensive_distance_eq12(r_pro, c, 0.5, 0.5), abs=2e-3)


def test_eq12_outside_branch():
    assert inoffensive_distance_eq12(3.5, 1.3, 0.5, 0.5, x_m=5.0) == pytest.approx(4.0)
