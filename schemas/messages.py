"""Every message on the sonarnav bus, defined once.

Conventions (all messages):
- `stamp_s`: seconds on the system clock — simulated seconds in a simulation, UNIX time
  on a boat. Every message carries the stamp of the data it describes.
- World frame: X east, Y north, metres, origin at the mission's start (the paper's §3 frame).
- Headings and bearings: radians, compass convention — measured from +Y (north), clockwise
  positive, wrapped to [-pi, pi). The paper measures counter-clockwise; see
  services/shared/geometry.py for how its equations (2)-(6) read in this convention.
- Vehicle frame (the sonar view): x to starboard, y forward, metres, origin at the sonar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .codec import spec

PI = math.pi
STAMP = dict(unit="s", lo=0.0)
METRES = dict(unit="m", lo=-1e7, hi=1e7)
ANGLE = dict(unit="rad", lo=-2 * PI, hi=2 * PI)


# --- instruments ------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, kw_only=True)
class SonarPing:
    """One multi-beam forward-looking sonar ping: the content of marine_acoustic_msgs'
    ProjectedSonarImage and of the Imagenex DeltaT's 83B record."""

    SCHEMA_VERSION = 1
    # The last beam angles found ascending (a sonar's are the same every ping), and the array
    # itself when nothing can change it (a decoder's, over bytes): that one needs no copy to compare.
    _ascending_angles = b""
    _ascending_array = None
    stamp_s: float = spec(**STAMP)
    ping_number: int = spec(lo=0, doc="increments by one per ping; gaps mean lost pings")
    intensities: np.ndarray = spec(dtype="u1", shape=(None, None), doc="beams × range bins, echo intensity 0-255")
    beam_angles_rad: np.ndarray = spec(dtype="<f4", shape=(None,), lo=-PI / 2, hi=PI / 2, unit="rad", repeats=True,
                                       doc="bearing of each beam, positive to starboard, ascending")
    range_resolution_m: float = spec(unit="m", lo=1e-4, hi=10.0, doc="range bin size")
    sound_speed_m_s: float = spec(unit="m/s", lo=1300.0, hi=1700.0)
    start_range_m: float = spec(0.0, unit="m", lo=0.0, hi=1000.0, doc="range of the first bin")
    frequency_hz: float = spec(260e3, unit="Hz", lo=0.0, hi=1e7)
    beam_width_rad: float = spec(-1.0, unit="rad", lo=-1.0, hi=PI / 2,
                                 doc="the head's horizontal beam width (-3 dB); -1: not known")

    def __post_init__(self):
        shape, angles = self.intensities.shape, self.beam_angles_rad
        n_beams = shape[0]
        if len(angles) != n_beams:
            raise ValueError(f"{len(angles)} beam angles for {n_beams} beams")
        if n_beams < 2 or shape[1] < 2:
            raise ValueError(f"a ping needs at least 2 beams and 2 bins, got {shape}")
        if angles is SonarPing._ascending_array:
            return
        key = angles.tobytes()  # (a tenth of the look at each angle)
        if key != SonarPing._ascending_angles:
            if np.count_nonzero(angles[1:] <= angles[:-1]):  # (.any() is twice as long)
                raise ValueError("beam angles must be strictly ascending")
            SonarPing._ascending_angles = key
        # Kept when over bytes of its own (numpy will not make such an array writeable), not
        # over a whole payload, which it would keep alive.
        base = angles.base
        if base.__class__ is bytes and len(base) == angles.nbytes:
            SonarPing._ascending_array = angles

    @property
    def max_range_m(self) -> float:
        return self.start_range_m + self.range_resolution_m * self.intensities.shape[1]


@dataclass(frozen=True, kw_only=True)
class Heading:
    """AHRS heading (the paper's psi_b source)."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    heading_rad: float = spec(**ANGLE)


@dataclass(frozen=True, kw_only=True)
class GpsFix:
    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    latitude_deg: float = spec(unit="deg", lo=-90.0, hi=90.0)
    longitude_deg: float = spec(unit="deg", lo=-180.0, hi=180.0)
    fix_quality: int = spec(1, lo=0, hi=9, doc="NMEA GGA quality: 0 none, 1 GPS, 2 DGPS, 4 RTK fixed")
    hdop: float = spec(1.0, lo=0.0, hi=100.0, doc="0: not reported")
    satellites: int = spec(-1, lo=-1, hi=255, doc="satellites used; -1: not reported")
    fix_mode: int = spec(0, lo=0, hi=3, doc="gpsd's: 0 unknown, 1 no fix, 2 2-D, 3 3-D")
    age_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e6, doc="how old the fix was when the adapter got it; -1: unknown")
    speed_m_s: float = spec(-1.0, unit="m/s", lo=-1.0, hi=1000.0, doc="speed over ground; -1: not reported")
    course_rad: float = spec(0.0, **ANGLE, doc="course over ground, true")
    sigma_m: float = spec(-1.0, unit="m", lo=-1.0, hi=1e4,
                          doc="1-sigma horizontal error per axis the receiver reports (NMEA GST); -1: not reported")


@dataclass(frozen=True, kw_only=True)
class AisReport:
    """Another vessel's AIS position report (ITU-R M.1371 messages 1-3, 18 and 19), as the
    boat's AIS receiver decoded it, with the size its static reports (5, 19, 24) gave."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP, doc="when the receiver got it, on this computer's clock")
    mmsi: int = spec(lo=1, hi=999_999_999)
    latitude_deg: float = spec(unit="deg", lo=-90.0, hi=90.0)
    longitude_deg: float = spec(unit="deg", lo=-180.0, hi=180.0)
    speed_m_s: float = spec(unit="m/s", lo=0.0, hi=60.0, doc="speed over ground")
    course_rad: float = spec(**ANGLE, doc="course over ground, true")
    length_m: float = spec(0.0, unit="m", lo=0.0, hi=1000.0, doc="0: not yet reported")
    beam_m: float = spec(0.0, unit="m", lo=0.0, hi=200.0, doc="0: not yet reported")
    ais_class: str = spec("A", choices=("A", "B"))


@dataclass(frozen=True, kw_only=True)
class CompressedFan:
    """The sonar fan image as JPEG: what crosses the radio to the shore instead of raw pings."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    ping_number: int = spec(lo=0)
    jpeg: bytes = spec(doc="JPEG of the 500x866 fan image, 6 cm per pixel, sonar at the bottom centre")
    resolution_m: float = spec(0.06, unit="m", lo=1e-4, hi=10.0)


# --- perception ---------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    """A segmented obstacle in the vehicle frame of its ping, with its protection zone.
    Circles have semi_axes_m == (r, r); ellipses are (major, minor) at orientation_rad
    (angle of the major axis from +y, clockwise)."""

    SCHEMA_VERSION = 1
    shape: str = spec(choices=("circle", "ellipse"))
    center_m: tuple[float, ...] = spec(unit="m", lo=-1000.0, hi=1000.0)
    semi_axes_m: tuple[float, ...] = spec(unit="m", lo=0.0, hi=1000.0)
    protection_semi_axes_m: tuple[float, ...] = spec(unit="m", lo=0.0, hi=1000.0)
    orientation_rad: float = spec(0.0, **ANGLE)
    area_px: int = spec(0, lo=0)
    mean_intensity: float = spec(0.0, lo=0.0, hi=255.0)
    extended: bool = spec(False, doc="a piece of an extended echo (a wall, a quay): its motion along the echo "
                                     "cannot be seen, so it is never taken for a moving vessel")
    at_edge: bool = spec(False, doc="reaches the sector's side edge: the rest of it may be out of view, so "
                                    "where its centre lies across the beam is not measured")

    def __post_init__(self):
        for name in ("center_m", "semi_axes_m", "protection_semi_axes_m"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be two finite numbers, got {v}")
        if min(self.semi_axes_m) < 0 or min(self.protection_semi_axes_m) < 0:
            raise ValueError("semi-axes must not be negative")


@dataclass(frozen=True, kw_only=True)
class Obstacles:
    """Segmentation output for one ping."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    ping_number: int = spec(lo=0)
    obstacles: list[Obstacle] = spec(factory=list)
    threshold: int = spec(0, lo=0, hi=255)
    process_time_ms: float = spec(0.0, unit="ms", lo=0.0)
    # the view the obstacles were found in, as the head that sent the ping sees it
    # (services/shared/fan.py view_of_ping): the planner plans in the same view
    view_max_range_m: float = spec(30.0, unit="m", lo=0.1, hi=1000.0, doc="the view's range")
    view_half_angle_rad: float = spec(math.radians(60.0), unit="rad", lo=0.01, hi=PI / 2,
                                      doc="half the view's sector")
    beam_width_rad: float = spec(-1.0, unit="rad", lo=-1.0, hi=PI / 2,
                                 doc="the head's horizontal beam width, from its ping; -1: not known")


@dataclass(frozen=True, eq=False, kw_only=True)
class Track:
    """An obstacle tracked across pings, world frame, with a constant-velocity estimate."""

    SCHEMA_VERSION = 1
    id: int = spec(lo=0, doc="stable across pings while the obstacle is tracked")
    x_m: float = spec(**METRES)
    y_m: float = spec(**METRES)
    vx_m_s: float = spec(unit="m/s", lo=-100.0, hi=100.0)
    vy_m_s: float = spec(unit="m/s", lo=-100.0, hi=100.0)
    covariance: np.ndarray = spec(dtype="<f8", shape=(4, 4), lo=-1e6, hi=1e6,
                                  doc="of (x, y, vx, vy), m and m/s")
    semi_axes_m: tuple[float, ...] = spec(unit="m", lo=0.0, hi=1000.0)
    protection_semi_axes_m: tuple[float, ...] = spec(unit="m", lo=0.0, hi=1000.0)
    hits: int = spec(lo=0, doc="pings it was seen in")
    misses: int = spec(0, lo=0, doc="pings in a row it should have been seen in and was not")
    moving: bool = spec(False, doc="confirmed, faster than the planner's threshold and three times its "
                                          "uncertainty, and moving against the rest of the scene")
    last_seen_s: float = spec(**STAMP)
    encounter: str = spec("", choices=("", "head_on", "crossing_give_way", "crossing_stand_on", "overtaking"),
                          doc="the rules of the road's situation with this vessel (COLREGs 13-15); empty: none")
    cpa_m: float = spec(-1.0, unit="m", lo=-1.0, hi=1e6,
                        doc="closest point of approach, centre to centre, for a moving track; -1: not moving")
    tcpa_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e6, doc="time to it (0: past); -1: not moving")
    mmsi: int = spec(0, lo=0, hi=999_999_999, doc="the vessel's AIS identity, when its reports feed the track; 0: none")


@dataclass(frozen=True, kw_only=True)
class Tracks:
    """Every track after one ping's obstacles (the planner's tracker)."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    ping_number: int = spec(lo=0)
    tracks: list[Track] = spec(factory=list)


# --- navigation -----------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PoseEstimate:
    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    x_m: float = spec(**METRES)
    y_m: float = spec(**METRES)
    heading_rad: float = spec(**ANGLE)
    source: str = spec(choices=("dead_reckoning", "gps"))
    gps_age_s: float = spec(-1.0, unit="s", lo=-1.0, doc="-1 while no fix has been used")
    sigma_m: float = spec(-1.0, unit="m", lo=-1.0, hi=1e4,
                          doc="1-sigma position uncertainty per axis (the Kalman filter's); -1: not estimated")


# Path.reason: why a plan is what it is; "" for a path to the goal. The planner makes them
# (services/planner/search.py, way.py, decide.py); guidance drives by them.
# No path:
START_BLOCKED = "start_blocked"  # the vehicle is inside a protection zone (paper Fig. 4c)
GOAL_BLOCKED = "goal_blocked"  # the goal (or its projection onto the view) is inside a zone
UNREACHABLE = "unreachable"  # zones wall the goal off from the vehicle
# Found paths that stop short of a blocked or walled-off goal, at the reachable free cell
# nearest to it (beyond the paper, which keeps the previous waypoints or stops).
APPROACH_BLOCKED = "approach_goal_blocked"
APPROACH_UNREACHABLE = "approach_unreachable"
# A found path out of a protection zone the vehicle is inside (leaving a berth next to a pile,
# or cut in while rounding one): the zones it is in shrunk to just short of it, never into the
# obstacle grown by the vehicle's radius (beyond the paper, where the vehicle keeps its
# previous waypoints; with none yet, at a berth, it would never move).
LEAVING_ZONE = "leaving_zone"
# A found path out of a moving vessel's way: the vehicle is where the vessel's zone will be
# within the horizon (beyond the paper: holding there, or creeping on to a goal beyond the
# vessel's track, it would be run down). It ends at the nearest place clear of that sweep.
CLEARING_WAY = "clearing_way"
# A found path to the goal through a passage the protection zones close but the obstacles
# leave room in: standing obstacles' zones narrowed to their least, taken only when the full
# zones put the goal out of reach (beyond the paper: a 7 m channel with a pile in it is closed
# by 2.5 m zones, and the boat held 10-17 m short of its goal).
NARROW_PASSAGE = "narrow_passage"
# A plan to take the way off (COLREGs rule 8(e)) for a vessel we must give way to when no
# path in view keeps the rules (astern of a vessel from abeam is outside the sonar's
# sector), and stopping keeps clear of it: its one waypoint is where the vehicle is.
GIVING_WAY = "giving_way"

# Path.mode: what guidance is to do with a plan's waypoints (the reason says why). The
# planner chooses it (services/planner/decide.py, mode_of).
TO_GOAL = "to_goal"  # track them to the goal: arriving there ends the mission
NARROW = "narrow"  # to the goal through a passage the full zones close: slowly all the way
ELSEWHERE = "elsewhere"  # to where they end, which is not the goal (out of a zone, short of a goal out of reach)
CLEAR_WAY = "clear_way"  # out of a moving vessel's way: at speed whatever is near; an arrival is undone
STOP = "stop"  # take the way off: no thrust until a plan goes on
KEEP = "keep"  # no path: go on with the waypoints held, as they were
MODES = (TO_GOAL, NARROW, ELSEWHERE, CLEAR_WAY, STOP, KEEP)


@dataclass(frozen=True, eq=False, kw_only=True)
class Path:
    """A planner result. `waypoints_world_m` are the waypoints to track; when no path was
    found they are the previous waypoints, re-published (paper §3 steps 12.4.1-12.4.2)."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP, doc="stamp of the ping planned on")
    ping_number: int = spec(lo=0)
    plan_id: int = spec(lo=0, doc="id of the plan whose waypoints these are")
    path_found: bool = spec()
    # not held to the reasons above on the wire: a newer planner may give one this decoder does not know
    reason: str = spec("", doc="no path: start_blocked, goal_blocked, unreachable; a path that stops short of "
                                "the goal: approach_goal_blocked, approach_unreachable; a path out of a protection "
                                "zone: leaving_zone; out of a moving vessel's way: clearing_way; through a passage the zones "
                                "close, with them narrowed: narrow_passage; the way taken off for a vessel: giving_way; "
                                "empty otherwise (a path to the goal)")
    mode: str = spec(TO_GOAL, choices=MODES, doc="what guidance is to do with the waypoints: to_goal, narrow, "
                                                 "elsewhere, clear_way, stop, or keep (no path: the ones held)")
    sonar_path_px: np.ndarray = spec(dtype="<i4", shape=(None, 2), lo=0, hi=100000,
                                     doc="A* path in the sonar view, (row, col) pixels; empty when no path")
    waypoints_world_m: np.ndarray = spec(dtype="<f8", shape=(None, 2), lo=-1e7, hi=1e7, unit="m")
    goal_view_px: tuple[int, ...] = spec((0, 0), lo=0, hi=100000, doc="the goal as planned for, (row, col)")
    pose_x_m: float = spec(0.0, **METRES, doc="pose the view was carried to the world with (eq. 5)")
    pose_y_m: float = spec(0.0, **METRES)
    pose_heading_rad: float = spec(0.0, **ANGLE)
    path_length_m: float = spec(0.0, unit="m", lo=0.0)
    plan_time_ms: float = spec(0.0, unit="ms", lo=0.0)
    expanded: int = spec(0, lo=0, doc="A* node expansions")
    goal_unreachable: bool = spec(False, doc="every plan for the planner's unreachable_after_s found the goal, in "
                                             "view, blocked or walled off")
    clearance_m: float = spec(-1.0, unit="m", lo=-1.0, hi=1e6,
                              doc="from the vehicle at the plan's pose to the nearest obstacle's edge, less the "
                                  "vehicle's radius; -1: no obstacle")


# --- control --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class GuidanceCommand:
    """Surge and heading references (paper eq. 7 and 9) with the angles they came from."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    surge_ref: int = spec(lo=-100, hi=100)
    head_ref: int = spec(lo=-100, hi=100, doc="positive turns to starboard")
    state: str = spec(choices=("waiting", "tracking", "holding", "arrived", "stale_pose", "stale_waypoints",
                               "stale_picture", "stopped", "goal_unreachable", "giving_way",
                                 "settling"),
                      doc="holding: at the end of a path that stops short of the goal; stale_picture: the latest "
                          "plan was made on a ping too old to be safe; goal_unreachable: holding there, the "
                          "planner having found the goal out of reach; giving_way: way taken off for a vessel "
                          "that has right of way, to be passed astern once it has crossed; settling: the thrust off at "
                          "the goal while an uncertain estimate averages at rest, to confirm the arrival")
    psi_rad: float = spec(0.0, **ANGLE, doc="eq. 2 deviation, bearing minus heading")
    psi_r_rad: float = spec(0.0, **ANGLE, doc="bearing of the active waypoint")
    heading_rad: float = spec(0.0, **ANGLE, doc="psi_b used")
    active_waypoint: int = spec(-1, lo=-1)
    waypoint_m: tuple[float, ...] = spec((0.0, 0.0), **METRES)
    distance_to_goal_m: float = spec(-1.0, lo=-1.0, unit="m")
    ping_number: int = spec(-1, lo=-1, doc="ping of the plan being followed (latency tracing)")
    slowed_for: str = spec("", choices=("", "lag", "clearance", "approach", "turn"),
                           doc="why the surge was scaled down: lag, the plan's picture is old; clearance, an "
                               "obstacle is near; approach, the final approach to the goal (or to where a path "
                               "short of it ends); turn, the waypoint is far off the bow")
    picture_age_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e6, doc="age of the ping the plan was made on")
    arrived_by: str = spec("", choices=("", "hit_radius", "slip_radius"),
                           doc="once arrived: within the hit radius, or getting farther within the slip radius")


@dataclass(frozen=True, kw_only=True)
class ThrustCommand:
    """Left/right thruster commands 0-255; 127 and 128 stop the propeller (paper §6.3)."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    left: int = spec(lo=0, hi=255)
    right: int = spec(lo=0, hi=255)
    neutral_reason: str = spec("", doc="why thrust is neutral: stale, shutdown, stopped; empty when driving")
    ping_number: int = spec(-1, lo=-1)


# --- mission and supervision ------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Mission:
    SCHEMA_VERSION = 1
    mission_id: str = spec()
    start_m: tuple[float, ...] = spec(**METRES)
    goal_m: tuple[float, ...] = spec(**METRES)
    surge_ref: int = spec(22, lo=-100, hi=100, doc="constant surge reference (eq. 7)")
    protection_radius_m: float = spec(3.5, unit="m", lo=0.0, hi=30.0)
    vehicle_radius_m: float = spec(0.5, unit="m", lo=0.0, hi=10.0)
    waypoint_spacing_m: float = spec(1.3, unit="m", lo=0.06, hi=30.0, doc="C of Fig. 3")
    waypoint_radius_m: float = spec(0.5, unit="m", lo=0.01, hi=30.0)
    replan_period_s: float = spec(1.6, unit="s", lo=0.0, hi=60.0, doc="0 re-plans on every ping")
    origin_lat_deg: float = spec(0.0, unit="deg", lo=-90.0, hi=90.0)
    origin_lon_deg: float = spec(0.0, unit="deg", lo=-180.0, hi=180.0)
    active: bool = spec(True, doc="false: stopped by a mission command; guidance holds until resumed")

    def __post_init__(self):
        for name in ("start_m", "goal_m"):
            v = getattr(self, name)
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be two finite numbers, got {v}")


@dataclass(frozen=True, kw_only=True)
class MissionCommand:
    """From the shore (the only thing its access control lets it put): a new goal, stop,
    resume."""

    SCHEMA_VERSION = 1
    command_id: str = spec(doc="echoed in the MissionAck")
    command: str = spec(choices=("goal", "stop", "resume"))
    goal_m: tuple[float, ...] = spec((), **METRES, doc="with command goal: the new goal, world frame")


@dataclass(frozen=True, kw_only=True)
class MissionAck:
    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    command_id: str = spec("", doc="empty when the command could not even be read")
    accepted: bool = spec()
    reason: str = spec("")
    mission_id: str = spec("", doc="the mission in force after the command")
    event: str = spec("", choices=("", "goal_unreachable", "goal_reachable"),
                      doc="an ack that answers no command (command_id empty): news of the mission")


@dataclass(frozen=True, kw_only=True)
class Status:
    """Heartbeat of a service: what it has seen and rejected."""

    SCHEMA_VERSION = 1
    service: str = spec()
    stamp_s: float = spec(**STAMP)
    state: str = spec(choices=("starting", "running", "stopping"))
    mission_id: str = spec("")
    received: dict[str, int] = spec(factory=dict, doc="messages decoded, by key")
    rejected: dict[str, int] = spec(factory=dict, doc="malformed payloads dropped, by key")
    overwritten: dict[str, int] = spec(factory=dict, doc="messages replaced by a newer one before use (latest-only)")
    published: int = spec(0, lo=0)
    last_error: str = spec("")
    detail: dict[str, float] = spec(factory=dict, doc="service-specific counters")
    instance: str = spec("", doc="the process's name when it is not the service's (a second sonar, say)")
    input_age_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e9,
                              doc="the oldest input acted on since the last status: the clock once it was handled, "
                                  "less its stamp (-1: none); what a service lags its sources by")
    max_input_age_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e9, doc="the same, since the service started")
    tick_late_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e9,
                              doc="a periodic service: the latest any tick ran after it was due since the last status "
                                  "(-1: no tick)")
    max_tick_late_s: float = spec(-1.0, unit="s", lo=-1.0, hi=1e9, doc="the same, since the service started")
    ticks_skipped: int = spec(0, lo=0, doc="ticks passed over, since the start, for falling more than five "
                                           "periods behind")


# --- simulation only (never read by a control service) --------------------------------------


@dataclass(frozen=True, kw_only=True)
class SimClock:
    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    running: bool = spec(True)


@dataclass(frozen=True, kw_only=True)
class TruthObstacle:
    SCHEMA_VERSION = 1
    x_m: float = spec(**METRES)
    y_m: float = spec(**METRES)
    radius_m: float = spec(unit="m", lo=0.0, hi=100.0)
    vx_m_s: float = spec(0.0, unit="m/s", lo=-100.0, hi=100.0)
    vy_m_s: float = spec(0.0, unit="m/s", lo=-100.0, hi=100.0)


@dataclass(frozen=True, kw_only=True)
class TruthWall:
    """A quay, pontoon or breakwater: a polyline of world points, solid within half its
    thickness; a closed one is a filled polygon."""

    SCHEMA_VERSION = 1
    points_m: np.ndarray = spec(dtype="<f8", shape=(None, 2), **METRES)
    thickness_m: float = spec(unit="m", lo=0.0, hi=1000.0)
    closed: bool = spec(False)


@dataclass(frozen=True, kw_only=True)
class Truth:
    """Ground truth of the simulated world: read by the simulated sonar and by evaluation."""

    SCHEMA_VERSION = 1
    stamp_s: float = spec(**STAMP)
    x_m: float = spec(**METRES)
    y_m: float = spec(**METRES)
    heading_rad: float = spec(**ANGLE)
    surge_m_s: float = spec(unit="m/s", lo=-100.0, hi=100.0)
    yaw_rate_rad_s: float = spec(unit="rad/s", lo=-100.0, hi=100.0)
    vehicle_radius_m: float = spec(unit="m", lo=0.0, hi=10.0)
    obstacles: list[TruthObstacle] = spec(factory=list)
    thrust_left: int = spec(128, lo=0, hi=255)
    thrust_right: int = spec(128, lo=0, hi=255)
    walls: list[TruthWall] = spec(factory=list)


@dataclass(frozen=True, kw_only=True)
class SimControl:
    SCHEMA_VERSION = 1
    command: str = spec(choices=("start",))
    mission_id: str = spec("")


ALL_MESSAGES = (SonarPing, Heading, GpsFix, AisReport, Obstacles, Tracks, PoseEstimate, Path, GuidanceCommand,
                ThrustCommand, CompressedFan, Mission, MissionCommand, MissionAck, Status, SimClock, Truth, SimControl)
