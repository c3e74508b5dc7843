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
    t.proven = True  # seen off where it was born
    t.P[2:, 2:] = np.eye(2) * 0.15 ** 2  # 0.3 m/s at two sigmas: noise, not motion
    assert not t.is_moving(0.05)
    t.P[2:, 2:] = np.eye(2) * 0.09 ** 2  # at three and a third
    assert t.is_moving(0.05)
    t.proven = False  # never seen off where it was born: a velocity alone is no evidence
    assert not t.is_moving(0.05)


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
    for k in range(5, 100):  # the end, 0.9 m from the piece's centre, slides east at 0.2 m/s
        end = Measurement((2.9 + 0.02 * (k - 5), 9.0), (0.4, 0.4), (3.0, 3.0))
        vessel = Measurement((2.0, 7.0 - 0.05 * (k - 5)), (0.4, 0.4), (3.0, 3.0))
        tr.update([piece, end, vessel], 0.1 * k, always)
    wall, end, vessel = tr.tracks
    assert wall.extended and end.extended and not vessel.extended
    assert end.is_moving(0.05) and not tr.moving(end, 0.05)  # it seems to move, and is not taken for moving
    assert tr.moving(vessel, 0.05)


def test_a_vessel_whose_echo_merged_with_a_walls_once_is_taken_for_moving_once_it_sails_off():
    """Monte Carlo whole-space run 24: a crossing vessel's first echoes merged with the
    clutter beside it into one long enough to be cut into pieces; its track, a wall's piece
    for ever after, was never taken for moving, and the vessel ran the boat down. A track is a
    wall's piece while its recent detections are, or near where one last was."""
    tr = Tracker()
    clutter = Measurement((10.0, -8.5), (0.5, 0.5), (3.0, 3.0), extended=True)
    for k in range(40):
        y = -8.5 + 0.08 * k  # north at 0.8 m/s
        vessel = Measurement((11.0, y), (0.5, 0.5), (3.0, 3.0), extended=k in (3, 8))
        tr.update([clutter, vessel], 0.1 * k, always)
    wall, ship = tr.tracks
    assert wall.extended and not ship.extended
    assert tr.moving(ship, 0.1)


@pytest.mark.parametrize("seed", range(3))
def test_a_pile_cut_by_the_sectors_edge_is_not_taken_for_moving(seed):
    """Monte Carlo run 113's channel over Zenoh: a pile beside the boat, going out of the
    sector's side, was seen less and less of, its centre slid across the beam at 0.1 m/s,
    and its track, taken for moving, coasted out of view onto the boat. Its detections cut
    by the edge, of a track taken for static, measure its range only: the track learns no
    such velocity (without the edge's covariance, or for a track taken for a vessel, whose
    detections are taken whole, it does, once proven to move: a slide of half a metre is no
    such proof on its own)."""
    import math

    from sonarnav.services.tracking.core import sonar_covariance

    def track_of(edge: bool, static, proven: bool = True):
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
            track.proven |= proven
            moving |= tracker.moving(track, 0.05)
        return track, moving

    track, moving = track_of(edge=True, static=lambda t: True)
    assert not moving and np.hypot(*track.velocity) < 0.03 and np.hypot(*(track.position - [1.84, 1.54])) < 0.2
    assert (track.P < 1e6).all()  # within what perception/tracks carries
    assert track_of(edge=False, static=lambda t: True)[1]
    assert track_of(edge=True, static=lambda t: False)[1]
    assert track_of(edge=True, static=None)[1]
    assert not track_of(edge=False, static=None, proven=False)[1]


def _wandering_pose(rng, n: int, sigma_m: float, tau_s: float = 5.0, dt: float = 0.1) -> np.ndarray:
    """A pose estimate's error: a first-order Gauss-Markov wander of `sigma_m` per axis with
    a `tau_s` correlation time, as a filter smoothing a noisy GPS leaves it."""
    a = np.exp(-dt / tau_s)
    e = np.zeros((n, 2))
    e[0] = rng.normal(0, sigma_m, 2)
    for k in range(1, n):
        e[k] = a * e[k - 1] + rng.normal(0, sigma_m * np.sqrt(1 - a * a), 2)
    return e


@pytest.mark.parametrize("pose_sigma_m", [0.1, 0.2, 0.4])
def test_a_pile_seen_through_a_wandering_pose_estimate_is_not_taken_for_moving(pose_sigma_m):
    """Detections carried to the world by a pose estimate that wanders give a static pile a
    velocity of a decimetre a second; with the estimate's uncertainty told, the pile is not
    proven to move, and so not taken for moving (without it, 0.4 m of wander mostly is)."""
    untold = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        pose = _wandering_pose(rng, 300, pose_sigma_m)
        assert not _moving_ever(seed, pose, pose_sigma_m)
        untold += _moving_ever(seed, pose, 0.0)
    if pose_sigma_m >= 0.4:
        assert untold >= 5


def _moving_ever(seed: int, pose: np.ndarray, told_sigma_m: float) -> bool:
    """Whether a pile at (2, 12) seen for 30 s at 10 Hz through `pose`'s error is ever taken
    for moving, its tracker told the pose is `told_sigma_m` uncertain."""
    tr = Tracker()
    ever = False
    for k in range(300):
        z = np.array([2.0, 12.0]) + pose[k] + np.random.default_rng([seed, k]).normal(0, 0.1, 2)
        (t,) = tr.update([meas(*z)], 0.1 * k, always, pose_sigma_m=told_sigma_m)
        ever |= tr.moving(t, 0.05)
    return ever


@pytest.mark.parametrize("speed_m_s", [1.5, 0.5, 0.2])
def test_a_vessel_is_proven_to_move_as_soon_as_it_is_off_where_it_was_born(speed_m_s):
    """The proof costs a vessel the time to go the proof's 5.3 sigmas of a displacement (a
    pose estimate 0.2 m uncertain, detections 0.15 m, at birth and now): 1.9 m, 1.2 s at
    1.5 m/s; and then the velocity's own confidence (three sigmas of its speed), within three
    seconds more."""
    from sonarnav.services.tracking.core import CHI2_2DOF_PROOF

    within_s = np.sqrt(CHI2_2DOF_PROOF * 2 * (0.2 ** 2 + 0.15 ** 2)) / speed_m_s + 3.0
    rng = np.random.default_rng(3)
    pose = _wandering_pose(rng, 200, 0.2)
    tr = Tracker()
    first = None
    for k in range(200):
        t = 0.1 * k
        z = np.array([0.0, 25.0 - speed_m_s * t]) + pose[k] + rng.normal(0, 0.1, 2)
        (track,) = tr.update([meas(*z)], t, always, pose_sigma_m=0.2)
        if first is None and tr.moving(track, 0.05):
            first = t
    assert first is not None and first <= within_s
    assert np.hypot(*(track.velocity - [0.0, -speed_m_s])) < 0.1


def test_a_static_track_out_of_view_stays_put_and_comes_back_on_its_own_pile():
    """A row of piles 1.6 m apart along x. The first pile's track learnt a false velocity
    along the row, then went out of view for 12 s: held where it was, at rest, it takes its
    own pile's detections when it comes back into view, not the next pile's, which it
    would have drifted onto."""
    tr = Tracker()
    piles = [np.array([1.6 * i, 10.0]) for i in range(3)]
    for k in range(10):
        tr.update([meas(*p) for p in piles], 0.1 * k, always, static=lambda t: True)
    first = next(t for t in tr.tracks if np.hypot(*(t.position - piles[0])) < 0.2)
    first.x[2:] = [0.13, 0.0]  # 1.6 m in 12 s: onto the next pile
    for k in range(10, 130):  # out of view
        tr.update([], 0.1 * k, lambda xy: False, where=lambda t: t.seen_position, static=lambda t: True)
    assert np.hypot(*(first.position - piles[0])) < 0.05 and not first.velocity.any()
    assigned = tr.update([meas(*p) for p in piles], 13.0, always, static=lambda t: True)
    assert assigned[0] is first and not first.proven and len(tr.tracks) == 3


def test_a_track_record_keeps_its_proof_and_birth():
    tr = Tracker()
    for k in range(30):
        tr.update([meas(0.0, 10.0 + 0.2 * k)], 0.1 * k, always)
    (t,) = tr.tracks
    assert t.proven
    other = Tracker()
    restore_tracker(tracker_record(tr), other)
    (back,) = other.tracks
    assert back.proven and np.allclose(back.born_position, [0.0, 10.0]) and np.allclose(back.born_covariance,
                                                                                       t.born_covariance)


def test_a_track_born_cut_by_the_sectors_edge_is_born_again_at_its_first_whole_detection():
    """Imazu problem 3 without AIS: a vessel at 0.25 m/s, overtaken, came back into the sector
    at its side edge beside the boat; born of a cut detection, its birth was not measured
    across the beam, so no motion across it could ever prove the track to move, and out of
    view it was held where it was while the vessel ran down the boat waiting at its goal.
    Born again at its first whole detection, it is proven once it has gone 1.9 m from there."""
    from sonarnav.services.tracking.core import sonar_covariance

    tr = Tracker()
    bearing = 0.0
    cov = sonar_covariance(bearing, 3.0, 0.15, np.radians(1.0))
    cut = sonar_covariance(bearing, 3.0, 0.15, np.radians(1.0), at_edge=True)
    proven_at = None
    for k in range(120):
        t = 0.1 * k
        z = (0.25 * t, 3.0)  # across the beam, at 0.25 m/s
        (track,) = tr.update([Measurement(z, (0.5, 0.5), (2.5, 2.5), covariance=cov,
                                          edge_covariance=cut if k < 10 else None)], t, always, pose_sigma_m=0.2)
        if k == 9:
            assert track.born_cut and not track.proven
        if track.proven and proven_at is None:
            proven_at = t
    assert not track.born_cut and np.allclose(track.born_position, [0.25, 3.0])
    assert proven_at is not None and 1.0 + 6.0 <= proven_at <= 1.0 + 9.0  # 1.5-2 m after the first whole one


@pytest.mark.parametrize(("beside", "proven"), [("vessel", True), ("reporting", True), ("pile", False),
                                                ("far vessel", False)])
def test_a_track_born_beside_a_vessel_is_that_vessel_and_proven_at_birth(beside, proven):
    """Imazu problem 18 without AIS: three vessels met where their courses crossed, and the one
    that came out towards the boat was a new track; proven at birth beside a vessel's track,
    it is avoided where it is going from the first, not where it stood."""
    from sonarnav.services.tracking.core import Report

    tr = Tracker()
    (other,) = tr.update([meas(0.0, 20.0)], 0.0, always)
    if beside == "reporting":
        tr.tracks.clear()
        other = tr.report(Report(235000001, 0.0, (0.0, 20.0), (0.0, -0.5), 1.0, 0.1, 0.8, 2.5))
    other.proven = beside in ("vessel", "far vessel")
    where = (0.0, 26.0) if beside == "far vessel" else (0.7, 19.5)
    tracks = tr.update([meas(0.0, 20.0), meas(*where)], 0.1, always)
    (new,) = [t for t in tracks if t is not other]
    assert new.proven == proven
