"""What the planner makes of the tracks at one ping: which are moving, which are vessels met
under the rules of the road (`judge`), and the picture a plan is made with (`picture`): the
zones, the barriers the rules put by vessels, and the vessels whose way the vehicle is in."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..shared.geometry import vehicle_to_world, world_to_vehicle
from ..tracking.core import Measurement, Report, Track, Tracker, sonar_covariance, to_avoid
from . import colregs
from .memory import ObstacleMemory
from .params import AisUse, PlannerServiceParams
from .zones import Pose, Zone, inside_zone, swept_zones, swept_zones_clear_of

NO_ENCOUNTER = colregs.Encounter("", -1.0, -1.0, 0)


@dataclass(frozen=True)
class Scene:
    """The tracks as this ping judges them: the confirmed ones moving against the rest of
    the scene (`against_scene`), and the encounter with each vessel under way."""

    against_scene: frozenset[int] = frozenset()
    encounters: dict[int, colregs.Encounter] = field(default_factory=dict)

    def moving(self, tracker: Tracker, track: Track, params: PlannerServiceParams) -> bool:
        """Confidently moving (the tracker's test), and against the rest of the scene: a pose
        estimate that settles or drifts moves every static pile at once, and a pile swept or
        carried on by that false velocity would be lost."""
        return tracker.moving(track, params.min_speed_m_s) and track.id in self.against_scene

    def placed(self, tracker: Tracker, track: Track, params: PlannerServiceParams) -> np.ndarray:
        """Where a track not in this ping (out of the sector, or missed) is avoided: a static
        one where it was last seen, a moving one where its velocity has taken it."""
        return track.position if self.moving(tracker, track, params) else track.seen_position


@dataclass
class Picture:
    """What one plan is made with, vehicle frame of the ping: the zones, for each the id of
    the track it stands for (None for the extra circles of a swept zone and for zones without
    a track), the barriers the rules of the road put by vessels, and, where the vehicle is in
    a moving vessel's way, that vessel's zone swept over the whole horizon and its centre and
    velocity (in way_sides for the rules' port-side vessels, in way_stay_sides for the others)."""

    zones: list
    ids: list
    moving: list = field(default_factory=list)  # for each zone: it stands for a moving track (or sweeps one)
    barriers: list = field(default_factory=list)
    way_zones: list = field(default_factory=list)
    way_sides: list = field(default_factory=list)
    way_stay_sides: list = field(default_factory=list)  # the other vessels in whose way it is
    # (centre, velocity, zone radius) of each vessel the vehicle may take the way off for: one it
    # gives way to, or one it stands on for that has not acted (rule 17(a)(ii))
    give_way: list = field(default_factory=list)
    unconfirmed: int = 0  # detections not avoided: not yet persistent, and not close

    @property
    def standing(self) -> list:
        """The zones of what stands still."""
        return [z for z, moving in zip(self.zones, self.moving) if not moving]


def bow_clear_m(track: Track, params: PlannerServiceParams) -> float:
    """How far ahead of a vessel its bow may be crossed: its way in `bow_clear_s`, and its zone."""
    return float(np.hypot(*track.velocity)) * params.colregs.bow_clear_s + max(track.protection_semi_axes_m)


def judge(tracker: Tracker, previous: Scene, pose: Pose, own_velocity_w: np.ndarray,
          params: PlannerServiceParams) -> Scene:
    """The scene after the tracker's update: which confirmed tracks move against the rest of
    it, and the encounter with each vessel under way (carried on from `previous`)."""
    confirmed = [t for t in tracker.tracks if t.hits >= params.tracking.confirm_hits]
    # against the rest of the scene, not with the pose estimate's drift; a vessel that reports
    # itself (AIS) reports its velocity over the ground, which no drift is in
    sonar = [t for t in confirmed if not t.mmsi]
    speed_of = dict(zip((t.id for t in sonar), colregs.speeds_against_scene([t.velocity for t in sonar])))
    speed_of.update({t.id: float(np.hypot(*t.velocity)) for t in confirmed if t.mmsi})
    speeds = [speed_of[t.id] for t in confirmed]
    scene = Scene(frozenset(t.id for t, s in zip(confirmed, speeds) if s >= params.min_speed_m_s))
    # under way: a sonar track over min_vessel_speed_m_s (slower is its jitter); a vessel that
    # reports its own speed, at two of that speed's sigma (slower ones, below the sonar's
    # threshold, still come on, and a vehicle holding in their way would be run down)
    ais_under_way = min(2.0 * params.ais.velocity_sigma_m_s, params.colregs.min_vessel_speed_m_s)
    for t, s in zip(confirmed, speeds):
        vessel = s >= (ais_under_way if t.mmsi else params.colregs.min_vessel_speed_m_s)
        if vessel and scene.moving(tracker, t, params) and t.persistent:
            now = colregs.classify(pose.position, pose.heading_rad, own_velocity_w, t.position, t.velocity,
                                   params.colregs)
            before = previous.encounters.get(t.id)
            if now.side == colregs.PORT:
                now = _side_kept(before, now, t, pose, own_velocity_w)
            if before is not None and before.acting:
                way_on = before.way_m_s * np.array([math.sin(pose.heading_rad), math.cos(pose.heading_rad)])
                crossing_s = colregs.crossing_ahead_s(world_to_vehicle(t.position, pose.position, pose.heading_rad),
                                                      world_to_vehicle(t.velocity, np.zeros(2), pose.heading_rad))
                now = colregs.still_acting(before, now, colregs.classify(
                    pose.position, pose.heading_rad, way_on, t.position, t.velocity, params.colregs),
                    yet_to_cross=crossing_s is not None and crossing_s <= params.colregs.risk_tcpa_s)
            scene.encounters[t.id] = colregs.carried_on(before, now, bow_clear_m(t, params))
    return scene


def _side_kept(before: colregs.Encounter | None, now: colregs.Encounter, track: Track, pose: Pose,
               own_velocity_w: np.ndarray) -> colregs.Encounter:
    """The side a vessel the rules have us pass on its port side is passed on, chosen when the
    encounter begins and kept while it lasts: its port side, or, where that is already out
    of reach across its bow (`colregs.can_cross_ahead`), either (0: the side the vehicle is
    on; rule 2(b)). Judged afresh on every ping, the choice flipped as the vessel came on,
    from crossing to its port side to turning back, and the vehicle passed it nearer."""
    if before is not None and before.situation == now.situation:
        return replace(now, side=before.side)
    centre = world_to_vehicle(track.position, pose.position, pose.heading_rad)
    velocity = world_to_vehicle(track.velocity, np.zeros(2), pose.heading_rad)
    if colregs.can_cross_ahead(centre, velocity, float(np.hypot(*own_velocity_w)), max(track.protection_semi_axes_m)):
        return now
    return replace(now, side=0)


def zone_of(center, semi_axes, protection, orientation_rad: float, vehicle_radius_m: float,
            min_clearance_m: float) -> Zone:
    """An obstacle's zone in the vehicle frame: its protection, but at least `min_clearance_m`
    beyond the obstacle grown by the vehicle's radius (its core, which no path enters)."""
    core_axes = (semi_axes[0] + vehicle_radius_m, semi_axes[1] + vehicle_radius_m)
    return Zone((float(center[0]), float(center[1])),
                (max(protection[0], core_axes[0] + min_clearance_m), max(protection[1], core_axes[1] + min_clearance_m)),
                orientation_rad, core_axes)


def picture(obstacles: list, assigned: list[Track], tracker: Tracker, scene: Scene, memory: ObstacleMemory,
            pose: Pose, own_velocity_w: np.ndarray, stamp_s: float, vehicle_radius_m: float,
            params: PlannerServiceParams) -> Picture:
    """What to plan with, in the vehicle frame of the ping (see `Picture`); `obstacles` are
    the ping's (messages.Obstacle), `assigned` the track of each.

    Snapshot mode (velocity_aware false): this ping's zones, and the obstacle memory for
    those out of the view (`memory` is updated). Velocity-aware: every track — this ping's
    detections where they were seen, the others where their tracks put them — and a moving
    one's zone is swept over the horizon."""

    def zone(center, semi_axes, protection, orientation_rad):
        return zone_of(center, semi_axes, protection, orientation_rad, vehicle_radius_m, params.min_clearance_m)

    detected = [zone(o.center_m, o.semi_axes_m, o.protection_semi_axes_m, o.orientation_rad) for o in obstacles]
    # persistence: what has not been seen often enough yet (a fish, a speckle) is not avoided
    real = [to_avoid(t, math.hypot(*z.center_m), params.one_ping_within_m) for z, t in zip(detected, assigned)]
    detected = [z for z, ok in zip(detected, real) if ok]
    tracks = [t for t, ok in zip(assigned, real) if ok]
    if not params.velocity_aware:  # snapshots: everything stands still
        zones = memory.update(detected, pose, stamp_s)
        return Picture(zones, [t.id for t in tracks] + [None] * (len(zones) - len(detected)), [False] * len(zones),
                       unconfirmed=real.count(False))
    out = Picture([], [], unconfirmed=real.count(False))
    for z, track in zip(detected, tracks):
        _add(out, z, track, tracker, scene, pose, own_velocity_w, params)
    seen = {t.id for t in tracks}
    for t in tracker.tracks:
        if t.id in seen or not t.persistent:
            continue
        c = world_to_vehicle(scene.placed(tracker, t, params), pose.position, pose.heading_rad)
        _add(out, zone(c, t.semi_axes_m, t.protection_semi_axes_m, t.orientation_w_rad - pose.heading_rad), t,
             tracker, scene, pose, own_velocity_w, params)
    return out


def _add(out: Picture, zone: Zone, track: Track, tracker: Tracker, scene: Scene, pose: Pose,
         own_velocity_w: np.ndarray, params: PlannerServiceParams) -> None:
    """One track's zone into the picture: as it stands, or swept along its way with the
    rules' barrier by it and, where the vehicle is in that way, the way out of it."""
    if not scene.moving(tracker, track, params):
        out.zones.append(zone)
        out.ids.append(track.id)
        out.moving.append(False)
        return
    velocity_v = world_to_vehicle(track.velocity, np.zeros(2), pose.heading_rad)
    own_speed_m_s = float(np.hypot(*own_velocity_w))
    encounter = scene.encounters.get(track.id)
    # the rules' side out of reach when the encounter began (`_side_kept`)
    too_late = encounter is not None and encounter.situation in (colregs.HEAD_ON, colregs.GIVE_WAY) \
        and encounter.side != colregs.PORT
    # standing on, course and speed are kept while the give-way vessel may still act (rule
    # 17(a)(i)): the plan keeps clear of where it is, not of where it is going (going round the
    # front of its way, the vehicle would chase it)
    keeping_on = encounter is not None and encounter.situation == colregs.STAND_ON and not encounter.acting
    swept = [zone] if keeping_on else swept_zones_clear_of(zone, velocity_v, params.horizon_s)
    out.zones.extend(swept)
    out.ids.extend([track.id] + [None] * (len(swept) - 1))
    out.moving.extend([True] * len(swept))
    if encounter is not None:
        # the bow's barrier: for a vessel we overtake, and for any other near one whose motion
        # is its own report (a sonar track's motion may be the estimate's drift, and a barrier
        # across the way of a static quay's piece would hold the vehicle off its goal); not for
        # one we stand on for while it may still act (going round its bow, we would chase it)
        # and for one coming up from astern with a risk of collision, which no rule has us act
        # for: the plan to the goal went across its bow, ahead of it, and was run down
        overtaking_us = not encounter.situation and 0.0 < encounter.tcpa_s <= params.colregs.risk_tcpa_s \
            and encounter.cpa_m <= params.colregs.risk_cpa_m and _from_astern(zone.center_m, velocity_v)
        ruled = encounter.situation == colregs.OVERTAKING or overtaking_us or (bool(track.mmsi) and not keeping_on and (
            encounter.situation or float(np.hypot(*zone.center_m)) < params.colregs.risk_cpa_m))
        # overtaking a vessel it does not gain on: no way round its bow, but astern of it,
        # the way taken off where the rules leave no other (`can_draw_ahead`)
        dropping_back = encounter.situation == colregs.OVERTAKING and not colregs.can_draw_ahead(
            velocity_v, own_speed_m_s)
        # too late to get to the side the rules ask for: not across its bow, whatever side
        ruled_as = colregs.Encounter(colregs.GIVE_WAY, encounter.cpa_m, encounter.tcpa_s, 0) \
            if too_late or dropping_back else encounter
        out.barriers.extend(colregs.rule_barriers(zone.center_m, velocity_v, ruled_as,
                                                  bow_m=bow_clear_m(track, params) if ruled else 0.0))
        if encounter.situation == colregs.GIVE_WAY or encounter.acting or dropping_back:
            out.give_way.append((np.asarray(zone.center_m, float), velocity_v, max(zone.semi_axes_m)))
        closing = encounter.tcpa_s > 0
    elif track.mmsi:  # too slow for the rules, but coming on all the same by its own report
        own_v = world_to_vehicle(own_velocity_w, np.zeros(2), pose.heading_rad)
        closing = colregs.closest_approach(np.asarray(zone.center_m, float), velocity_v - own_v)[1] > 0
    else:  # a sonar track this slow may be a pile in the estimate's drift (dead reckoning's)
        closing = False
    # in its way over the horizon, or over the time it takes to get out of it, if longer
    horizon_s = max(params.horizon_s, colregs.time_to_step_clear(own_speed_m_s, max(zone.semi_axes_m)))
    if closing and any(inside_zone(np.zeros(2), z) for z in swept_zones(zone, velocity_v, horizon_s)):
        # the vehicle is in its way, and it is closing (a vessel astern that we draw away from
        # is not): out of its way is off the line it sails (three horizons of it), not only
        # past the end of its sweep, where it would come on
        out.way_zones.extend(swept_zones(zone, velocity_v, 3 * horizon_s))
        port = encounter is not None and encounter.side == colregs.PORT and not too_late
        (out.way_sides if port else out.way_stay_sides).append((np.asarray(zone.center_m, float), velocity_v))


def _from_astern(center_v, velocity_v) -> bool:
    """Whether a vessel comes up from abaft our beam by more than 22.5° (rule 13: it is the
    one overtaking), vehicle frame."""
    bearing_deg = math.degrees(math.atan2(center_v[0], center_v[1]))
    return abs(bearing_deg) > colregs.SIDE_ARC_DEG and float(np.asarray(center_v) @ np.asarray(velocity_v)) < 0.0


def measurements(obstacles: list, pose: Pose, range_sigma_m: float, beam_width_rad: float) -> list[Measurement]:
    """A ping's obstacles (messages.Obstacle, vehicle frame) as the tracker's measurements
    (world frame), each with the sonar's uncertainty: a range bin along, a beam across."""
    out = []
    for o in obstacles:
        bearing, range_m = pose.heading_rad + math.atan2(o.center_m[0], o.center_m[1]), math.hypot(*o.center_m)
        out.append(Measurement(
            tuple(vehicle_to_world(np.asarray(o.center_m), pose.position, pose.heading_rad)), tuple(o.semi_axes_m),
            tuple(o.protection_semi_axes_m), o.orientation_rad + pose.heading_rad,
            sonar_covariance(bearing, range_m, range_sigma_m, beam_width_rad), o.extended,
            sonar_covariance(bearing, range_m, range_sigma_m, beam_width_rad, at_edge=True) if o.at_edge else None))
    return out


def ais_report(msg, xy_w: np.ndarray, pose: Pose, protection_radius_m: float, use: AisUse) -> Report | None:
    """Another vessel's AIS report (messages.AisReport, its position `xy_w` in the world frame)
    as the tracker takes it, or None when it is farther off than `use.range_m`."""
    if float(np.hypot(*(xy_w - pose.position))) > use.range_m:
        return None
    radius = 0.5 * max(msg.length_m, msg.beam_m) if msg.length_m > 0 else 0.5 * use.default_length_m
    velocity = msg.speed_m_s * np.array([math.sin(msg.course_rad), math.cos(msg.course_rad)])
    return Report(msg.mmsi, msg.stamp_s, tuple(xy_w), tuple(velocity), use.position_sigma_m, use.velocity_sigma_m_s,
                  radius, protection_radius_m)
