"""The rules of the road for the planner (COLREGs, beyond the paper): which encounter a
tracked vessel is, how close it will come, and the side to pass it on.

Pure geometry in the world frame, from the vehicle's pose and velocity and a track's
position and velocity. Only the clear situations of rules 13-15 give a side:

- head-on (rule 14): pass port to port: the other vessel on our port side;
- crossing with the other vessel on our starboard (rule 15): we give way and pass astern of
  it, never across its bow;
- overtaking (rule 13), and crossing with the other on our port (we stand on, rule 17): the
  planner keeps clear on whichever side it finds; an overtaken vessel's bow is not crossed
  nearer than `bow_clear_s` of its way until past and clear. (The planner bars the bow of
  a near vessel that reports itself in the other cases too: a stand-on vessel may still
  act, rule 17(a)(ii).)

A side is asked for only where there is a risk of collision (rule 7): the closest point of
approach nearer than `risk_cpa_m`, within `risk_tcpa_s`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEAD_ON = "head_on"
GIVE_WAY = "crossing_give_way"  # the other vessel crosses from our starboard
STAND_ON = "crossing_stand_on"  # from our port
OVERTAKING = "overtaking"  # we come up on it from more than 22.5 degrees abaft its beam
SITUATIONS = ("", HEAD_ON, GIVE_WAY, STAND_ON, OVERTAKING)
# a side light's arc, 22.5 degrees abaft the beam: what is seen from farther aft is overtaking
# (rule 13(b)), what is seen on either side inside it is crossing from that side
SIDE_ARC_DEG = 112.5
PORT, STARBOARD = -1, 1  # the side the other vessel is to be passed on (as planner.sides.passing_side)


@dataclass(frozen=True)
class ColregsParams:
    enabled: bool = True
    min_vessel_speed_m_s: float = 0.2  # slower is drifting, not a vessel under way
    # a closest approach nearer than this (centre to centre) is a risk of collision. Wider than
    # the zones, so that the rule comes before the plan goes round the front of a crossing
    # vessel's swept zone, across its bow
    risk_cpa_m: float = 10.0
    risk_tcpa_s: float = 60.0  # ... when it comes within this long
    head_on_deg: float = 20.0  # courses reciprocal within this, the other ahead within this: head-on
    # a vessel's bow is crossed no nearer than its way in this long (and its zone): a boat that
    # crosses just ahead of a vessel it overtook, and holds there on its goal, is run down
    bow_clear_s: float = 30.0
    # a stand-on vessel keeps its course and speed while the give-way one may still act, and
    # acts once the closest approach is this near in time (rule 17(a)(ii)): at our speeds
    # taking the way off then still leaves the crossing vessel room to pass ahead
    stand_on_act_s: float = 20.0

    def __post_init__(self):
        for name in ("min_vessel_speed_m_s", "risk_cpa_m", "risk_tcpa_s", "head_on_deg", "bow_clear_s",
                     "stand_on_act_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")


@dataclass(frozen=True)
class Encounter:
    situation: str  # one of SITUATIONS; "" when no rule applies
    cpa_m: float  # distance between the centres at the closest point of approach
    tcpa_s: float  # time to it; 0 when it is past
    side: int  # PORT or STARBOARD: the side the rules ask the vessel to be passed on; 0: either
    acting: bool = False  # standing on (STAND_ON), the vehicle now acts to avoid it (rule 17(a)(ii))
    way_m_s: float = 0.0  # acting: the vehicle's speed when it began to (its way, once it goes on)


def speeds_against_scene(velocities) -> np.ndarray:
    """Of each of the tracks' velocities (N x 2, world frame), its speed against the median
    of the other tracks' (against zero with none).

    A pose estimate that drifts (a GPS with a metre of noise, while its filter settles) makes
    every static pile appear to move together, at up to half a metre a second; the rules must
    not take a wall of piles for a line of vessels. Most of a harbour stands still, so the
    scene's median is that drift."""
    v = np.asarray(velocities, float).reshape(-1, 2)
    n = len(v)
    if n <= 1:
        return np.hypot(v[:, 0], v[:, 1])
    # The median of the others, for every track at once: in the sorted column, leaving out
    # the track at rank k shifts the values above it down by one.
    ordered = np.sort(v, axis=0)
    rank = np.argsort(np.argsort(v, axis=0, kind="stable"), axis=0, kind="stable")
    others = n - 1
    mid = others // 2

    def reduced(j: int) -> np.ndarray:  # the j-th smallest of the others (j < n - 1), per track and axis
        return np.where(j < rank, ordered[j], ordered[j + 1])

    reference = reduced(mid) if others % 2 else (reduced(mid - 1) + reduced(mid)) / 2
    return np.hypot(v[:, 0] - reference[:, 0], v[:, 1] - reference[:, 1])


def under_way(velocities, min_speed_m_s: float) -> np.ndarray:
    """Which of the tracks' velocities are vessels under way: moving by more than
    `min_speed_m_s` against the rest of the scene (`speeds_against_scene`)."""
    return speeds_against_scene(velocities) >= min_speed_m_s


def closest_approach(rel_position: np.ndarray, rel_velocity: np.ndarray) -> tuple[float, float]:
    """(distance, time) of the closest point of approach of a point at `rel_position` moving
    at `rel_velocity` to the origin; the time is 0 when it is already past."""
    p = np.asarray(rel_position, float)
    v = np.asarray(rel_velocity, float)
    vv = float(v @ v)
    t = max(0.0, -float(p @ v) / vv) if vv > 1e-12 else 0.0
    return float(np.hypot(*(p + v * t))), t


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def _bearing_deg(v: np.ndarray) -> float:
    """Of a world-frame vector, from north (+y), clockwise."""
    return math.degrees(math.atan2(v[0], v[1]))


def classify(own_position, own_heading_rad: float, own_velocity, other_position, other_velocity,
             params: ColregsParams = ColregsParams()) -> Encounter:
    """The encounter of the vehicle with one tracked vessel, all in the world frame."""
    rel_p = np.asarray(other_position, float) - np.asarray(own_position, float)
    other_v = np.asarray(other_velocity, float)
    cpa, tcpa = closest_approach(rel_p, other_v - np.asarray(own_velocity, float))
    own_course = math.degrees(own_heading_rad)
    relative_bearing = _wrap_deg(_bearing_deg(rel_p) - own_course)  # of it from our bow
    none = Encounter("", cpa, tcpa, 0)
    if not params.enabled or float(np.hypot(*other_v)) < params.min_vessel_speed_m_s:
        return none
    if cpa > params.risk_cpa_m or tcpa <= 0.0 or tcpa > params.risk_tcpa_s:
        return none
    course_difference = _wrap_deg(_bearing_deg(other_v) - own_course)
    # where we are as seen from it, from its bow: abaft its beam by more than 22.5 degrees
    # is the overtaking sector (rule 13)
    our_bearing_from_it = _wrap_deg(_bearing_deg(-rel_p) - _bearing_deg(other_v))
    if abs(relative_bearing) <= params.head_on_deg and abs(course_difference) >= 180.0 - params.head_on_deg:
        return Encounter(HEAD_ON, cpa, tcpa, PORT)
    if abs(our_bearing_from_it) > SIDE_ARC_DEG:
        return Encounter(OVERTAKING, cpa, tcpa, 0)
    if 0.0 < relative_bearing <= SIDE_ARC_DEG:
        return Encounter(GIVE_WAY, cpa, tcpa, PORT)
    if -SIDE_ARC_DEG <= relative_bearing < 0.0:
        acting = tcpa <= params.stand_on_act_s
        return Encounter(STAND_ON, cpa, tcpa, 0, acting, float(np.hypot(*own_velocity)) if acting else 0.0)
    return none


def carried_on(previous: Encounter | None, now: Encounter, clear_m: float = math.inf) -> Encounter:
    """The encounter with a vessel this ping, given last ping's.

    An overtaking vessel stays the overtaking one until past and clear, whatever the bearing
    does as it draws abeam (rule 13(d); re-judged abeam as crossing, the boat overtaking a slow
    vessel stopped to give way to it, and it was run down on its goal later). Past and clear:
    no risk of collision ahead, and, once the closest approach is past, farther than
    `clear_m` (drawing ahead abeam of it is no risk by the CPA, but crossing its bow from
    there is).

    A vessel met head-on, or given way to, stays so while there is a risk of collision: the
    vehicle's own turn to starboard for it takes it out of the head-on sector, or onto our
    bow, and judged again it would be a vessel to stand on for, or crossing, whose barriers
    ask for the other side (the plan went from one side to the other, ping by ping, and was
    run down)."""
    if previous is not None and previous.situation in (HEAD_ON, GIVE_WAY) and now.situation not in ("", previous.situation):
        return Encounter(previous.situation, now.cpa_m, now.tcpa_s, previous.side)
    if previous is None or previous.situation != OVERTAKING or now.situation == OVERTAKING:
        return now
    if now.situation or (now.tcpa_s <= 0.0 and now.cpa_m < clear_m):
        return Encounter(OVERTAKING, now.cpa_m, now.tcpa_s, 0)
    return now


def still_acting(previous: Encounter | None, now: Encounter, going_on: Encounter,
                 yet_to_cross: bool = False) -> Encounter:
    """The encounter with a vessel that the vehicle, standing on, acted for last ping: it goes
    on acting while going on at its former way (`going_on`: the encounter judged with the
    vehicle at `previous.way_m_s` on its heading) would still be a risk from our port side.
    With the way off, a vessel crossing ahead is no risk to the stopped vehicle, and one
    that has opened from it may not be; neither is past and clear of its way.

    Nor is one that has `yet_to_cross` our course ahead (`crossing_ahead_s`) though going on
    would put us abaft its beam, overtaking it by the bearings: the way to the goal then goes
    round its stern, which for a vessel still on our port side is the turn to port rule 17(c)
    forbids; once it has crossed, its stern is on our starboard bow."""
    if previous is None or not previous.acting:
        return now
    if going_on.situation != STAND_ON and not (going_on.situation == OVERTAKING and yet_to_cross):
        return now
    return Encounter(STAND_ON, now.cpa_m, now.tcpa_s, 0, True, previous.way_m_s)


def crossing_ahead_s(rel_position_v, velocity_v) -> float | None:
    """When a vessel on our port side (vehicle frame: the vehicle at the origin heading +y)
    crosses our course line ahead of us, or None where it is not on our port side coming
    across, or crosses astern of us."""
    x, y = (float(c) for c in rel_position_v)
    vx, vy = (float(c) for c in velocity_v)
    if x >= 0.0 or vx <= 1e-6:
        return None
    t = -x / vx
    return t if y + vy * t > 0.0 else None


DRAW_AHEAD_SHARE = 0.1  # overtaking, the vehicle makes at least this share of its speed on the vessel


def can_draw_ahead(velocity_v, own_speed_m_s: float) -> bool:
    """Whether the vehicle, overtaking a vessel (vehicle frame: heading +y), gains on it along
    its course by at least DRAW_AHEAD_SHARE of its own speed. Where it does not (a vessel
    converging on our course at our own speed), going round its bow is a chase: the way round
    moved on as fast as the vehicle went, and the vehicle ran alongside the vessel past its
    goal. It must drop astern of it instead. A slower vessel is overtaken however slowly the
    vehicle gains: barred from its whole course ahead, the vehicle stopped and went beside one
    at half its speed, ping by ping, never astern of it, and met it on the goal on its course."""
    v = np.asarray(velocity_v, float)
    speed = float(np.hypot(*v))
    course = v / max(speed, 1e-6)
    surplus = own_speed_m_s * float(course[1]) - speed  # our way along its course, beyond its own
    return surplus > DRAW_AHEAD_SHARE * own_speed_m_s


CROSSING_TURN_S = 3.0  # the turn before a vehicle crossing a vessel's course makes way across it
CROSSING_MARGIN = 1.5  # and the way it must have to spare


def can_cross_ahead(zone_center_v, velocity_v, own_speed_m_s: float, zone_radius_m: float) -> bool:
    """Whether the vehicle can still get across a vessel's course to its port side, clear of
    its zone, well before the vessel comes abeam of it (vehicle frame: the vehicle at the
    origin); true where it is there already or the vessel is not coming on. Where it cannot,
    crossing its bow to pass it as the rules ask is the immediate danger rule 2(b) departs
    from: head-on at 1.1 m/s to a vehicle at 0.26 m/s, 2.6 m to starboard of its course, the
    step to the vessel's port side went across its bow and was run down."""
    c = np.asarray(zone_center_v, float)
    v = np.asarray(velocity_v, float)
    speed = float(np.hypot(*v))
    if speed < 1e-6:
        return True
    along = float(-c @ v) / speed  # how far ahead of it the vehicle is
    offset = float(v[1] * c[0] - v[0] * c[1]) / speed  # > 0: the vehicle on its port side (left of its way)
    if along <= 0.0 or offset >= 0.0:
        return True
    made_good = own_speed_m_s * max(along / speed - CROSSING_TURN_S, 0.0)
    return made_good >= CROSSING_MARGIN * (zone_radius_m - offset)


def time_to_step_clear(own_speed_m_s: float, zone_radius_m: float, least_speed_m_s: float = 0.2) -> float:
    """How long the vehicle takes to get off a vessel's course and out of its zone from on it:
    a turn, and the zone's radius at its speed (no less than `least_speed_m_s`, its way
    when it has just slowed) with the margin. A slow vehicle must begin this long before the
    vessel comes: at 0.22 m/s, the ten seconds of a vessel's sweep at 1.1 m/s from astern left
    it in the way."""
    return CROSSING_TURN_S + CROSSING_MARGIN * zone_radius_m / max(own_speed_m_s, least_speed_m_s)


def rule_barriers(zone_center_v, velocity_v, encounter: Encounter, length_m: float = 60.0,
                  bow_m: float = 0.0, start_clear_m: float = 1.5) -> list:
    """The vehicle-frame segments that a plan obeying `encounter` must not cross.

    Head-on: from the other vessel out across our port side, square to the line of sight
    (passing it to starboard of it is then the only way), and a line along its course, from
    abeam of it to past us: its track, or, for a vehicle on it or to port of it, a parallel
    `start_clear_m` to port of the vehicle. The plan keeps to starboard of its track, or
    steps to starboard now, where the vessel comes last: a vehicle half a metre to port of
    the track, waiting there for a goal on it that the vessel's sweep covered, crossed the
    vessel's bow too late and was run down. Giving way: along its course ahead of it, to
    `length_m` beyond abeam of us, so that no path crosses its bow.
    Acting as the stand-on vessel: along its course ahead of it and astern, so that the plan
    neither crosses its bow nor turns to port for it (then the way taken off, and the plan
    astern of it once it has crossed). Any other: the same as giving way, `bow_m` long
    (beyond it, its bow is crossed clear ahead of it; a goal nearer on its course is waited
    for beside it, until it has gone by); none when `bow_m` is 0."""
    c = np.asarray(zone_center_v, float)
    v = np.asarray(velocity_v, float)
    course = v / max(float(np.hypot(*v)), 1e-6)
    if encounter.situation == HEAD_ON:
        t = c / max(float(np.hypot(*c)), 1e-6)
        port = np.array([-t[1], t[0]])
        to_port = np.array([course[1], -course[0]])  # square to its course, towards our port side
        offset = max(0.0, float(-c @ to_port) + start_clear_m)  # from its track to the line, to port
        start = c + to_port * offset
        return [(tuple(c), tuple(c + port * length_m)), (tuple(c), tuple(start)),
                (tuple(start), tuple(start + course * length_m))]
    # giving way or acting, the line runs `length_m` beyond abeam of us, out of the view: a plan
    # round its far end, at the sector's edge, passed the vessel's bow with a turn to port
    beyond_m = length_m + float(np.hypot(*c))
    if encounter.acting:  # nor astern of it: that is a turn to port for a vessel on our port (rule 17(c))
        return [(tuple(c - course * beyond_m), tuple(c + course * beyond_m))]
    ahead = beyond_m if encounter.situation == GIVE_WAY else bow_m
    return [(tuple(c), tuple(c + course * ahead))] if ahead > 0 else []
