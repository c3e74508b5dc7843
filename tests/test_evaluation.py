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


# The road test's scoring of an encounter (EncounterLog): a vessel met head-on, given way to
# or stood on for, the vehicle's turns while the range closes and the vessel is where its
# rule puts it.

class _Vessel:
    def __init__(self, x, y, vx, vy, radius=0.8):
        self.x_m, self.y_m, self.vx_m_s, self.vy_m_s, self.radius_m = x, y, vx, vy, radius


def _encounter(start_xy, velocity, headings_deg, speed=0.8, dt=0.5):
    """The vehicle from the origin north at `speed` (or a speed for each step), its heading at
    each step from `headings_deg`; the vessel from `start_xy` at `velocity`."""
    from sonarnav.services.shared.evaluation import EncounterLog
    log, x, y = EncounterLog(0.5), 0.0, 0.0
    speeds = speed if isinstance(speed, list) else [speed] * len(headings_deg)
    for k, (h, speed) in enumerate(zip(headings_deg, speeds)):
        t = k * dt
        o = _Vessel(start_xy[0] + velocity[0] * t, start_xy[1] + velocity[1] * t, *velocity)
        log.update(t, x, y, math.radians(h), speed, [o])
        x, y = x + speed * dt * math.sin(math.radians(h)), y + speed * dt * math.cos(math.radians(h))
    (row,) = log.summary()
    return row


@pytest.mark.parametrize("start, velocity, turn_deg, situation, penalised", [
    ((0.5, 30.0), (0.0, -1.0), 40.0, "head_on", False),  # to starboard for a head-on vessel
    ((0.5, 30.0), (0.0, -1.0), -40.0, "head_on", True),  # to port: rule 14
    ((20.0, 20.0), (-0.8, 0.0), 40.0, "crossing_give_way", False),
    ((20.0, 20.0), (-0.8, 0.0), -40.0, "crossing_give_way", True),  # across its bow: rule 15
    ((-20.0, 20.0), (0.8, 0.0), 0.0, "crossing_stand_on", False),  # course kept
    ((-20.0, 20.0), (0.8, 0.0), -40.0, "crossing_stand_on", True),  # rule 17(c)
    ((-20.0, 20.0), (0.8, 0.0), -12.0, "crossing_stand_on", False),  # within the weave of a plan
])
def test_an_encounter_is_penalised_for_a_turn_to_port_the_rules_forbid(start, velocity, turn_deg, situation,
                                                                        penalised):
    headings = [0.0] * 10 + [turn_deg] * 30  # the turn 5 s in, while the range still closes
    row = _encounter(start, velocity, headings)
    assert row["situation"] == situation
    assert bool(row["penalties"]) == penalised, row
    if turn_deg < 0:
        assert row["turned_to_port_deg"] == pytest.approx(-turn_deg)
    if abs(turn_deg) >= 30.0:
        assert row["action_range_m"] is not None and row["action_range_m"] < math.hypot(*start)


def test_turning_back_to_the_goal_once_a_vessel_has_crossed_is_no_penalty():
    """Given way to astern: once it is on our port side, the vehicle turning back to port for
    its goal is not a turn across its bow."""
    row = _encounter((12.0, 12.0), (-0.8, 0.0), [0.0] * 4 + [40.0] * 24 + [-30.0] * 20)
    assert row["situation"] == "crossing_give_way" and row["penalties"] == [], row


@pytest.mark.parametrize("headings, crossed", [
    ([0.0] * 4 + [40.0] * 24 + [-30.0] * 20, False),  # astern of it
    ([0.0] * 4 + [-40.0] * 40, True),  # to port, across its bow
])
def test_crossing_a_vessels_course_ahead_of_it_is_recorded_with_its_range(headings, crossed):
    row = _encounter((12.0, 12.0), (-0.8, 0.0), headings)
    assert (row["crossed_bow_m"] is not None) == crossed, row
    if crossed:
        assert 0.0 < row["crossed_bow_m"] < math.hypot(12.0, 12.0)


def test_the_way_taken_off_is_an_action_but_starting_from_rest_is_not():
    stopped = _encounter((-20.0, 20.0), (0.8, 0.0), [0.0] * 40, speed=[0.8] * 10 + [0.0] * 30)
    assert stopped["situation"] == "crossing_stand_on" and stopped["took_way_off"]
    assert 10.0 < stopped["action_range_m"] < math.hypot(20.0, 20.0) and stopped["penalties"] == []
    at_rest = _encounter((-16.0, 12.0), (0.8, -0.6), [0.0] * 30, speed=0.0)  # it comes at the resting vehicle
    assert at_rest["situation"] == "crossing_stand_on"
    assert not at_rest["took_way_off"] and at_rest["action_range_m"] is None


@pytest.mark.parametrize(("track_xy", "moving", "static", "ghost_m"), [
    ((0.0, 10.2), True, 1, 0.0),  # on the pile, taken for moving: a pile taken for a vessel
    ((0.0, 13.0), True, 1, 2.5),  # 2.5 m beyond the pile's edge, nearest it
    ((5.0, 20.0), True, 0, 0.0),  # on the vessel
    ((5.0, 23.0), True, 0, 2.0),  # 2 m off the vessel's edge, nearest it
    ((20.0, 10.0), True, 1, 4.5),  # off the quay's face, 4.5 m
    ((0.0, 10.2), False, 0, 0.0),  # on the pile, taken for static: nothing to say
])
def test_the_track_audit_names_static_objects_taken_for_moving_and_ghosts(track_xy, moving, static, ghost_m):
    from sonarnav.schemas import messages as m
    from sonarnav.services.shared.evaluation import TrackAudit

    def track(id_, x, y, moving):
        return m.Track(id=id_, x_m=x, y_m=y, vx_m_s=0.0, vy_m_s=0.0, covariance=np.eye(4), semi_axes_m=(0.5, 0.5),
                       protection_semi_axes_m=(2.0, 2.0), hits=5, last_seen_s=0.0, moving=moving)

    audit = TrackAudit()
    audit.on_tracks(m.Tracks(stamp_s=0.5, ping_number=1, tracks=[track(1, 9.0, 9.0, True)]))  # no truth yet: nothing to say
    audit.on_truth(m.Truth(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, surge_m_s=0.0, yaw_rate_rad_s=0.0,
                           vehicle_radius_m=0.5,
                           obstacles=[m.TruthObstacle(x_m=0.0, y_m=10.0, radius_m=0.5),
                                      m.TruthObstacle(x_m=5.0, y_m=20.0, radius_m=1.0, vy_m_s=-0.5)],
                           walls=[m.TruthWall(points_m=np.array([[25.0, 0.0], [25.0, 30.0]]), thickness_m=1.0)]))
    audit.on_tracks(m.Tracks(stamp_s=1.0, ping_number=2, tracks=[track(7, *track_xy, moving)]))
    s = audit.summary()
    assert s["static_taken_for_moving"] == static and s["moving_tracks"] == int(moving)
    assert s["ghost_max_m"] == pytest.approx(ghost_m, abs=1e-3)
