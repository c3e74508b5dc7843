"""monitor: subscribes to the bus and logs every frame to Rerun — the sonar fan with the
segmented obstacles, protection zones, A* path, range rings and the planner's state; the
world view and the chart (the harbour, the boat, its path, tracks and AIS vessels); time
series of heading, references, thrust, clearance and processing times; the planner's and
guidance's states. Writes an .rrd file cut into parts and bounded in total, streams to a
Rerun viewer, or both. Timelines use message stamps. The layout and colours are in layout.py."""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...schemas import keys as K
from ...schemas import messages as m
from ..shared.geodesy import local_to_latlon
from ..shared.evaluation import WallClearance, inoffensive_distance
from ..shared.fan import FanGeometry, ScanConverter
from ..shell.runtime import Service
from . import layout
from .chart import read_chart
from .layout import (ACTIVE_WP, ESTIMATE, GOAL, GRID, LAND, OBSTACLE, PATH, PREVIOUS_WP, PROTECTION, START,
                     STATE_TEXT, TIMELINE, VEHICLE, VESSEL)
from .rotation import Part, next_part, parts_of, should_rotate, to_drop

log = logging.getLogger("sonarnav")


def rgba_each(colours: list[int]) -> np.ndarray:
    """Colours, one an item (a list of 3 or 4 plain ints would be taken for one colour)."""
    return np.array(colours, dtype=np.uint32)


# The plots' values are sent a line at a time (Rerun's send_columns), at most this long (wall
# time) after they came or once this many wait: logged one by one, at 80 µs each, they would be
# a third of the monitor's work at a high --speed. A live viewer's plots lag by as much.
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
    # the harbour on the chart without the internet: a GeoJSON file of quays, pontoons, marks
    chart_path: str = ""
    plot_window_s: float = 0.0  # the plots show the whole run (0) or this many seconds to the cursor
    # the recording in parts: a new file past this size or age (0: no limit) ...
    part_max_mb: float = 500.0
    part_max_s: float = 3600.0
    # ... and the oldest parts deleted past this total size or age (0: no limit): a day of files
    keep_mb: float = 0.0
    keep_s: float = 86400.0

    def __post_init__(self):
        if not (self.recording_path or self.viewer_url):
            raise ValueError("set recording_path, viewer_url or both")
        if not (1 <= self.jpeg_quality <= 100):
            raise ValueError("jpeg_quality must be in 1..100")
        for name in ("plot_window_s", "part_max_mb", "part_max_s", "keep_mb", "keep_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be 0 (no limit) or more")
        if self.keep_mb and self.part_max_mb and self.keep_mb < self.part_max_mb:
            raise ValueError(f"keep_mb ({self.keep_mb:g}) must hold at least one part (part_max_mb, "
                             f"{self.part_max_mb:g})")


_UNIT_CIRCLE = np.column_stack([np.cos(np.linspace(0, 2 * math.pi, 48)), np.sin(np.linspace(0, 2 * math.pi, 48))])


def ellipse_outline(center, axes, orientation_rad) -> np.ndarray:
    """Outline of an ellipse in the vehicle frame (x starboard, y forward): 48 points of the
    unit circle, scaled and turned (one product: several obstacles a ping, ten pings a second)."""
    a, b = axes
    # major axis along (sin o, cos o), minor along (cos o, -sin o)
    ux, uy = math.sin(orientation_rad), math.cos(orientation_rad)
    return _UNIT_CIRCLE @ np.array([[a * ux, a * uy], [b * uy, -b * ux]]) + (center[0], center[1])


def wrap_deg(deg: float) -> float:
    """An angle in -180..180 degrees, as the heading panel's axis shows it."""
    return (deg + 180.0) % 360.0 - 180.0


def planner_state(path: m.Path) -> str:
    """What the planner is doing, in words, from its Path: the reason, or a path to the goal."""
    if not path.path_found:
        what = path.reason.replace("_", " ") if path.reason else "no path"
        return f"{what}: following the previous waypoints"
    return path.reason.replace("_", " ") if path.reason else "path to the goal"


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
    # It only records: under load the services that steer go first, and it catches up after.
    nice = 10
    # Nor does it need to be woken for each message: it takes what has come every 0.05 s
    # (some 250 messages at --speed 10), not one wake and pass of its loop each.
    wakes_on_message = False

    def __init__(self, params: MonitorParams, bus):
        super().__init__(params, bus)
        import rerun as rr

        self.rr = rr
        self.rec = rr.RecordingStream(params.application_id, recording_id=params.recording_id or None)
        self.viewer_sink = rr.GrpcSink(params.viewer_url) if params.viewer_url else None
        self.recording_path = ""
        self.part_opened_s = time.time()
        self.parts_dropped: list[str] = []
        self.mb_dropped = 0.0
        self.last_rotation_check = time.monotonic()
        # what is logged once (static): logged again at the head of each new part
        self.statics: dict[str, tuple] = {}
        self.mission: m.Mission | None = None
        self.geometry = FanGeometry()
        self.scan = ScanConverter(self.geometry)
        self._open_part()
        self.chart_error = ""
        if params.chart_path:
            try:
                self._log_chart(read_chart(params.chart_path))
            except ValueError as exc:  # the monitor records all the same, without the chart
                self.chart_error = str(exc)
                log.error("monitor: %s; the chart shows no harbour", exc)
        self.truth_every = 1.0 / params.truth_rate_hz
        self.last_truth = -math.inf
        self.wall_clearance = WallClearance()
        self.wall_outlines: list[np.ndarray] = []
        self.obstacles_logged: list | None = None  # what was last logged, to log it again only when it changes
        self.waypoint_logged: tuple | None = None
        self.planner_state: str | None = None
        self.guidance_state: str | None = None
        self.trail_truth: list[tuple[float, float]] = []
        self.trail_estimate: list[tuple[float, float]] = []
        self.last_trail = -math.inf
        self.logged = 0
        self.last_stamp = -math.inf
        self.last_fan_telemetry = -math.inf
        self.gps_track: list[tuple[float, float]] = []  # (lat, lon) of every fix, for the chart
        self.last_gps_track = -math.inf
        self.last_map_tracks = -math.inf
        self.stamp_s = 0.0  # the time of what is being logged
        self.plots: dict[str, tuple[list[float], list[float]]] = {}  # entity -> (times, values) not yet sent
        self.plots_waiting = 0
        self.plots_sent_at = time.monotonic()

    # -- the recording, in parts ----------------------------------------------------------------
    def _layout(self):
        mission = self.mission
        if mission is None:
            return layout.blueprint(plot_window_s=self.params.plot_window_s)
        return layout.blueprint(mission.start_m, mission.goal_m, self.params.plot_window_s)

    def _open_part(self) -> None:
        """Writes from now on to a new file (and the viewer, if any), headed by the layout and
        everything logged once, so each part opens on its own."""
        rr = self.rr
        sinks = []
        if self.params.recording_path:
            self.recording_path = next_part(self.params.recording_path)
            sinks.append(rr.FileSink(self.recording_path))
        if self.viewer_sink is not None:
            sinks.append(self.viewer_sink)
        self.rec.set_sinks(*sinks)
        self.part_opened_s = time.time()
        self.rec.send_blueprint(self._layout())
        if not self.statics:
            self._log_fixtures()
        else:
            for entity, archetypes in self.statics.items():
                self.rec.log(entity, *archetypes, static=True)
        self.obstacles_logged = None  # what is logged on change only is logged again
        self.waypoint_logged = None
        self.planner_state = self.guidance_state = None

    def _static(self, entity: str, *archetypes) -> None:
        self.statics[entity] = archetypes
        self.rec.log(entity, *archetypes, static=True)

    def _log_fixtures(self) -> None:
        """What every recording holds from its start: the axes, the legend, the plots' names
        and colours, the sonar view's rings and bearing marks."""
        rr = self.rr
        self._static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        self._static("legend", rr.TextDocument(layout.LEGEND, media_type="text/markdown"))
        for s in layout.SERIES.values():
            self._static(s.entity, rr.SeriesLines(colors=[s.color], widths=[s.width], names=[s.name]))
        self._log_grid()

    def _log_grid(self) -> None:
        """The sonar view's range rings and bearing marks, for the view it shows."""
        rr = self.rr
        rings, ring_labels = layout.range_rings(self.geometry)
        marks, mark_labels = layout.bearing_marks(self.geometry)
        self._static("sonar/fan/grid/rings", rr.LineStrips2D([self._px(r) for r in rings], colors=GRID, radii=0.6,
                                                             draw_order=5.0))
        self._static("sonar/fan/grid/bearings", rr.LineStrips2D([self._px(b) for b in marks], colors=GRID, radii=0.6,
                                                                draw_order=5.0))
        ring_at = self._px(np.array([(0.4, float(label.split()[0]) - 0.3) for label in ring_labels]))
        mark_at = self._px(np.array([b[1] * 0.97 for b in marks]))
        self._static("sonar/fan/grid/labels", rr.Points2D(np.vstack([ring_at, mark_at]), radii=0.5, colors=GRID,
                                                          labels=ring_labels + mark_labels, show_labels=True,
                                                          draw_order=6.0))

    def _rotate_if_due(self) -> None:
        """At most once a second: a full part is closed and a new one opened; parts past the
        total are deleted, and named in the status."""
        p = self.params
        if not self.recording_path or time.monotonic() - self.last_rotation_check < 1.0:
            return
        self.last_rotation_check = time.monotonic()
        now = time.time()
        try:
            size = os.path.getsize(self.recording_path)
        except OSError:
            size = 0  # not written yet
        if not should_rotate(size, self.part_opened_s, now, p.part_max_mb, p.part_max_s):
            return
        self._send_plots()
        self.rec.flush(timeout_sec=1.0)
        self._open_part()
        parts = []
        for path in parts_of(p.recording_path):
            try:
                st = os.stat(path)
            except OSError:
                continue
            parts.append(Part(path, st.st_size, st.st_mtime))
        for part in to_drop(parts, self.recording_path, now, p.keep_mb, p.keep_s):
            try:
                os.remove(part.path)
            except OSError as exc:
                log.warning("monitor: could not delete the old recording %s: %s", part.path, exc)
                continue
            self.parts_dropped.append(part.path)
            self.mb_dropped += part.size_bytes / 1e6
            log.info("monitor: deleted the old recording %s (%.0f MB) to stay within the kept total",
                     part.path, part.size_bytes / 1e6)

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
        self._rotate_if_due()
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

    def _take_view(self, msg: m.Obstacles) -> None:
        """The sonar view is the one the obstacles were found and planned in: the head's."""
        view = FanGeometry(msg.view_max_range_m, msg.view_half_angle_rad, self.geometry.resolution_m)
        if view != self.geometry:
            self.geometry, self.scan = view, ScanConverter(view)
            self._log_grid()

    def _log_perception_obstacles(self, msg: m.Obstacles):
        rr = self.rr
        self._time(msg.stamp_s)
        self._take_view(msg)
        obstacles = [self._px(ellipse_outline(o.center_m, o.semi_axes_m, o.orientation_rad)) for o in msg.obstacles]
        zones = [self._px(ellipse_outline(o.center_m, o.protection_semi_axes_m, o.orientation_rad))
                 for o in msg.obstacles]
        self.rec.log("sonar/fan/obstacles", rr.LineStrips2D(obstacles, colors=OBSTACLE, radii=1.5, draw_order=10.0))
        self.rec.log("sonar/fan/protection", rr.LineStrips2D(zones, colors=PROTECTION, radii=1.5))
        self._plot("plots/segmentation/obstacles", len(msg.obstacles))
        self._plot("plots/segmentation/time_ms", msg.process_time_ms)

    def _log_perception_tracks(self, msg: m.Tracks):
        """Each track where the tracker has it, ringed by its protection zone, with an arrow to
        where its velocity takes it in 10 s; vessels (moving tracks) in their own colour and
        named, piles unnamed (their labels would pile up into an unreadable cluster)."""
        rr = self.rr
        self._time(msg.stamp_s)
        tracks = msg.tracks
        pos = [(t.x_m, t.y_m) for t in tracks]
        colors = rgba_each([VESSEL if t.moving else OBSTACLE for t in tracks])
        labels = [f"#{t.id} vessel{' ' + t.encounter if t.encounter else ''}" if t.moving else "" for t in tracks]
        zones = [ellipse_outline((t.x_m, t.y_m), t.protection_semi_axes_m, 0.0) for t in tracks]
        self.rec.log("world/tracks", rr.Arrows3D(
            origins=self._w(pos) if pos else np.zeros((0, 3)),
            vectors=self._w([(10 * t.vx_m_s, 10 * t.vy_m_s) for t in tracks]) if pos else np.zeros((0, 3)),
            labels=labels, show_labels=any(labels), colors=colors))
        self.rec.log("world/tracks/zones", rr.LineStrips3D([self._w(z) for z in zones], colors=PROTECTION, radii=0.03))
        self._plot("plots/tracks/moving", sum(t.moving for t in tracks))
        # the chart is the slow overview: its tracks once a trajectory period (a ping's four
        # logs of tracks and zones would be a fifth of the monitor's work at --speed 10)
        if self.mission is not None and msg.stamp_s - self.last_map_tracks >= self.params.trajectory_every_s:
            self.last_map_tracks = msg.stamp_s
            self.rec.log("map/tracks", rr.GeoPoints(lat_lon=self._geo(pos) if pos else np.zeros((0, 2)),
                                                    radii=rr.Radius.ui_points(4.0), colors=colors))
            self.rec.log("map/tracks/zones", rr.GeoLineStrings(lat_lon=[self._geo(z) for z in zones], colors=PROTECTION,
                                                               radii=rr.Radius.ui_points(1.5)))

    def _log_planning_path(self, msg: m.Path):
        rr = self.rr
        self._time(msg.stamp_s)
        if msg.path_found:
            self.rec.log("sonar/fan/path", rr.LineStrips2D([msg.sonar_path_px[:, ::-1] + 0.5], colors=PATH, radii=1.5))
            self.rec.log("world/waypoints/current", rr.Points3D(self._w(msg.waypoints_world_m), colors=PATH, radii=0.15))
            self.rec.log("world/waypoints/previous", rr.Clear(recursive=False))
        else:
            self.rec.log("sonar/fan/path", rr.Clear(recursive=False))
            self.rec.log("world/waypoints/previous", rr.Points3D(self._w(msg.waypoints_world_m), colors=PREVIOUS_WP,
                                                                 radii=0.2))
        if self.mission is not None and len(msg.waypoints_world_m):  # the path on the chart, from the plan's pose
            line = np.vstack([[msg.pose_x_m, msg.pose_y_m], msg.waypoints_world_m])
            self.rec.log("map/path", rr.GeoLineStrings(lat_lon=[self._geo(line)], colors=PATH if msg.path_found
                                                       else PREVIOUS_WP, radii=rr.Radius.ui_points(2.0)))
        goal = np.array(msg.goal_view_px, dtype=float)[::-1] + 0.5
        self.rec.log("sonar/fan/goal", rr.Points2D([goal], colors=GOAL, radii=4, labels=["goal"], show_labels=True))
        state = planner_state(msg)
        self.rec.log("sonar/fan/state", rr.Points2D([(12.0, 24.0)], radii=0.5, colors=STATE_TEXT,
                                                    labels=[f"planner: {state}"], show_labels=True, draw_order=20.0))
        if state != self.planner_state:
            self.planner_state = state
            self.rec.log("states/planner", rr.StateChange(state=state))
        self._plot("plots/planner/time_ms", msg.plan_time_ms)
        self._plot("plots/planner/path_length_m", msg.path_length_m)
        if msg.clearance_m >= 0:
            self._plot("plots/planner/clearance_m", msg.clearance_m)

    def _log_mission_ack(self, msg: m.MissionAck):
        self._time(msg.stamp_s)
        level = "INFO" if msg.accepted and msg.event != "goal_unreachable" else "WARN"
        what = msg.event or ("accepted" if msg.accepted else "refused")
        self.rec.log("log/mission", self.rr.TextLog(f"{what}: {msg.reason}" if msg.reason else what, level=level))

    # -- the world -----------------------------------------------------------------------------
    def _log_mission_current(self, msg: m.Mission):
        rr = self.rr
        first = self.mission is None or (msg.start_m, msg.goal_m) != (self.mission.start_m, self.mission.goal_m)
        self.mission = msg
        self._static("world/goal", rr.Points3D(self._w(msg.goal_m), colors=GOAL, radii=msg.waypoint_radius_m,
                                               labels=["goal"]))
        self._static("world/start", rr.Points3D(self._w(msg.start_m), colors=START, radii=0.2, labels=["start"]))
        self._static("map/goal", rr.GeoPoints(lat_lon=self._geo(msg.goal_m), radii=msg.waypoint_radius_m, colors=GOAL))
        self._static("map/start", rr.GeoPoints(lat_lon=self._geo(msg.start_m), radii=rr.Radius.ui_points(5.0),
                                               colors=START))
        if first:  # the world view's camera over this run
            self.rec.send_blueprint(self._layout())

    # -- the chart (Rerun's map view: WGS 84 latitude, longitude) ------------------------------
    def _geo(self, xy) -> np.ndarray:
        """World-frame points (m about the mission's origin) as (lat, lon)."""
        o = self.mission
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(local_to_latlon(xy[:, 0], xy[:, 1], o.origin_lat_deg, o.origin_lon_deg))

    def _log_chart(self, chart) -> None:
        """The operator's chart of the harbour, drawn once."""
        rr = self.rr
        if chart.lines:
            self._static("map/chart/lines", rr.GeoLineStrings(lat_lon=chart.lines, colors=LAND,
                                                              radii=rr.Radius.ui_points(2.5)))
        if chart.points:
            self._static("map/chart/marks", rr.GeoPoints(lat_lon=chart.points, colors=LAND,
                                                         radii=rr.Radius.ui_points(4.0)),
                         rr.AnyValues(name=chart.point_labels))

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
                                                        radii=rr.Radius.ui_points(5.0), colors=VESSEL),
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
        # walls stand still: drawn once, as thick as they are; on the chart (the harbour, offline)
        # once the mission gives it an origin
        if msg.walls and "world/walls" not in self.statics:
            self.wall_outlines = [np.vstack([w.points_m, w.points_m[:1]]) if w.closed else w.points_m
                                  for w in msg.walls]
            self._static("world/walls", rr.LineStrips3D([self._w(o) for o in self.wall_outlines], colors=LAND,
                                                        radii=[w.thickness_m / 2 for w in msg.walls]))
        if self.wall_outlines and self.mission is not None and "map/walls" not in self.statics:
            self._static("map/walls", rr.GeoLineStrings(lat_lon=[self._geo(o) for o in self.wall_outlines],
                                                        colors=LAND, radii=rr.Radius.ui_points(2.5)))
        if msg.obstacles or msg.walls:
            ids = [inoffensive_distance(pos, msg.vehicle_radius_m, (o.x_m, o.y_m), o.radius_m) for o in msg.obstacles]
            self._plot("plots/inoffensive_distance_m", min(ids + [self.wall_clearance(msg)]))
        self._plot("plots/heading/truth_deg", wrap_deg(math.degrees(msg.heading_rad)))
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
        self._plot("plots/heading/psi_b_deg", wrap_deg(math.degrees(msg.heading_rad)))
        self._plot("plots/heading/psi_r_deg", wrap_deg(math.degrees(msg.psi_r_rad)))
        self._plot("plots/guidance/head_ref", msg.head_ref)
        self._plot("plots/guidance/surge_ref", msg.surge_ref)
        if msg.state != self.guidance_state:
            self.guidance_state = msg.state
            self.rec.log("states/guidance", rr.StateChange(state=msg.state.replace("_", " ")))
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
        """Counters (the status carries numbers; the log names the files and the chart's fault)."""
        detail = {"logged": self.logged, "recording_parts_dropped": len(self.parts_dropped),
                  "recording_mb_dropped": self.mb_dropped}
        if self.params.chart_path:
            detail["chart_ok"] = 0.0 if self.chart_error else 1.0
        return detail


# It hears what it logs, and no more: a message it has no use for costs its receive all the
# same (the heading alone, some 240 a wall second at --speed 10).
Monitor.subscribes = tuple(k for k in K.TOPICS if hasattr(Monitor, _logger_name(k)))
