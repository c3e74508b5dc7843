"""Evaluation from the ground truth: the inoffensive distance of eq. (12) and collisions.
Only the launcher, the monitor and studies use this; no control service sees the truth."""

from __future__ import annotations

import math

from . import walls
from ..planner import colregs


def inoffensive_distance(vehicle_xy, vehicle_radius_m: float, obstacle_xy, obstacle_radius_m: float) -> float:
    """Clearance between the vehicle's disc and an obstacle's: the exact quantity that
    eq. (12) approximates (x - r_obs - r_ASV, x the centre distance). Negative: overlap."""
    x = math.hypot(vehicle_xy[0] - obstacle_xy[0], vehicle_xy[1] - obstacle_xy[1])
    return x - obstacle_radius_m - vehicle_radius_m


def inoffensive_distance_eq12(r_pro_m: float, spacing_m: float, r_obs_m: float, r_asv_m: float,
                              x_m: float | None = None) -> float:
    """Eq. (12) as printed, with theta from eq. (10), theta = C / (2 r_pro): the clearance
    predicted when the centre of the vehicle cuts inside the protection circle along a
    chord between waypoints C apart (x <= r_pro), or the plain clearance at distance x."""
    theta = spacing_m / (2.0 * r_pro_m)
    if x_m is None or x_m <= r_pro_m:
        return r_pro_m * math.cos(theta) - r_obs_m - r_asv_m
    return x_m - r_obs_m - r_asv_m


class WallClearance:
    """The vehicle's clearance to the walls of a Truth message (negative: it is in one).
    A run's walls do not change, so they are compiled on the first message that has them."""

    def __init__(self):
        self._key: tuple = ()
        self._set = walls.WallSet(())

    def __call__(self, truth) -> float:
        return self.of_point(truth, (truth.x_m, truth.y_m)) - truth.vehicle_radius_m

    def of_point(self, truth, xy) -> float:
        """A point's distance to the nearest wall's surface (negative inside one)."""
        if not truth.walls:
            return math.inf
        key = tuple(len(w.points_m) for w in truth.walls)
        if key != self._key:
            self._key, self._set = key, walls.WallSet([walls.of_message(w) for w in truth.walls])
        return self._set.clearance(xy)


class TrackAudit:
    """What the planner took for moving, against the truth: every track published as moving
    (perception/tracks) is put beside the true objects of the latest truth. How far it is
    from the nearest one's edge (a pile, a vessel or a wall; 0 inside it), and whether that
    nearest one stands still: a pile or a wall taken for a vessel. A ghost far from anything
    is a track carried off by a velocity no object has."""

    def __init__(self):
        self.truth = None
        self._walls = WallClearance()
        self.ghost_max_m = 0.0  # the farthest a moving track got from every object
        self.ghost_max_at_s = -1.0
        self.static_ids: set[int] = set()  # tracks taken for moving while nearest a static object
        self.moving_ids: set[int] = set()

    def on_truth(self, truth) -> None:
        self.truth = truth

    def on_tracks(self, msg) -> None:
        t = self.truth
        if t is None:
            return
        for tr in msg.tracks:
            if not tr.moving:
                continue
            self.moving_ids.add(tr.id)
            edges = [(math.hypot(tr.x_m - o.x_m, tr.y_m - o.y_m) - o.radius_m, bool(o.vx_m_s or o.vy_m_s))
                     for o in t.obstacles]
            edges.append((self._walls.of_point(t, (tr.x_m, tr.y_m)), False))
            gap, vessel = min(edges)
            if not vessel:
                self.static_ids.add(tr.id)
            if max(gap, 0.0) > self.ghost_max_m:
                self.ghost_max_m, self.ghost_max_at_s = max(gap, 0.0), msg.stamp_s

    def summary(self) -> dict:
        return {"moving_tracks": len(self.moving_ids), "static_taken_for_moving": len(self.static_ids),
                "ghost_max_m": round(min(self.ghost_max_m, 1e6), 3),
                "ghost_max_at_s": round(self.ghost_max_at_s, 2) if self.ghost_max_at_s >= 0 else None}


def collided(distance_m: float) -> bool:
    return distance_m < 0.0


class EncounterLog:
    """Each moving obstacle's encounter with the vehicle, from the truth: the rules'
    situation when it first arose (colregs.classify on the true motions), when it first came
    into the sonar's sector and range and how near it was then, the closest point of
    approach reached, when, and the side of the vehicle the other passed on there; and, if the
    vehicle crossed the vessel's course line ahead of it, the nearest range at which it did
    (`crossed_bow_m`: the road tests' "crossed ahead", which rule 15 forbids the give-way vessel).

    Scored as the COLREG road tests score an encounter (Woerner et al.; NTNU 2023), from the
    situation's start while the range closes and the vessel is where its rule puts it (ahead
    of our beam; for one given way to, on our starboard side; standing on, on our port):
    how far the vehicle turned to port and to starboard of its course then, whether it took
    its way off, the range at which its action became readily apparent (a turn of 30°, or the
    way off), and the rules' penalties: a turn to port of more than 15° for a vessel met
    head-on or given way to (rules 14 and 15 ask for starboard), or, standing on, for a
    vessel on our port side (rule 17(c)). Turning back to the goal once the vessel is abeam,
    or has crossed, is no penalty."""

    APPARENT_TURN_DEG = 30.0  # NTNU's "readily apparent" change of course
    # a turn to port beyond this is one: half a readily apparent turn, and beyond the plan's
    # weave (giving way to colregs-crossing, the heading swings 12° to port and back)
    PORT_TURN_DEG = 15.0
    STOPPED_M_S = 0.1

    def __init__(self, vehicle_radius_m: float, view_half_angle_rad: float = math.radians(60.0),
                 view_range_m: float = 30.0):
        self.vehicle_radius_m = vehicle_radius_m
        self.view_half_angle_rad = view_half_angle_rad
        self.view_range_m = view_range_m
        self.rows: dict[int, dict] = {}
        self._course: dict[int, float] = {}  # heading when the situation arose (deg)
        self._range: dict[int, float] = {}  # at the last update
        self._under_way: set[int] = set()  # the vehicle made way during the encounter
        self._course_side: dict[int, bool] = {}  # whether the vehicle was to starboard of its course line

    def update(self, t: float, x: float, y: float, heading_rad: float, surge_m_s: float, obstacles) -> None:
        own_v = (surge_m_s * math.sin(heading_rad), surge_m_s * math.cos(heading_rad))
        for i, o in enumerate(obstacles):
            if not (o.vx_m_s or o.vy_m_s):
                continue
            row = self.rows.setdefault(i, {"obstacle": i, "situation": "", "situation_at_s": None,
                                           "first_in_view_s": None, "id_first_in_view_m": None, "cpa_m": math.inf,
                                           "crossed_bow_m": None})
            if not row["situation"]:
                e = colregs.classify((x, y), heading_rad, own_v, (o.x_m, o.y_m), (o.vx_m_s, o.vy_m_s))
                if e.situation:
                    row.update(situation=e.situation, situation_at_s=round(t, 2), turned_to_port_deg=0.0,
                               turned_to_starboard_deg=0.0, took_way_off=False, action_range_m=None)
                    self._course[i] = math.degrees(heading_rad)
            d = math.hypot(o.x_m - x, o.y_m - y)
            rx, ry = x - o.x_m, y - o.y_m  # the vehicle from the vessel
            to_starboard = o.vy_m_s * rx - o.vx_m_s * ry > 0  # of its course line
            if to_starboard != self._course_side.setdefault(i, to_starboard) and rx * o.vx_m_s + ry * o.vy_m_s > 0:
                row["crossed_bow_m"] = min(d, row["crossed_bow_m"] if row["crossed_bow_m"] is not None else d)
            self._course_side[i] = to_starboard
            bearing = math.atan2(o.x_m - x, o.y_m - y) - heading_rad
            bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            closing = d < self._range.get(i, math.inf)
            self._range[i] = d
            if i in self._course and closing and self._in_its_sector(row["situation"], math.degrees(bearing)):
                self._score_action(i, row, self._course[i], math.degrees(heading_rad), surge_m_s, d)
            if row["first_in_view_s"] is None and d <= self.view_range_m and abs(bearing) <= self.view_half_angle_rad:
                row.update(first_in_view_s=round(t, 2), id_first_in_view_m=d - o.radius_m - self.vehicle_radius_m)
            if d < row["cpa_m"]:
                row.update(cpa_m=d, cpa_time_s=round(t, 2), cpa_id_m=d - o.radius_m - self.vehicle_radius_m,
                           passed_on="starboard" if bearing > 0 else "port",
                           cpa_bearing_deg=round(math.degrees(bearing), 1))

    @staticmethod
    def _in_its_sector(situation: str, bearing_deg: float) -> bool:
        if situation == colregs.GIVE_WAY:
            return 0.0 < bearing_deg <= colregs.SIDE_ARC_DEG
        if situation == colregs.STAND_ON:
            return -colregs.SIDE_ARC_DEG <= bearing_deg < 0.0
        return abs(bearing_deg) < 90.0

    def _score_action(self, i: int, row: dict, course_deg: float, heading_deg: float, speed_m_s: float,
                      range_m: float) -> None:
        to_starboard = (heading_deg - course_deg + 180.0) % 360.0 - 180.0
        row["turned_to_port_deg"] = max(row["turned_to_port_deg"], -to_starboard)
        row["turned_to_starboard_deg"] = max(row["turned_to_starboard_deg"], to_starboard)
        if speed_m_s >= 2 * self.STOPPED_M_S:
            self._under_way.add(i)
        stopped = i in self._under_way and speed_m_s < self.STOPPED_M_S  # not the start, from rest
        row["took_way_off"] = row["took_way_off"] or stopped
        if row["action_range_m"] is None and (abs(to_starboard) >= self.APPARENT_TURN_DEG or stopped):
            row["action_range_m"] = range_m

    # the rule that forbids a turn to port, by situation
    NO_PORT_TURN = {colregs.HEAD_ON: "14", colregs.GIVE_WAY: "15", colregs.STAND_ON: "17c"}

    @classmethod
    def penalties(cls, row: dict) -> list[str]:
        """The rules an encounter's row broke (see the class)."""
        rule = cls.NO_PORT_TURN.get(row["situation"])
        if rule and row["turned_to_port_deg"] > cls.PORT_TURN_DEG:
            return [f"rule {rule}: turned {row['turned_to_port_deg']:.0f} deg to port"]
        return []

    def summary(self) -> list[dict]:
        return [{**{k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()},
                 **({"penalties": self.penalties(row)} if row["situation"] else {})}
                for _, row in sorted(self.rows.items()) if math.isfinite(row["cpa_m"])]
