"""Obstacles tracked across pings in the world frame: nearest-neighbour association gated
by the Mahalanobis distance, and a constant-velocity Kalman filter per track.

The paper re-plans on snapshots: a moving obstacle is wherever the last ping saw it. A
track knows where it is going (velocity and its covariance), keeps a stable id (so the
planner can remember which side it chose to pass it on), and coasts while the obstacle is
outside the sonar's sector. Vessels that report themselves (AIS) feed their tracks too,
with position and velocity (`Tracker.report`): those are known before the sonar sees them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

CHI2_2DOF_999 = 13.82  # the gate: a detection this unlikely under a track's prediction is not its
# a detection this far off where its track was born (a chance of one in a million for an object
# that stands still) proves it moves: the test is made on every ping of a track's life, and a
# pose estimate's wander is slow, so a looser odds would be met by some pile every few runs
CHI2_2DOF_PROOF = 27.63
WALL_TOUCH_M = 0.1  # obstacles this near each other are one (a detection's fit is good to about this)
# a track is a wall's piece while WALL_HITS of its last WALL_OF detections were (pieces of an
# extended echo, or touching one): a wall's pieces are so on every ping, a vessel's echo merged
# once with the clutter beside it is not (for ever after, a crossing vessel was taken for a
# piece of a wall and never for moving, and ran the boat down)
WALL_OF = 8
WALL_HITS = 2
# and while it is within this of where it last was one: a quay's end, seen in few beams, slides
# about its place as the view changes (an echo is cut into pieces once twice the segmentation's
# 1 m piece, so an uncut end slides up to about that), a vessel sails off
WALL_NEAR_M = 2.0
UNMEASURED_M = 100.0  # the standard deviation of what a detection does not measure
# a lost sonar track beside where a reporting vessel was when last seen is its twin if it goes
# the vessel's way, its velocity off the report's by at most this share of the vessel's speed
TWIN_SPEED_SHARE = 0.5
SONAR_FRESH_S = 2.0  # a track the sonar saw this recently is where the sonar put it, within its noise


@dataclass(frozen=True)
class TrackerParams:
    measurement_noise_m: float = 0.15  # standard deviation of a detection's centre
    acceleration_noise_m_s2: float = 0.05  # white acceleration the constant-velocity model allows
    initial_speed_sigma_m_s: float = 0.5  # a new track's velocity is this uncertain
    max_gate_m: float = 2.0  # never associate farther than this, whatever the covariance
    confirm_hits: int = 3  # a track is confirmed after this many associations
    drop_misses: int = 5  # dropped after this many pings in view without a detection
    coast_s: float = 60.0  # kept this long outside the view (the planner's obstacle memory)
    # persistence: a track is real (to be avoided) once seen in `persist_hits` of the last
    # `persist_of` pings that had it in view, and stays so; 1 of 1: every detection is
    persist_hits: int = 1
    persist_of: int = 1

    def __post_init__(self):
        for name in ("measurement_noise_m", "acceleration_noise_m_s2", "initial_speed_sigma_m_s", "max_gate_m",
                     "coast_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)}")
        if self.confirm_hits < 1 or self.drop_misses < 1:
            raise ValueError("confirm_hits and drop_misses must be at least 1")
        if not 1 <= self.persist_hits <= self.persist_of <= 32:
            raise ValueError(f"persistence must be M of N with 1 <= M <= N <= 32, not {self.persist_hits} of "
                             f"{self.persist_of}")


@dataclass(frozen=True)
class Measurement:
    """One detection carried to the world frame."""

    center_w: tuple[float, float]
    semi_axes_m: tuple[float, float]
    protection_semi_axes_m: tuple[float, float]
    orientation_w_rad: float = 0.0
    covariance: np.ndarray | None = None  # 2x2 world frame; None: measurement_noise_m both ways
    extended: bool = False  # a piece of an extended echo (a wall)
    # cut by the sector's side edge: its covariance then, for a track taken for static (its
    # range only, `sonar_covariance(..., at_edge=True)`); None: not at the edge
    edge_covariance: np.ndarray | None = None


@dataclass(frozen=True)
class Report:
    """A vessel's own report of where it is and how it moves (an AIS position report),
    carried to the world frame."""

    key: int  # the vessel's identity (its MMSI)
    stamp_s: float
    position_w: tuple[float, float]
    velocity_w: tuple[float, float]
    position_sigma_m: float  # per axis
    velocity_sigma_m_s: float
    radius_m: float  # half its length (or a default when it has not said)
    protection_m: float


def sonar_covariance(bearing_w_rad: float, range_m: float, range_sigma_m: float,
                     beam_width_rad: float, at_edge: bool = False) -> np.ndarray:
    """A sonar detection's uncertainty: `range_sigma_m` along the beam, the beam's width
    across it (the bearing is known to a beam), in the world frame. `at_edge`: the detection
    reaches the sector's side edge, and the rest of the obstacle may be beyond it: across the
    beam where its centre lies is not measured, only its range is (a radian's worth of
    bearing still let a static pile's track, cut by the edge for 5 s, learn 0.05 m/s from the
    sliding centre)."""
    across = UNMEASURED_M if at_edge else max(range_sigma_m, range_m * beam_width_rad)
    u = np.array([math.sin(bearing_w_rad), math.cos(bearing_w_rad)])  # along the beam
    v = np.array([u[1], -u[0]])
    return range_sigma_m ** 2 * np.outer(u, u) + across ** 2 * np.outer(v, v)


@dataclass
class Track:
    id: int
    x: np.ndarray  # (x, y, vx, vy), world frame
    P: np.ndarray  # 4x4 covariance
    stamp_s: float  # time of x
    semi_axes_m: tuple[float, float]
    protection_semi_axes_m: tuple[float, float]
    orientation_w_rad: float
    last_seen_s: float
    seen_position: np.ndarray  # where it was last detected
    hits: int = 1
    misses: int = 0
    recent: int = 1  # the last pings that had it in view, newest in bit 0: 1 seen, 0 missed
    persistent: bool = False  # seen often enough to be real (TrackerParams.persist_hits), and since
    # the velocity's covariance when last seen: whether it moves is judged on what was measured;
    # coasting out of view its uncertainty grows, but a vessel abeam has not stopped
    seen_velocity_P: np.ndarray | None = None
    # fed by a piece of an extended echo (a wall, a quay): as the view of a wall changes, its
    # pieces slide along it, and their tracks seem to move where nothing does (the aperture
    # problem); such a track is never taken for a moving one. Judged on its recent detections
    # (`walled`, a bit each, the newest lowest: WALL_OF, WALL_HITS) and where it last was one
    extended: bool = False
    walled: int = 0
    walled_at: np.ndarray | None = None
    mmsi: int = 0  # fed by this vessel's AIS reports too; 0: by the sonar alone
    sonar_seen_s: float = -math.inf  # its latest detection by the sonar
    # Where it was first detected, and that detection's uncertainty with the pose estimate's:
    # a track is taken for moving only once a detection is farther from there than a static
    # object could seem to be (`proven`). A velocity differentiated from detections carried
    # to the world by a pose estimate that wanders a few decimetres is not evidence on its own.
    born_position: np.ndarray | None = None
    born_covariance: np.ndarray | None = None
    proven: bool = False  # seen to move off where it was born; it stays so
    born_cut: bool = False  # born of a detection cut by the sector's edge: its birth is not measured across

    @property
    def position(self) -> np.ndarray:
        return self.x[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.x[2:]

    def speed_sigma_m_s(self, cov: np.ndarray | None = None) -> float:
        """Standard deviation of the speed along the estimated velocity (or the larger one);
        of the present covariance, or of `cov` (2 x 2)."""
        v = self.velocity
        cov = self.P[2:, 2:] if cov is None else cov
        n = float(np.hypot(*v))
        if n < 1e-9:
            return float(math.sqrt(max(np.linalg.eigvalsh(cov))))
        u = v / n
        return float(math.sqrt(max(u @ cov @ u, 0.0)))

    def is_moving(self, min_speed_m_s: float) -> bool:
        """Confidently moving: faster than `min_speed_m_s` and than three times its uncertainty
        (at twice, one static track in twenty seemed to move on any ping: a berth's pile, seen
        a few times at the sector's edge while the GPS filter settled, was carried off by its
        false velocity and the boat leaving the berth grazed it). The uncertainty is the one the
        track had when last seen (while it coasts out of view, a vessel overtaken and abeam of
        us stopped counting as moving after 20 s, was put back where last seen, and ran into
        the boat that turned for its goal). A vessel's own report of its velocity is measured,
        not differentiated from a sliding centroid: twice its uncertainty is enough, as for
        being under way (at three, an AIS vessel at 0.13 m/s, 0.05 m/s sigma, stood still
        where last reported and ran down a boat waiting beside the goal it was passing over)."""
        if not (self.mmsi or self.proven):
            return False
        speed = float(np.hypot(*self.velocity))
        sigmas = 2.0 if self.mmsi else 3.0
        return speed > min_speed_m_s and speed > sigmas * self.speed_sigma_m_s(self.seen_velocity_P)

    def displaced(self, center_w: np.ndarray, covariance: np.ndarray) -> bool:
        """Whether a detection at `center_w` (its uncertainty with the pose's: `covariance`)
        is off where this track was born by more than their uncertainties allow
        (CHI2_2DOF_PROOF)."""
        if self.born_position is None:
            return False
        d = np.asarray(center_w, float) - self.born_position
        return _mahalanobis2(d, self.born_covariance + covariance) > CHI2_2DOF_PROOF


def _mahalanobis2(d: np.ndarray, S: np.ndarray) -> float:
    """The squared Mahalanobis length of `d` under covariance `S`."""
    return float(d @ np.linalg.solve(S, d))


def _proof_covariance(R: np.ndarray, cut: np.ndarray | None, pose_var: np.ndarray) -> np.ndarray:
    """What a detection says of where its object is, for the proof of motion: its covariance
    (or, cut by the sector's edge, the edge's, which does not measure across the beam), with
    the pose estimate's."""
    return (R if cut is None else cut) + pose_var


def _greedy(pairs) -> list[tuple[int, int]]:
    """(track, measurement) matches from gated (cost, track, measurement) pairs, the most
    likely first: a greedy assignment, enough for a few obstacles."""
    used_tracks, used_measurements, matches = set(), set(), []
    for _, ti, mi in sorted(pairs):
        if ti in used_tracks or mi in used_measurements:
            continue
        used_tracks.add(ti)
        used_measurements.add(mi)
        matches.append((ti, mi))
    return matches


@dataclass
class Tracker:
    params: TrackerParams = field(default_factory=TrackerParams)
    tracks: list[Track] = field(default_factory=list)
    next_id: int = 1
    pings: int = 0  # updates so far (a restored tracker counts as having had one)

    def predict(self, track: Track, t: float) -> tuple[np.ndarray, np.ndarray]:
        dt = max(0.0, t - track.stamp_s)
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.params.acceleration_noise_m_s2 ** 2
        Q = q * np.array([[dt ** 4 / 4, 0, dt ** 3 / 2, 0], [0, dt ** 4 / 4, 0, dt ** 3 / 2],
                          [dt ** 3 / 2, 0, dt ** 2, 0], [0, dt ** 3 / 2, 0, dt ** 2]])
        return F @ track.x, F @ track.P @ F.T + Q

    def predict_all(self, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """`predict` of every track at once (the same arithmetic, vectorised)."""
        return list(zip(*self._predicted(t)))

    def _predicted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """`predict_all` as two stacks: states (T, 4) and covariances (T, 4, 4)."""
        if not self.tracks:
            return np.zeros((0, 4)), np.zeros((0, 4, 4))
        dt = np.maximum(0.0, t - np.array([tr.stamp_s for tr in self.tracks]))
        X = np.array([tr.x for tr in self.tracks])
        P = np.array([tr.P for tr in self.tracks])
        F = np.repeat(np.eye(4)[None], len(dt), axis=0)
        F[:, 0, 2] = F[:, 1, 3] = dt
        q = self.params.acceleration_noise_m_s2 ** 2
        Q = np.zeros((len(dt), 4, 4))
        Q[:, 0, 0] = Q[:, 1, 1] = dt ** 4 / 4
        Q[:, 0, 2] = Q[:, 2, 0] = Q[:, 1, 3] = Q[:, 3, 1] = dt ** 3 / 2
        Q[:, 2, 2] = Q[:, 3, 3] = dt ** 2
        Xp = np.einsum("tij,tj->ti", F, X)
        Pp = F @ P @ F.transpose(0, 2, 1) + q * Q
        return Xp, Pp

    def _gated_pairs(self, X: np.ndarray, P: np.ndarray, Z: np.ndarray,
                     R: np.ndarray) -> list[tuple[float, int, int]]:
        """(cost, track, measurement) of every pair inside the gate, the cost the negative
        log-likelihood d2 + log det S, with S = P_pos + R inverted in closed form (2 x 2).
        X (T, 2) and P (T, 2, 2): the tracks' predicted positions and their covariances;
        Z (M, 2) and R (M, 2, 2): the measurements' centres and theirs."""
        if not len(X) or not len(Z):
            return []
        S = P[:, None] + R[None]  # (T, M, 2, 2)
        y = Z[None, :, :] - X[:, None, :]
        a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
        det = a * d - b * c
        d2 = (d * y[..., 0] ** 2 - (b + c) * y[..., 0] * y[..., 1] + a * y[..., 1] ** 2) / det
        inside = (d2 <= CHI2_2DOF_999) & (np.hypot(y[..., 0], y[..., 1]) <= self.params.max_gate_m)
        # the negative log-likelihood: an uncertain new track does not steal a detection from
        # an established one just because its gate is wide
        cost = d2 + np.log(det)
        ti, mi = np.nonzero(inside)
        return list(zip(cost[ti, mi].tolist(), ti.tolist(), mi.tolist()))

    def update(self, measurements: list[Measurement], now: float, in_view: Callable[[np.ndarray], bool],
               where: Callable[[Track], np.ndarray] | None = None,
               static: Callable[[Track], bool] | None = None, pose_sigma_m: float = 0.0) -> list[Track | None]:
        """One ping's detections. Returns, for each measurement, the track it now belongs to
        (a new one when nothing matched). `in_view(world_xy)` says whether the sonar could
        have seen a point this ping: tracks there that got nothing count a miss. `where(track)`:
        where a track not seen this ping is taken to be (default: where its velocity has
        carried it); a track is missed where it is avoided, not elsewhere (a wall's end,
        avoided where last seen, was dropped when its coasting estimate, carried off along
        the wall by the false velocity of a sliding piece, came into view with nothing there,
        and the boat turned into the end it could no longer see). `static(track)`: whether a
        track is taken for standing still, so that a detection of it cut by the sector's
        edge updates its range only (a vessel's is taken whole: it is passing there, and
        its track is kept on what is seen of it); None: no track is. `pose_sigma_m`: the
        uncertainty, per axis, of the pose that carried the detections to the world."""
        p = self.params
        self.pings += 1
        r2 = p.measurement_noise_m ** 2
        pose_var = pose_sigma_m ** 2 * np.eye(2)
        R = np.array([m.covariance if m.covariance is not None else r2 * np.eye(2) for m in measurements],
                     float).reshape(-1, 2, 2)
        Z = np.array([m.center_w for m in measurements], float).reshape(-1, 2)
        Xp, Pp = self._predicted(now)
        pairs = self._gated_pairs(Xp[:, :2], Pp[:, :2, :2], Z, R)
        assigned: list[Track | None] = [None] * len(measurements)
        matches = _greedy(pairs)
        used_tracks = {ti for ti, _ in matches}
        if static is not None:  # a static track's detection cut by the edge: its range only
            for ti, mi in matches:
                if measurements[mi].edge_covariance is not None and static(self.tracks[ti]):
                    R[mi] = measurements[mi].edge_covariance
        if matches:
            # the Kalman update of every match at once. H picks the position, so H P H', P H'
            # and K H are slices of P and K, and each product is the one BLAS call per match
            # that the matrix form made (the same bits: tests/test_tracking.py)
            ti, mi = np.array(matches).T
            P = Pp[ti]
            K = P[:, :, :2] @ np.linalg.inv(P[:, :2, :2] + R[mi])
            X = Xp[ti] + (K @ (Z[mi] - Xp[ti, :2])[:, :, None])[:, :, 0]
            I_KH = np.repeat(np.eye(4)[None], len(matches), axis=0)
            I_KH[:, :, :2] -= K
            P = I_KH @ P
            seen_velocity_P = P[:, 2:, 2:].copy()
        for k, (ti, mi) in enumerate(matches):
            track, meas = self.tracks[ti], measurements[mi]
            track.x, track.P = X[k], P[k]
            track.stamp_s = now
            track.semi_axes_m, track.protection_semi_axes_m = meas.semi_axes_m, meas.protection_semi_axes_m
            track.orientation_w_rad = meas.orientation_w_rad
            track.last_seen_s = track.sonar_seen_s = now
            track.seen_position = Z[mi]
            track.hits += 1
            track.misses = 0
            track.seen_velocity_P = seen_velocity_P[k]
            self._wall_piece(track, meas.extended)
            self._prove(track, Z[mi], R[mi], meas.edge_covariance, pose_var)
            self._remember(track, True)
            assigned[mi] = track
        self.tracks = self._unseen(used_tracks, Xp, Pp, now, in_view, where, static)
        for mi, meas in enumerate(measurements):
            if assigned[mi] is None:
                assigned[mi] = self._start(meas, R[mi], now, pose_var)
        self._join_walls([t for t in assigned if t is not None])
        self._drop_lost_twins(now)
        return assigned

    def _unseen(self, used: set[int], Xp: np.ndarray, Pp: np.ndarray, now: float,
                in_view: Callable[[np.ndarray], bool], where: Callable[[Track], np.ndarray] | None,
                static: Callable[[Track], bool] | None) -> list[Track]:
        """The tracks kept after a ping: those it did not see carried to `now` (held, if
        static and out of view; else on their velocity), a miss counted where they are
        avoided, and those missed too often or unseen too long dropped."""
        p = self.params
        kept = []
        for ti, track in enumerate(self.tracks):
            if ti not in used:
                if static is not None and static(track) and not in_view(track.x[:2] if where is None else where(track)):
                    # out of view and standing still: it stays where it was, its motion unknown
                    # (carried on by a velocity it never proved, a pile's track came back into
                    # view on the next pile of the row, took its detections, and seemed to move)
                    self._hold(track, now)
                else:
                    track.x, track.P, track.stamp_s = Xp[ti], Pp[ti], now
                    if in_view(track.x[:2] if where is None else where(track)):
                        track.misses += 1
                        self._remember(track, False)
                # a vessel that reports itself is not dropped for being missed (it may be
                # outside the sonar's range while its reports put it inside)
                if (track.misses >= p.drop_misses and not track.mmsi) or now - track.last_seen_s > p.coast_s:
                    continue
            kept.append(track)
        return kept

    def _start(self, meas: Measurement, R: np.ndarray, now: float, pose_var: np.ndarray) -> Track:
        """A new track for a detection nothing matched, at rest, its position as measured."""
        v2 = self.params.initial_speed_sigma_m_s ** 2
        P0 = np.diag([0.0, 0.0, v2, v2])
        P0[:2, :2] = R
        track = Track(self.next_id, np.array([*meas.center_w, 0.0, 0.0]), P0, now, meas.semi_axes_m,
                      meas.protection_semi_axes_m, meas.orientation_w_rad, now, np.asarray(meas.center_w, float))
        # the first ping has nothing to persist against: what it sees is avoided at once (the
        # piles in view at the start, beyond one_ping_within_m, would otherwise go unavoided
        # for the first pings of the persistence)
        track.persistent = self.params.persist_hits <= 1 or self.pings == 1
        self._wall_piece(track, meas.extended)
        track.sonar_seen_s = now
        self._born_at(track, track.position, R, meas.edge_covariance, pose_var)
        track.proven = self._beside_a_vessel(track)
        self.next_id += 1
        self.tracks.append(track)
        return track

    @staticmethod
    def _prove(track: Track, z: np.ndarray, R: np.ndarray, cut: np.ndarray | None, pose_var: np.ndarray) -> None:
        """Whether a detection proves its track moves (Track.displaced); one cut by the sector's
        edge is not measured across. A track born of a cut detection is born again at its
        first whole one: measured across only then, it could never be proven to move across
        the beam (a slow vessel passing close along the sector's side)."""
        if track.proven:
            return
        if track.born_cut and cut is None:
            Tracker._born_at(track, z, R, None, pose_var)
            return
        track.proven = track.displaced(z, _proof_covariance(R, cut, pose_var))

    @staticmethod
    def _born_at(track: Track, z: np.ndarray, R: np.ndarray, cut: np.ndarray | None, pose_var: np.ndarray) -> None:
        """Where the proof of motion measures a track's displacement from: a detection of it."""
        track.born_position = np.asarray(z, float).copy()
        track.born_covariance = _proof_covariance(R, cut, pose_var)
        track.born_cut = cut is not None

    def _beside_a_vessel(self, track: Track) -> bool:
        """A new track within the gate of a vessel's (one proven to move, or reporting itself)
        is that vessel seen again, or one of vessels that met and part: it is proven at
        birth. Three vessels met where their courses crossed; the one that came out towards
        the boat, a new track, was avoided where it stood for the 2.4 s its proof took, and
        ran the boat down."""
        for t in self.tracks:
            if (t.proven or t.mmsi) and not t.extended and float(
                    np.hypot(*(t.position - track.position))) <= self.params.max_gate_m + max(t.semi_axes_m):
                return True
        return False

    def _hold(self, track: Track, now: float) -> None:
        """A static track out of view: where it is, at rest, its velocity as unknown as a new
        track's (what it does meanwhile is not seen; seen again, it is learnt afresh)."""
        v2 = self.params.initial_speed_sigma_m_s ** 2
        P = np.diag([0.0, 0.0, v2, v2])
        P[:2, :2] = track.P[:2, :2]
        track.x, track.P, track.stamp_s = np.array([*track.x[:2], 0.0, 0.0]), P, now

    def _join_walls(self, seen: list[Track]) -> None:
        """A track just seen whose obstacle touches a wall's piece (where that piece was last
        seen) is a piece of the same wall: the end of a wall seen in few beams comes out too
        short to be cut into pieces, and its centroid, sliding as the view changes, looked like
        a vessel under way (a quay's end put a ghost across the way, and the boat went the
        long way round the quay)."""
        walls = [t for t in self.tracks if t.extended and not t.mmsi]
        if not walls:
            return
        centres = np.array([t.seen_position for t in walls])
        reach = np.array([max(t.semi_axes_m) for t in walls])
        ids = np.array([t.id for t in walls])
        for track in seen:
            if track.walled & 1 or track.mmsi:
                continue
            gap = np.hypot(*(centres - track.seen_position).T) - reach - max(track.semi_axes_m)
            if ((gap <= WALL_TOUCH_M) & (ids != track.id)).any():  # (a piece of another wall's)
                track.walled >>= 1  # (this detection's bit, taken again)
                self._wall_piece(track, True)

    @staticmethod
    def _wall_piece(track: Track, piece: bool) -> None:
        """A detection of `track` that is (`piece`) or is not a wall's piece, and what the
        track then is (WALL_HITS of the last WALL_OF; a new track: its one detection)."""
        track.walled = ((track.walled << 1) | int(piece)) & ((1 << WALL_OF) - 1)
        if piece:
            track.walled_at = track.seen_position.copy()
        track.extended = track.walled.bit_count() >= min(WALL_HITS, track.hits) or (
            track.walled_at is not None and float(np.hypot(*(track.seen_position - track.walled_at))) <= WALL_NEAR_M)

    def report(self, r: Report) -> Track:
        """A vessel's own report: its track (by its identity; else a sonar track it gates
        with, which it then feeds; else a new one, confirmed and persistent at once: the
        vessel has said it is there) updated with position and velocity. A report older
        than the track is carried forward on its own velocity.

        Its velocity is what it reports (over the ground, from its own GNSS): a sonar
        track's, differentiated from a centroid that slides as the vessel's aspect changes,
        is biased (an overtaken vessel's track, out of view abeam, coasted sideways at
        0.1 m/s and was 2.4 m off in 20 s). Where the sonar has not seen it for
        SONAR_FRESH_S, the report is its position too, not a correction of that coasting.
        (Correcting a track that coasts on the reports' own velocity instead kept one report
        2.7 m off from moving a vessel's track off its course, but over the Monte Carlo
        study's head-on runs a vessel met at 1.4 m/s then ran down the boat, -0.51 m.)"""
        pos, vel = np.asarray(r.position_w, float), np.asarray(r.velocity_w, float)
        track = next((t for t in self.tracks if t.mmsi == r.key), None)
        if track is not None:
            self._drop_twins(r, pos, vel)
        if track is None:
            near = [(float(np.hypot(*(x[:2] - pos))), t) for t, (x, _) in
                    zip(self.tracks, self.predict_all(r.stamp_s)) if not t.mmsi and not t.extended]
            near = [(d, t) for d, t in near if d <= self.params.max_gate_m]
            track = min(near, key=lambda dt: dt[0])[1] if near else None
        R = np.diag([r.position_sigma_m ** 2] * 2 + [r.velocity_sigma_m_s ** 2] * 2)
        if track is None:
            track = Track(self.next_id, np.array([*pos, *vel]), R.copy(), r.stamp_s, (r.radius_m, r.radius_m),
                          (r.protection_m, r.protection_m), 0.0, r.stamp_s, pos.copy(),
                          hits=self.params.confirm_hits, persistent=True)
            self.next_id += 1
            self.tracks.append(track)
        else:
            t = max(r.stamp_s, track.stamp_s)
            z = np.array([*(pos + vel * (t - r.stamp_s)), *vel])
            R[:2, :2] += (t - r.stamp_s) ** 2 * R[2:, 2:]
            x, P = self.predict(track, t)
            if t - track.sonar_seen_s > SONAR_FRESH_S:
                x, P = z, R
            else:
                K = P @ np.linalg.inv(P + R)
                x, P = x + K @ (z - x), (np.eye(4) - K) @ P
                x[2:] = z[2:]
                P[2:, :] = P[:, 2:] = 0.0
                P[2:, 2:] = R[2:, 2:]
            track.x, track.P, track.stamp_s = x, P, t
            track.hits = max(track.hits + 1, self.params.confirm_hits)
            track.persistent = True
            if not track.mmsi:  # a sonar track it now feeds: the vessel is at least as large as it says
                track.semi_axes_m = tuple(max(a, r.radius_m) for a in track.semi_axes_m)
                track.protection_semi_axes_m = tuple(max(a, r.protection_m) for a in track.protection_semi_axes_m)
            track.last_seen_s = max(track.last_seen_s, r.stamp_s)
            track.seen_position = track.x[:2].copy()
        track.mmsi = r.key
        track.seen_velocity_P = track.P[2:, 2:].copy()
        return track

    def _drop_twins(self, r: Report, pos: np.ndarray, vel: np.ndarray) -> None:
        """Sonar tracks of a reporting vessel that has its own track already: one the sonar
        started beside the vessel's track (its reports 10 s apart and a metre off, the
        sonar's detection fell outside the gate), proven to move, as the report does, where
        the report is, and no longer seen by the sonar. Coasting on the bias of a sliding
        centroid, such a twin drifts off the vessel (0.1 m/s across its course, 7 m in 60 s);
        the vessel's own track carries it (and `_drop_lost_twins`)."""
        R = (r.position_sigma_m ** 2) * np.eye(2)
        Rv = (r.velocity_sigma_m_s ** 2) * np.eye(2)
        kept = []
        for t, (x, P) in zip(self.tracks, self.predict_all(r.stamp_s)):
            twin = (self._lost(t, r.stamp_s)
                    and float(np.hypot(*(x[:2] - pos))) <= self.params.max_gate_m + r.radius_m)
            if twin:
                dp, dv = x[:2] - pos, x[2:] - vel
                twin = (_mahalanobis2(dp, P[:2, :2] + R) <= CHI2_2DOF_999
                        and _mahalanobis2(dv, P[2:, 2:] + Rv) <= CHI2_2DOF_999)
            if not twin:
                kept.append(t)
        self.tracks = kept

    @staticmethod
    def _lost(t: Track, now: float) -> bool:
        """A sonar track proven to move that the sonar no longer sees."""
        return not t.mmsi and not t.extended and t.proven and now - t.sonar_seen_s > SONAR_FRESH_S

    def _drop_lost_twins(self, now: float) -> None:
        """Lost sonar tracks last seen beside where a reporting vessel's track was then, going
        its way (their velocity off its own by at most TWIN_SPEED_SHARE of its speed): its
        echo split and sliding, such a twin was proven to move half a metre a second across a
        head-on vessel's course, and coasting on that, it was out of the vessel's gate by the
        next report (`_drop_twins`) and 32 m off any object 60 s on."""
        vessels = [(self.predict(t, now)[0], max(t.semi_axes_m)) for t in self.tracks if t.mmsi]
        if not vessels:
            return

        def twin(t: Track) -> bool:
            if not self._lost(t, now):
                return False
            for xv, radius_m in vessels:
                then = xv[:2] - xv[2:] * (now - t.sonar_seen_s)
                if (float(np.hypot(*(t.seen_position - then))) <= self.params.max_gate_m + radius_m
                        and float(np.hypot(*(t.velocity - xv[2:]))) <= TWIN_SPEED_SHARE * float(np.hypot(*xv[2:]))):
                    return True
            return False

        self.tracks = [t for t in self.tracks if not twin(t)]

    def _remember(self, track: Track, seen: bool) -> None:
        p = self.params
        track.recent = ((track.recent << 1) | int(seen)) & ((1 << p.persist_of) - 1)
        if seen and track.recent.bit_count() >= p.persist_hits:
            track.persistent = True

    def moving(self, track: Track, min_speed_m_s: float) -> bool:
        """Confirmed (seen `confirm_hits` times), confidently moving, and not a piece of a wall."""
        return track.hits >= self.params.confirm_hits and not track.extended and track.is_moving(min_speed_m_s)


def to_avoid(track: Track, range_m: float, one_ping_within_m: float) -> bool:
    """Persistence: a detection is avoided once its track is persistent, or at once when it is
    within `one_ping_within_m` of the sonar (no time to wait for a second ping)."""
    return track.persistent or range_m <= one_ping_within_m


def tracker_record(tracker: Tracker) -> dict:
    """The tracks as plain types (a restarted planner takes them back)."""
    return {"next_id": tracker.next_id, "tracks": [
        {"id": t.id, "x": t.x.tolist(), "P": t.P.tolist(), "stamp_s": t.stamp_s, "semi_axes_m": list(t.semi_axes_m),
         "protection_semi_axes_m": list(t.protection_semi_axes_m), "orientation_w_rad": t.orientation_w_rad,
         "last_seen_s": t.last_seen_s, "seen_position": t.seen_position.tolist(), "hits": t.hits,
         "misses": t.misses, "recent": t.recent, "persistent": t.persistent, "extended": t.extended,
         "walled": t.walled, **({"walled_at": t.walled_at.tolist()} if t.walled_at is not None else {}),
         "mmsi": t.mmsi, "proven": t.proven, "born_cut": t.born_cut,
         **({"born_position": t.born_position.tolist(), "born_covariance": t.born_covariance.tolist()}
            if t.born_position is not None else {})}
        for t in tracker.tracks]}


def restore_tracker(record: dict, tracker: Tracker) -> None:
    """The inverse of tracker_record; ValueError on a malformed record, `tracker` untouched."""
    try:
        tracks = [Track(int(d["id"]), np.array(d["x"], float).reshape(4), np.array(d["P"], float).reshape(4, 4),
                        float(d["stamp_s"]), tuple(float(v) for v in d["semi_axes_m"]),
                        tuple(float(v) for v in d["protection_semi_axes_m"]), float(d["orientation_w_rad"]),
                        float(d["last_seen_s"]), np.array(d["seen_position"], float).reshape(2), int(d["hits"]),
                        int(d["misses"]), int(d.get("recent", 1)), bool(d.get("persistent", True)),
                        extended=bool(d.get("extended", False)), mmsi=int(d.get("mmsi", 0)),
                        walled=int(d.get("walled", (1 << WALL_OF) - 1 if d.get("extended") else 0)),
                        walled_at=np.array(d["walled_at"], float).reshape(2) if "walled_at" in d else None,
                        born_position=np.array(d.get("born_position", d["seen_position"]), float).reshape(2),
                        born_covariance=np.array(d.get("born_covariance", np.array(d["P"])[:2, :2]), float
                                                 ).reshape(2, 2),
                        proven=bool(d.get("proven", False)), born_cut=bool(d.get("born_cut", False)))
                  for d in record["tracks"]]
        next_id = int(record["next_id"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"malformed tracks: {exc!r}") from None
    if not all(np.isfinite(t.x).all() and np.isfinite(t.P).all() for t in tracks):
        raise ValueError("non-finite track")
    tracker.tracks, tracker.next_id = tracks, max(next_id, 1 + max((t.id for t in tracks), default=0))
    tracker.pings = max(tracker.pings, 1)  # the tracks carry their history: the next ping is not a first
