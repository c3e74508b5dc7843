"""The world-frame tracker: association, constant-velocity estimates, ids, coasting."""


import numpy as np
import pytest

from sonarnav.services.tracking.core import Measurement, Tracker, TrackerParams, restore_tracker, tracker_record


def meas(x, y):
    return Measurement((x, y), (0.5, 0.5), (3.5, 3.5))


def always(_):
    return True


def test_static_obstacle_is_not_moving_and_keeps_its_id():
    rng = np.random.default_rng(0)
    tr = Tracker()
    ids = set()
    for k in range(100):  # 10 s at 10 Hz, 0.15 m detection noise
        (t,) = tr.update([meas(*(np.array([0.0, 10.0]) + rng.normal(0, 0.15, 2)))], 0.1 * k, always)
        ids.add(t.id)
    assert ids == {1}
    assert np.hypot(*t.velocity) < 0.05 and not t.is_moving(0.05)
    assert np.hypot(*(t.position - [0.0, 10.0])) < 0.1


def test_moving_obstacle_velocity_is_estimated_with_its_uncertainty():
    rng = np.random.default_rng(1)
    tr = Tracker()
    v = np.array([0.0, -0.11])  # paper-moving: head-on at 0.11 m/s
    for k in range(100):
        p = np.array([0.0, 16.0]) + v * 0.1 * k + rng.normal(0, 0.15, 2)
        (t,) = tr.update([meas(*p)], 0.1 * k, always)
    assert t.id == 1 and t.hits == 100
    assert np.hypot(*(t.velocity - v)) < 0.04
    assert t.is_moving(0.05)
    sigma = t.speed_sigma_m_s()
    assert 0.0 < sigma < 0.05


def test_two_obstacles_crossing_paths_keep_their_ids():
    tr = Tracker()
    for k in range(60):
        t = 0.1 * k
        a, b = (-3.0 + 0.5 * t, 10.0), (3.0 - 0.5 * t, 10.6)  # pass 0.6 m apart at t = 6 s
        ta, tb = tr.update([meas(*a), meas(*b)], t, always)
        if k == 0:
            ida, idb = ta.id, tb.id
    assert (ta.id, tb.id) == (ida, idb)
    assert ta.velocity[0] > 0.4 and tb.velocity[0] < -0.4


def test_tracks_coast_out_of_view_and_drop_when_missed_in_view():
    tr = Tracker(TrackerParams(coast_s=5.0, drop_misses=3))
    for k in range(10):
        tr.update([meas(0.0, 10.0)], 0.1 * k, always)
    for k in range(10, 40):  # out of the sector: kept, predicted
        tr.update([], 0.1 * k, lambda xy: False)
    assert len(tr.tracks) == 1
    tr.update([], 10.0, lambda xy: False)  # 9 s unseen: beyond coast_s
    assert tr.tracks == []
    for k in range(10):
        tr.update([meas(0.0, 10.0)], 20 + 0.1 * k, always)
    for k in range(3):
        tr.update([], 21 + 0.1 * k, always)  # in view and not seen: gone after 3
    assert tr.tracks == []


def test_far_detection_starts_a_new_track():
    tr = Tracker()
    for k in range(5):
        tr.update([meas(0.0, 10.0)], 0.1 * k, always)
    a, b = tr.update([meas(0.0, 10.05), meas(4.0, 10.0)], 0.5, always)
    assert a.id == 1 and b.id == 2 and b.hits == 1


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="measurement_noise_m"):
        TrackerParams(measurement_noise_m=0.0)


def test_tracks_survive_a_restart_through_their_record():
    from sonarnav.services.tracking.core import restore_tracker, tracker_record

    tr = Tracker()
    for k in range(20):
        tr.update([meas(0.0, 16.0 - 0.011 * k)], 0.1 * k, always)
    again = Tracker()
    restore_tracker(tracker_record(tr), again)
    (a,), (b,) = tr.tracks, again.tracks
    assert a.id == b.id and np.allclose(a.x, b.x) and np.allclose(a.P, b.P) and b.hits == 20
    assert again.next_id == tr.next_id
    (t,) = again.update([meas(0.0, 15.78)], 2.0, always)
    assert t.id == a.id  # the restarted tracker carries on with the same id
    with pytest.raises(ValueError, match="malformed"):
        restore_tracker({"next_id": 3, "tracks": [{"id": 1}]}, Tracker())


def test_vectorised_prediction_and_gating_are_the_per_pair_arithmetic():
    """predict_all and the closed-form gate give what `predict` and np.linalg give pair by pair."""
    import math

    from sonarnav.services.tracking.core import CHI2_2DOF_999, Measurement, Tracker, sonar_covariance

    rng = np.random.default_rng(4)
    tracker = Tracker()
    for k in range(6):  # tracks of different ages and covariances
        meas = [Measurement((float(x), float(y)), (0.4, 0.4), (2.5, 2.5),
                            covariance=sonar_covariance(rng.uniform(-1, 1), 10.0, 0.15, math.radians(1)))
                for x, y in rng.uniform(-10, 10, (8, 2))]
        tracker.update(meas, 0.1 * k, lambda xy: True)
    now = 0.75
    for (x, P), track in zip(tracker.predict_all(now), tracker.tracks):
        x1, P1 = tracker.predict(track, now)
        assert np.allclose(x, x1) and np.allclose(P, P1)
    meas = [Measurement((float(x), float(y)), (0.4, 0.4), (2.5, 2.5)) for x, y in rng.uniform(-10, 10, (12, 2))]
    R = [0.15 ** 2 * np.eye(2)] * len(meas)
    predicted = tracker.predict_all(now)
    expected = []
    for ti, (x, P) in enumerate(predicted):
        for mi, m in enumerate(meas):
            S = P[:2, :2] + R[mi]
            y = np.asarray(m.center_w) - x[:2]
            d2 = float(y @ np.linalg.inv(S) @ y)
            if d2 <= CHI2_2DOF_999 and float(np.hypot(*y)) <= tracker.params.max_gate_m:
                expected.append((d2 + math.log(np.linalg.det(S)), ti, mi))
    got = tracker._gated_pairs(np.array([x[:2] for x, _ in predicted]), np.array([P[:2, :2] for _, P in predicted]),
                               np.array([m.center_w for m in meas]), np.array(R))
    assert [(t, m) for _, t, m in got] == [(t, m) for _, t, m in expected] and len(got) > 0
    assert np.allclose([c for c, _, _ in got], [c for c, _, _ in expected])


def test_the_batched_kalman_update_is_the_matrix_form_bit_for_bit():
    """The matched tracks are updated in one batch; each gets what the textbook matrix form
    (H, S = H P H' + R, K = P H' S^-1) gives it, to the bit: the studies' numbers do not move."""
    import math

    from sonarnav.services.tracking.core import Measurement, Tracker, sonar_covariance

    rng = np.random.default_rng(7)
    piles = rng.uniform(-10, 10, (9, 2))
    H = np.zeros((2, 4))
    H[0, 0] = H[1, 1] = 1.0
    tracker, checked = Tracker(), 0
    for k in range(12):
        now = 0.1 * k + rng.uniform(0, 0.03)
        meas = [Measurement((float(x), float(y)), (0.4, 0.4), (2.5, 2.5),
                            covariance=sonar_covariance(rng.uniform(-1, 1), rng.uniform(2, 30), 0.15, math.radians(1))
                            if rng.random() < 0.7 else None)
                for x, y in piles + rng.normal(0, 0.1, piles.shape)]
        before = {t.id: xp for t, xp in zip(tracker.tracks, tracker.predict_all(now))}
        for m, track in zip(meas, tracker.update(meas, now, lambda xy: True)):
            if track.id not in before:
                continue
            (x, P), R = before[track.id], m.covariance if m.covariance is not None else 0.15 ** 2 * np.eye(2)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            assert track.x.tobytes() == (x + K @ (np.asarray(m.center_w) - H @ x)).tobytes()
            assert track.P.tobytes() == ((np.eye(4) - K @ H) @ P).tobytes()
            checked += 1
    assert checked >= 90


def test_a_track_is_persistent_after_m_of_the_last_n_pings_in_view_and_stays_so():
    tr = Tracker(TrackerParams(persist_hits=3, persist_of=5))
    tr.update([], 0.0, always)  # the first ping (see below)
    seen = [True, False, False, True, False, True, False, True]  # 3 of the last 5 first at the last ping
    states = []
    for k, hit in enumerate(seen, 1):
        tr.update([meas(0.0, 10.0)] if hit else [], 0.1 * k, always)
        states.append(tr.tracks[0].persistent)
    assert states == [False] * 7 + [True]
    for k in range(9, 12):  # missed since: still real (a pile does not vanish because a ping missed it)
        tr.update([], 0.1 * k, always)
    assert tr.tracks[0].persistent
    # a fish: seen once, gone, never avoided; out of view a miss does not count against it
    tr = Tracker(TrackerParams(persist_hits=2, persist_of=3))
    tr.update([], 0.0, always)
    tr.update([meas(5.0, 5.0)], 0.1, always)
    assert not tr.tracks[0].persistent
    tr.update([], 0.2, lambda xy: False)
    tr.update([meas(5.0, 5.0)], 0.3, always)
    assert tr.tracks[0].persistent and tr.tracks[0].recent == 0b11
    assert Tracker().update([meas(1.0, 1.0)], 0.0, always)[0].persistent  # 1 of 1: every detection is


def test_the_first_ping_has_nothing_to_persist_against_and_a_restored_tracker_has_had_one():
    """What the tracker's first ping sees is avoided at once (the piles a boat lies among at
    its berth); what comes into view later waits for its M of N; a planner restarted with
    its tracks does not take its next ping for a first."""
    tr = Tracker(TrackerParams(persist_hits=10, persist_of=15))
    first = tr.update([meas(0.0, 6.0), meas(3.0, 14.0)], 0.0, always)
    assert all(t.persistent for t in first)
    later = tr.update([meas(0.0, 6.0), meas(3.0, 14.0), meas(-4.0, 12.0)], 0.1, always)
    assert later[0] is first[0] and later[1] is first[1] and not later[2].persistent
    restored = Tracker(TrackerParams(persist_hits=10, persist_of=15))
    restore_tracker(tracker_record(tr), restored)
    assert not restored.update([meas(8.0, 8.0)], 0.2, always)[-1].persistent


def test_persistence_parameters_are_checked():
    for hits, of in ((0, 3), (4, 3), (3, 40)):
        with pytest.raises(ValueError, match="persistence"):
            TrackerParams(persist_hits=hits, persist_of=of)


def test_a_vessel_coasting_out_of_view_still_counts_as_moving():
    """Its velocity's uncertainty grows while unseen; whether it moves is judged on what was
    last measured: a vessel abeam, out of the sector, has not stopped."""
    rng = np.random.default_rng(2)
    tr = Tracker(TrackerParams(coast_s=60.0))
    v = np.array([0.0, 0.25])
    for k in range(100):
        tr.update([meas(*(np.array([3.0, 5.0]) + v * 0.1 * k + rng.normal(0, 0.15, 2)))], 0.1 * k, always)
    (t,) = tr.tracks
    assert t.is_moving(0.05)
    for k in range(100, 400):  # 30 s out of the sector
        tr.update([], 0.1 * k, lambda _: False)
    (t,) = tr.tracks
    assert t.speed_sigma_m_s() > t.speed_sigma_m_s(t.seen_velocity_P)  # it grew, unseen
    assert t.is_moving(0.05) and np.hypot(*(t.position - [3.0, 5.0 + 0.25 * 39.9])) < 1.0


def test_a_static_track_moving_by_two_sigmas_is_not_moving():
    tr = Tracker()
    (t,) = tr.update([meas(0.0, 10.0)], 0.0, always)
    t.x[2:] = [0.0, 0.3]
    t.P[2:, 2:] = np.eye(2) * 0.15 ** 2  # 0.3 m/s at two sigmas: noise, not motion
    assert not t.is_moving(0.05)
    t.P[2:, 2:] = np.eye(2) * 0.09 ** 2  # at three and a third
    assert t.is_moving(0.05)


def test_a_track_is_missed_where_it_is_avoided_not_where_its_velocity_carries_it():
    """A wall's end with a sliding piece's false velocity: avoided where last seen (out of
    view), it is not dropped when its coasting estimate drifts into view with nothing there."""
    tr = Tracker(TrackerParams(drop_misses=3))
    for k in range(20):  # the piece slides west at 0.2 m/s
        tr.update([meas(-9.0 - 0.02 * k, 11.0)], 0.1 * k, always)
    (t,) = tr.tracks
    seen = t.seen_position.copy()

    def in_view(xy):  # the view covers everything west of x = -10 m, not the end itself
        return xy[0] < -10.0

    for k in range(20, 120):
        tr.update([], 0.1 * k, in_view, where=lambda track: track.seen_position)
    assert tr.tracks and tr.tracks[0].id == t.id and tr.tracks[0].misses == 0
    assert tr.tracks[0].position[0] < -10.5 and np.allclose(tr.tracks[0].seen_position, seen)
    for k in range(120, 220):  # as before: missed where its velocity put it
        tr.update([], 0.1 * k, in_view)
    assert not tr.tracks


def test_a_detection_touching_a_walls_piece_is_a_piece_of_that_wall():
    """A quay's end seen in few beams comes out too short to be cut into pieces: touching the
    quay's pieces, its sliding centroid is never taken for a vessel under way; a vessel 1 m
    off the quay still is one."""
    tr = Tracker()
    piece = Measurement((2.0, 9.0), (0.5, 0.5), (3.0, 3.0), extended=True)
    for k in range(5):
        tr.update([piece], 0.1 * k, always)
    for k in range(5, 60):  # the end, 0.9 m from the piece's centre, slides east at 0.2 m/s
        end = Measurement((2.9 + 0.02 * (k - 5), 9.0), (0.4, 0.4), (3.0, 3.0))
        vessel = Measurement((2.0, 7.0 - 0.05 * (k - 5)), (0.4, 0.4), (3.0, 3.0))
        tr.update([piece, end, vessel], 0.1 * k, always)
    wall, end, vessel = tr.tracks
    assert wall.extended and end.extended and not vessel.extended
    assert end.is_moving(0.05) and not tr.moving(end, 0.05)  # it seems to move, and is not taken for moving
    assert tr.moving(vessel, 0.05)


@pytest.mark.parametrize("seed", range(3))
def test_a_pile_cut_by_the_sectors_edge_is_not_taken_for_moving(seed):
    """Monte Carlo run 113's channel over Zenoh: a pile beside the boat, going out of the
    sector's side, was seen less and less of, its centre slid across the beam at 0.1 m/s,
    and its track, taken for moving, coasted out of view onto the boat. Its detections cut
    by the edge, of a track taken for static, measure its range only: the track learns no
    such velocity (without the edge's covariance, or for a track taken for a vessel, whose
    detections are taken whole, it does)."""
    import math

    from sonarnav.services.tracking.core import sonar_covariance

    def track_of(edge: bool, static):
        rng = np.random.default_rng(seed)
        tracker = Tracker()
        bearing, range_m = math.radians(50), 2.4
        pile = range_m * np.array([math.sin(bearing), math.cos(bearing)])
        across = np.array([math.cos(bearing), -math.sin(bearing)])
        moving = False
        for k in range(60):
            t = 0.1 * k
            cut = t > 1.0  # seen whole for a second, then cut by the edge: the centre slides
            z = pile + 0.1 * max(0.0, t - 1.0) * across + rng.normal(0, 0.03, 2)
            cov = sonar_covariance(bearing, range_m, 0.15, math.radians(1))
            at_edge = sonar_covariance(bearing, range_m, 0.15, math.radians(1), at_edge=True) if edge and cut else None
            (track,) = tracker.update([Measurement(tuple(z), (0.4, 0.4), (2.9, 2.9), covariance=cov,
                                                   edge_covariance=at_edge)], t, lambda xy: True, static=static)
            moving |= tracker.moving(track, 0.05)
        return track, moving

    track, moving = track_of(edge=True, static=lambda t: True)
    assert not moving and np.hypot(*track.velocity) < 0.03 and np.hypot(*(track.position - [1.84, 1.54])) < 0.2
    assert (track.P < 1e6).all()  # within what perception/tracks carries
    assert track_of(edge=False, static=lambda t: True)[1]
    assert track_of(edge=True, static=lambda t: False)[1]
    assert track_of(edge=True, static=None)[1]
