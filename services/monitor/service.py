"""monitor: subscribes to the bus and logs every frame to Rerun — the sonar fan with the
segmented obstacles, protection zones and A* path; the world map; time series of heading,
psi_r, HeadRef, thrust and the inoffensive distance (eq. 12, from the simulator's truth).
Writes an .rrd file, streams to a Rerun viewer, or both. Timelines use message stamps."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...schemas import keys as K
from ...schemas import messages as m
from ..estimator.core import local_to_latlon
from ..evaluation import WallClearance, inoffensive_distance
from ..fan import FanGeometry, ScanConverter
from ..runtime import Service

log = logging.getLogger("sonarnav")

TIMELINE = "sim_time"


def rgba(r: int, g: int, b: int) -> int:
    """A colour packed as 0xRRGGBBAA, which Rerun takes as it is (a tuple it converts on each
    call: 70 µs)."""
    return (r << 24) | (g << 16) | (b << 8) | 0xFF


def rgba_each(colours: list[int]) -> np.ndarray:
    """Colours, one an item (a list of 3 or 4 plain ints would be taken for one colour)."""
    return np.array(colours, dtype=np.uint32)


CURRENT_WP = rgba(255, 220, 0)
PREVIOUS_WP = rgba(255, 0, 255)
OBSTACLE = rgba(230, 40, 40)
PROTECTION = rgba(120, 230, 120)
VEHICLE = rgba(40, 120, 255)
ESTIMATE = rgba(0, 200, 200)
AIS = rgba(255, 140, 0)  # other vessels, where their AIS reports put them
GOAL = rgba(0, 255, 0)
START = rgba(200, 200, 200)
ACTIVE_WP = rgba(255, 128, 0)
# The plots' values are sent a line at a time (Rerun's send_columns), at most this long (wall
# time) after they came or once this many wait: logged one by one, at 80 µs each, they were a
# third of the monitor's work at a high --speed. A live viewer's plots lag by as much.
PLOTS_EVERY_S = 0.25
PLOTS_AT_MOST = 1000


@dataclass(frozen=True)
class MonitorParams:
    recording_path: str = "recording.rrd"  # .rrd file to write; empty: none (then viewer_url is needed)
    viewer_url: str = ""  # e.g. rerun+http://127.0.0.1:9876/proxy; empty: none
    application_id: str = "sonarnav"
    recording_id: str = ""
    jpeg_quality: int = 80
    truth_rate_hz: float = 10.0  # truth arrives every simulation step (up to --speed 5); log it at this rate
    trajectory_every_s: float = 1.0
    wall_clock_stamps: bool = False  # stamps are UNIX time (a boat) rather than simulated seconds
    # on the boat: also publish the fan as JPEG on telemetry/sonar/fan at this rate, for the
    # shore across the radio (0: off)
    fan_telemetry_hz: float = 0.0
    # on the shore: show the boat's JPEG fan images (telemetry/sonar/fan), not raw pings
    remote: bool = False

    def __post_init__(self):
        if not (self.recording_path or self.viewer_url):
            raise ValueError("set recording_path, viewer_url or both")
        if not (1 <= self.jpeg_quality <= 100):
            raise ValueError("jpeg_quality must be in 1..100")


def free_path(path: str) -> str:
    """`path`, or path-1, path-2 ... if it exists: a restarted monitor keeps what came before."""
    p = Path(path)
    n = 0
    while p.exists():
        n += 1
        p = Path(path).with_name(f"{Path(path).stem}-{n}{Path(path).suffix}")
    return str(p)


def blueprint():
    """The default layout: the sonar view, the world map, and the time series."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial2DView(origin="sonar/fan", name="sonar view"),
                         rrb.Tabs(rrb.Spatial3DView(origin="world", name="world (X east, Y north)"),
                                  rrb.MapView(origin="map", name="chart (GPS track, goal, tracked obstacles)"))),
            rrb.Vertical(rrb.TimeSeriesView(origin="plots/heading", name="heading ψ_b, ψ_r (deg)"),
                         rrb.TimeSeriesView(origin="plots/guidance", name="HeadRef, SurgeRef"),
                         rrb.TimeSeriesView(origin="plots/thrust", name="thrust commands"),
                         rrb.TimeSeriesView(origin="plots", contents=["plots/inoffensive_distance_m"],
                                            name="inoffensive distance (m)"),
                         rrb.TimeSeriesView(origin="plots/planner", name="planner")),
            column_shares=[3, 2]),
        collapse_panels=False)


_UNIT_CIRCLE = np.column_stack([np.cos(np.linspace(0, 2 * math.pi, 48)), np.sin(np.linspace(0, 2 * math.pi, 48))])


def ellipse_outline(center, axes, orientation_rad) -> np.ndarray:
    """Outline of an ellipse in the vehicle frame (x starboard, y forward): 48 points of the
    unit circle, scaled and turned (one product: several obstacles a ping, ten pings a second)."""
    a, b = axes
    # major axis along (sin o, cos o), minor along (cos o, -sin o)
    ux, uy = math.sin(orientation_rad), math.cos(orientation_rad)
    return _UNIT_CIRCLE @ np.array([[a * ux, a * uy], [b * uy, -b * ux]]) + (center[0], center[1])


def _logger_name(key: str) -> str:
    """The monitor's method that logs a key's messages: `_log_` and the key, `/` as `_`."""
    return "_log_" + key.replace("/", "_")


class Monitor(Service):
    name = "monitor"
    Params = MonitorParams
    publishes = ("telemetry/sonar/fan",)
    keep_all = True  # every frame is recorded, not just the latest
    # A backlog of some seconds at a high --speed (a tenth of the messages are pings of 60 kB:
    # some 60 MB when full), which `sonarnav sim` waits for at the end of a run; beyond it,
    # the oldest are dropped, and the status counts them.
    queue_capacity = 10000
    # It only records: under load the services that steer go first, and it catches up after
    # (at --speed 10 on 2 cores, 6 of 6 runs kept up so against 5 of 6, the oldest input acted
    # on 0.60-0.88 s against 0.64-1.40 s, nothing lost from the recordings).
    nice = 10
    # Nor does it need to be woken for each message: it takes what has come every 0.05 s
    # (some 250 messages at --speed 10), not one wake and pass of its loop each.
    wakes_on_message = False

    def __init__(self, params: MonitorParams, bus):
        super().__init__(params, bus)
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream(params.application_id, recording_id=params.recording_id or None)
        sinks = []
        if params.recording_path:
            self.recording_path = free_path(params.recording_path)
            sinks.append(rr.FileSink(self.recording_path))
        if params.viewer_url:
            sinks.append(rr.GrpcSink(params.viewer_url))
        self.rec.set_sinks(*sinks)
        self.rec.send_blueprint(blueprint())
        self.geometry = FanGeometry()
        self.scan = ScanConverter(self.geometry)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.truth_every = 1.0 / params.truth_rate_hz
        self.last_truth = -math.inf
        self.wall_clearance = WallClearance()
        self.walls_logged = False
        self.obstacles_logged: list | None = None  # what was last logged, to log it again only when it changes
        self.waypoint_logged: tuple | None = None
        self.trail_truth: list[tuple[float, float]] = []
        self.trail_estimate: list[tuple[float, float]] = []
        self.last_trail = -math.inf
        self.logged = 0
        self.last_stamp = -math.inf
        self.last_fan_telemetry = -math.inf
        self.gps_track: list[tuple[float, float]] = []  # (lat, lon) of every fix, for the chart
        self.last_gps_track = -math.inf
        self.stamp_s = 0.0  # the time of what is being logged
        self.plots: dict[str, tuple[list[float], list[float]]] = {}  # entity -> (times, values) not yet sent
        self.plots_waiting = 0
        self.plots_sent_at = time.monotonic()

    # -- helpers -----------------------------------------------------------------------------
    def _time(self, stamp_s: float) -> None:
        if self.params.wall_clock_stamps:
            self.rec.set_time(TIMELINE, timestamp=stamp_s)
        else:
            self.rec.set_time(TIMELINE, duration=stamp_s)
        self.stamp_s = stamp_s
        self.last_stamp = max(self.last_stamp, stamp_s)

    def _plot(self, entity: str, value: float) -> None:
        """A plot's value at the time being logged, sent with the others of its line later."""
        times, values = self.plots.setdefault(entity, ([], []))
        times.append(self.stamp_s)
        values.append(float(value))
        self.plots_waiting += 1

    def _send_plots(self) -> None:
        rr = self.rr
        clock, unit = ("timestamp", "datetime64[ns]") if self.params.wall_clock_stamps else ("duration", "timedelta64[ns]")
        for entity, (times, values) in self.plots.items():
            if times:
                # nanoseconds, rounded as set_time rounds them, in one array: rerun converts a
                # list value by value in Python (430 us for 60 values, against 90)
                ns = np.round(np.asarray(times) * 1e9).astype(np.int64).astype(unit)
                self.rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, **{clock: ns})],
                                      columns=rr.Scalars.columns(scalars=np.asarray(values)))
        self.plots = {}
        self.plots_waiting = 0
        self.plots_sent_at = time.monotonic()

    def poll(self, now):
        if self.plots_waiting and (self.plots_waiting >= PLOTS_AT_MOST
                                   or time.monotonic() - self.plots_sent_at >= PLOTS_EVERY_S):
            self._send_plots()

    def _px(self, xy_vehicle: np.ndarray) -> np.ndarray:
        """Vehicle-frame points to Rerun image coordinates (x = column, y = row, continuous)."""
        rc = self.geometry.vehicle_to_pixel(xy_vehicle) + 0.5
        return rc[..., ::-1]

    def _w(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([xy, np.zeros(len(xy))])

    def on_message(self, suffix, msg, now):
        handler = getattr(self, _logger_name(suffix), None)
        if handler is None:
            return
        try:
            handler(msg)
            self.logged += 1
        except Exception as exc:  # a logging failure must never stop the monitor
            log.warning("monitor: could not log %s: %s", suffix, exc)

    # -- the sonar view ------------------------------------------------------------------------
    def _log_sensors_sonar_ping(self, msg: m.SonarPing):
        import cv2

        if self.params.remote:
            return  # the shore shows the boat's JPEG images
        self._time(msg.stamp_s)
        fan = self.scan(msg.intensities, msg.beam_angles_rad, msg.start_range_m, msg.range_resolution_m)
        ok, jpeg = cv2.imencode(".jpg", fan, [cv2.IMWRITE_JPEG_QUALITY, self.params.jpeg_quality])
        jpeg = jpeg.tobytes()
        self._log_fan(jpeg, msg.ping_number)
        hz = self.params.fan_telemetry_hz
        if hz > 0 and msg.stamp_s - self.last_fan_telemetry >= 1.0 / hz - 1e-9:
            self.last_fan_telemetry = msg.stamp_s
            self.bus.publish("telemetry/sonar/fan", m.CompressedFan(stamp_s=msg.stamp_s, ping_number=msg.ping_number,
                                                                    jpeg=jpeg, resolution_m=self.geometry.resolution_m))

    def _log_fan(self, jpeg: bytes, ping_number: int) -> None:
        rr = self.rr
        self.rec.log("sonar/fan", rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
        self._plot("sonar/ping_number", ping_number)

    def _log_telemetry_sonar_fan(self, msg: m.CompressedFan):
        if self.params.remote:
            self._time(msg.stamp_s)
            self._log_fan(msg.jpeg, msg.ping_number)

    def _log_perception_obstacles(self, msg: m.Obstacles):
        rr = self.rr
        self._time(msg.stamp_s)
        obstacles = [self._px(ellipse_outline(o.center_m, o.semi_axes_m, o.orientation_rad)) for o in msg.obstacles]
        zones = [self._px(ellipse_outline(o.center_m, o.protection_semi_axes_m, o.orientation_rad))
                 for o in msg.obstacles]
        self.rec.log("sonar/fan/obstacles", rr.LineStrips2D(obstacles, colors=OBSTACLE, radii=1.5))
        self.rec.log("sonar/fan/protection", rr.LineStrips2D(zones, colors=PROTECTION, radii=1.5))
        self._plot("plots/segmentation/obstacles", len(msg.obstacles))
        self._plot("plots/segmentation/time_ms", msg.process_time_ms)

    def _log_perception_tracks(self, msg: m.Tracks):
        """Each track where the tracker has it, with its id, and an arrow to where its
        velocity takes it in 10 s (moving tracks in the obstacle colour)."""
        rr = self.rr
        self._time(msg.stamp_s)
        pos = [(t.x_m, t.y_m) for t in msg.tracks]
        self.rec.log("world/tracks", rr.Arrows3D(
            origins=self._w(pos) if pos else np.zeros((0, 3)),
            vectors=self._w([(10 * t.vx_m_s, 10 * t.vy_m_s) for t in msg.tracks]) if pos else np.zeros((0, 3)),
            labels=[f"#{t.id}{' moving' if t.moving else ''}{' ' + t.encounter if t.encounter else ''}"
                    for t in msg.tracks],
            colors=rgba_each([OBSTACLE if t.moving else ESTIMATE for t in msg.tracks])))
        self._plot("plots/tracks/moving", sum(t.moving for t in msg.tracks))
        if self.mission is not None:
            self.rec.log("map/obstacles", rr.GeoPoints(
                lat_lon=self._geo(pos) if pos else np.zeros((0, 2)),
                radii=[max(t.protection_semi_axes_m) for t in msg.tracks],
                colors=rgba_each([OBSTACLE if t.moving else PROTECTION for t in msg.tracks])))

    def _log_planning_path(self, msg: m.Path):
        rr = self.rr
        self._time(msg.stamp_s)
        if msg.path_found:
            self.rec.log("sonar/fan/path", rr.LineStrips2D([msg.sonar_path_px[:, ::-1] + 0.5], colors=CURRENT_WP,
                                                           radii=1.5))
            self.rec.log("world/waypoints/current", rr.Points3D(self._w(msg.waypoints_world_m), colors=CURRENT_WP,
                                                                radii=0.15))
            self.rec.log("world/waypoints/previous", rr.Clear(recursive=False))
        else:
            self.rec.log("sonar/fan/path", rr.Clear(recursive=False))
            self.rec.log("world/waypoints/previous", rr.Points3D(self._w(msg.waypoints_world_m), colors=PREVIOUS_WP,
                                                                 radii=0.2))
        goal = np.array(msg.goal_view_px, dtype=float)[::-1] + 0.5
        self.rec.log("sonar/fan/goal", rr.Points2D([goal], colors=GOAL, radii=4))
        self._plot("plots/planner/path_found", 1.0 if msg.path_found else 0.0)
        self._plot("plots/planner/time_ms", msg.plan_time_ms)
        self._plot("plots/planner/path_length_m", msg.path_length_m)

    def _log_mission_ack(self, msg: m.MissionAck):
        self._time(msg.stamp_s)
        level = "INFO" if msg.accepted and msg.event != "goal_unreachable" else "WARN"
        what = msg.event or ("accepted" if msg.accepted else "refused")
        self.rec.log("log/mission", self.rr.TextLog(f"{what}: {msg.reason}" if msg.reason else what, level=level))

    # -- the world -----------------------------------------------------------------------------
    def _log_mission_current(self, msg: m.Mission):
        rr = self.rr
        self.rec.log("world/goal", rr.Points3D(self._w(msg.goal_m), colors=GOAL, radii=msg.waypoint_radius_m,
                                              labels=["goal"]), static=True)
        self.rec.log("world/start", rr.Points3D(self._w(msg.start_m), colors=START, radii=0.2,
                                               labels=["start"]), static=True)
        self.mission = msg
        self.rec.log("map/goal", rr.GeoPoints(lat_lon=self._geo(msg.goal_m), radii=msg.waypoint_radius_m,
                                              colors=GOAL), static=True)
        self.rec.log("map/start", rr.GeoPoints(lat_lon=self._geo(msg.start_m), radii=rr.Radius.ui_points(5.0),
                                               colors=START), static=True)

    # -- the chart (Rerun's map view: WGS 84 latitude, longitude) ------------------------------
    def _geo(self, xy) -> np.ndarray:
        """World-frame points (m about the mission's origin) as (lat, lon)."""
        o = self.mission
        return np.array([local_to_latlon(x, y, o.origin_lat_deg, o.origin_lon_deg)
                         for x, y in np.asarray(xy, dtype=float).reshape(-1, 2)])

    def _log_sensors_gps_fix(self, msg: m.GpsFix):
        rr = self.rr
        self._time(msg.stamp_s)
        self.rec.log("map/vehicle/gps", rr.GeoPoints(lat_lon=[(msg.latitude_deg, msg.longitude_deg)],
                                                     radii=rr.Radius.ui_points(6.0), colors=VEHICLE))
        self._plot("plots/gps/hdop", msg.hdop)
        self.gps_track.append((msg.latitude_deg, msg.longitude_deg))
        if msg.stamp_s - self.last_gps_track >= self.params.trajectory_every_s:
            self.last_gps_track = msg.stamp_s
            self.rec.log("map/vehicle/gps_track", rr.GeoLineStrings(lat_lon=[self.gps_track], colors=VEHICLE,
                                                                    radii=rr.Radius.ui_points(2.0)))

    def _log_sensors_ais_report(self, msg: m.AisReport):
        rr = self.rr
        self._time(msg.stamp_s)
        # on the chart, where the vessel says it is, with its identity and speed
        self.rec.log(f"map/ais/{msg.mmsi}", rr.GeoPoints(lat_lon=[(msg.latitude_deg, msg.longitude_deg)],
                                                        radii=rr.Radius.ui_points(5.0), colors=AIS),
                     rr.AnyValues(speed_m_s=msg.speed_m_s, course_deg=math.degrees(msg.course_rad) % 360.0,
                                  length_m=msg.length_m, ais_class=msg.ais_class))

    def _log_sim_truth(self, msg: m.Truth):
        rr = self.rr
        if msg.stamp_s - self.last_truth < self.truth_every - 1e-9:
            return
        self.last_truth = msg.stamp_s
        self._time(msg.stamp_s)
        pos = (msg.x_m, msg.y_m)
        self.rec.log("world/vehicle/truth", rr.Points3D(self._w(pos), colors=VEHICLE, radii=msg.vehicle_radius_m))
        obstacles = [(o.x_m, o.y_m, o.radius_m) for o in msg.obstacles]
        if obstacles != self.obstacles_logged:  # piles stand still: logged again only when one moves
            self.obstacles_logged = obstacles
            circles = [self._w(ellipse_outline((x, y), (r, r), 0.0)) for x, y, r in obstacles]
            self.rec.log("world/obstacles", rr.LineStrips3D(circles, colors=OBSTACLE, radii=0.03))
        if msg.walls and not self.walls_logged:  # walls stand still: drawn once, as thick as they are
            self.walls_logged = True
            lines = [self._w(np.vstack([w.points_m, w.points_m[:1]]) if w.closed else w.points_m) for w in msg.walls]
            self.rec.log("world/walls", rr.LineStrips3D(lines, colors=OBSTACLE,
                                                        radii=[w.thickness_m / 2 for w in msg.walls]), static=True)
        if msg.obstacles or msg.walls:
            ids = [inoffensive_distance(pos, msg.vehicle_radius_m, (o.x_m, o.y_m), o.radius_m) for o in msg.obstacles]
            self._plot("plots/inoffensive_distance_m", min(ids + [self.wall_clearance(msg)]))
        self._plot("plots/heading/truth_deg", math.degrees(msg.heading_rad))
        self._plot("plots/speed_m_s", msg.surge_m_s)
        self.trail_truth.append(pos)
        if msg.stamp_s - self.last_trail >= self.params.trajectory_every_s:
            self.last_trail = msg.stamp_s
            self.rec.log("world/trajectory/truth", rr.LineStrips3D([self._w(self.trail_truth)], colors=VEHICLE,
                                                                    radii=0.04))
            if self.trail_estimate:
                self.rec.log("world/trajectory/estimate", rr.LineStrips3D([self._w(self.trail_estimate)],
                                                                          colors=ESTIMATE, radii=0.03))

    def _log_nav_pose(self, msg: m.PoseEstimate):
        rr = self.rr
        self._time(msg.stamp_s)
        self.rec.log("world/vehicle/estimate", rr.Points3D(self._w((msg.x_m, msg.y_m)), colors=ESTIMATE, radii=0.1))
        if self.mission is not None:
            self.rec.log("map/vehicle/estimate", rr.GeoPoints(lat_lon=self._geo((msg.x_m, msg.y_m)),
                                                              radii=rr.Radius.ui_points(4.0), colors=ESTIMATE))
        self.trail_estimate.append((msg.x_m, msg.y_m))

    def _log_control_guidance(self, msg: m.GuidanceCommand):
        rr = self.rr
        self._time(msg.stamp_s)
        self._plot("plots/heading/psi_b_deg", math.degrees(msg.heading_rad))
        self._plot("plots/heading/psi_r_deg", math.degrees(msg.psi_r_rad))
        self._plot("plots/guidance/head_ref", msg.head_ref)
        self._plot("plots/guidance/surge_ref", msg.surge_ref)
        if msg.active_waypoint >= 0 and msg.waypoint_m != self.waypoint_logged:  # (it stays in view till the next)
            self.waypoint_logged = msg.waypoint_m
            self.rec.log("world/waypoints/active", rr.Points3D(self._w(msg.waypoint_m), colors=ACTIVE_WP,
                                                               radii=0.25))

    def _log_control_thrust(self, msg: m.ThrustCommand):
        self._time(msg.stamp_s)
        self._plot("plots/thrust/left", msg.left)
        self._plot("plots/thrust/right", msg.right)

    def shutdown(self, now):
        self._send_plots()
        self.rec.flush(timeout_sec=1.0)  # what it can within the 2 s a service has to stop
        self.rec.disconnect()

    def detail(self):
        return {"logged": self.logged}


# It hears what it logs, and no more: a message it has no use for costs its receive all the
# same (the heading alone, some 240 a wall second at --speed 10).
Monitor.subscribes = tuple(k for k in K.TOPICS if hasattr(Monitor, _logger_name(k)))
