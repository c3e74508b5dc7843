"""What the shore sees, decided once: the colours (one meaning in every view), the legend
that says so, the viewer's layout (Rerun blueprint), and the sonar view's range rings and
bearing marks. No transport and no clock: Rerun's blueprint module, imported only to build
the layout."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..shared.fan import FanGeometry

TIMELINE = "sim_time"


def rgba(r: int, g: int, b: int, a: int = 0xFF) -> int:
    """A colour packed as 0xRRGGBBAA, which Rerun takes as it is (a tuple it converts on each
    call: 70 µs)."""
    return (r << 24) | (g << 16) | (b << 8) | a


def rgb_of(colour: int) -> tuple[int, int, int]:
    """(r, g, b) of a packed colour, as a screenshot holds it."""
    return (colour >> 24) & 255, (colour >> 16) & 255, (colour >> 8) & 255


# One colour, one meaning, in the sonar view, the world view and the chart.
OBSTACLE = rgba(230, 40, 40)  # an obstacle: seen, tracked, or (in simulation) the truth
PROTECTION = rgba(120, 230, 120)  # the protection zone the planner keeps out of
VESSEL = rgba(255, 140, 0)  # a moving vessel, tracked by the sonar or reported by AIS
VEHICLE = rgba(40, 120, 255)  # our boat (the truth in simulation, the GPS on a boat)
ESTIMATE = rgba(0, 200, 200)  # our boat where the estimator puts it
PATH = rgba(255, 220, 0)  # the A* path and its current waypoints
PREVIOUS_WP = rgba(255, 0, 255)  # the previous waypoints, kept while no path is found
ACTIVE_WP = rgba(255, 128, 0)
GOAL = rgba(170, 80, 255)
START = rgba(200, 200, 200)
LAND = rgba(110, 80, 50)  # quays, pontoons and walls: the chart's harbour
GRID = rgba(255, 255, 255, 0x60)  # range rings and bearing marks over the sonar image
STATE_TEXT = rgba(255, 255, 255)

LEGEND = """\
| colour | what it is |
|---|---|
| red | an obstacle (in the sonar view: segmented; world and chart: tracked or, in simulation, the truth) |
| light green | its protection zone, which the planner keeps out of |
| orange | a moving vessel (a sonar track or an AIS report), its arrow where it will be in 10 s |
| blue | our boat (world: the simulator's truth; chart: the GPS fix and track) |
| cyan | our boat where the estimator puts it |
| yellow | the A* path and its waypoints; magenta: the previous waypoints, kept while no path exists |
| purple | the goal; grey: the start |
| brown | quays, pontoons and walls (the scenario's walls, or the chart file on a boat) |

The sonar view's rings are every 5 m of range, its marks every 30° of bearing; the line
written at its top is the planner's state. The chart's background map needs the internet;
offline it is white, and the harbour is drawn from the scenario's walls or the chart file
(`chart_path`, GeoJSON).
"""


@dataclass(frozen=True)
class Series:
    """A plot line: its entity under plots/, its name with its unit, and its colour."""

    entity: str
    name: str
    color: int
    width: float = 1.5


# One quantity per panel: the panel's title carries the unit its lines share.
PANELS: dict[str, tuple[str, tuple[Series, ...]]] = {
    # the truth is drawn last (the entities in name order), thin over a wide estimate: both show
    "heading": ("heading (deg, clockwise from north)", (
        Series("plots/heading/truth_deg", "ψ truth", rgba(90, 90, 90), 1.0),
        Series("plots/heading/psi_b_deg", "ψ_b estimate", VEHICLE, 3.5),
        Series("plots/heading/psi_r_deg", "ψ_r waypoint bearing", PATH))),
    "guidance": ("guidance references (-100..100)", (
        Series("plots/guidance/head_ref", "HeadRef (+ to starboard)", VESSEL),
        Series("plots/guidance/surge_ref", "SurgeRef", ESTIMATE))),
    "thrust": ("thrust commands (0..255, 127/128 stop)", (
        Series("plots/thrust/left", "left", rgba(230, 230, 40)),
        Series("plots/thrust/right", "right", rgba(40, 200, 230)))),
    "clearance": ("clearance (m)", (
        Series("plots/inoffensive_distance_m", "inoffensive distance (eq. 12)", OBSTACLE),
        Series("plots/planner/clearance_m", "planner's clearance", PROTECTION))),
    "timing": ("processing time (ms)", (
        Series("plots/segmentation/time_ms", "segmentation", OBSTACLE),
        Series("plots/planner/time_ms", "planning", PATH))),
    "path": ("path length (m)", (Series("plots/planner/path_length_m", "A* path", PATH),)),
    "counts": ("objects seen (count)", (
        Series("plots/segmentation/obstacles", "obstacles segmented", OBSTACLE),
        Series("plots/tracks/moving", "moving tracks", VESSEL))),
    "speed": ("speed (m/s)", (Series("plots/speed_m_s", "surge (truth)", VEHICLE),)),
}
SERIES = {s.entity: s for _, lines in PANELS.values() for s in lines}
# fixed axes where the quantity has fixed bounds, so the ticks read
AXIS_RANGE = {"heading": (-180.0, 180.0), "guidance": (-100.0, 100.0), "thrust": (0.0, 255.0)}


def world_eye(start_m, goal_m) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A camera above the middle of the run looking straight down, north up: the quay stays
    where it is on screen whatever the tracks do. (position, look target)."""
    (x0, y0), (x1, y1) = start_m, goal_m
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    height = max(25.0, 1.3 * math.hypot(x1 - x0, y1 - y0))
    # looked at from a little south: straight down, the camera's "up" on screen is undefined
    return (cx, cy - 0.25 * height, height), (cx, cy, 0.0)


def views(start_m=(0.0, 0.0), goal_m=(0.0, 20.0), plot_window_s: float = 0.0) -> dict:
    """The panels, by name: the sonar view, the world view, the chart, the plots (a grid),
    the states and the legend. Plots and states show the whole run, or the last
    `plot_window_s` seconds before the cursor."""
    import rerun.blueprint as rrb

    if plot_window_s > 0:
        start, end = rrb.TimeRangeBoundary.cursor_relative(seconds=-plot_window_s), rrb.TimeRangeBoundary.cursor_relative()
    else:
        start, end = rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.infinite()
    # what is queried (time_ranges) and what the axis spans (view_range): both the window
    window = rrb.VisibleTimeRange(TIMELINE, start=start, end=end)

    def plot(key):
        title, lines = PANELS[key]
        axis = rrb.ScalarAxis(range=AXIS_RANGE[key]) if key in AXIS_RANGE else None
        return rrb.TimeSeriesView(origin="plots", contents=[s.entity for s in lines], name=title,
                                  axis_x=rrb.TimeAxis(view_range=rrb.TimeRange(start, end)),
                                  axis_y=axis, time_ranges=window, plot_legend=rrb.PlotLegend(visible=True))

    position, target = world_eye(start_m, goal_m)
    return {
        "sonar-view": rrb.Spatial2DView(origin="sonar/fan", name="sonar view (rings 5 m, marks 30°)"),
        "world": rrb.Spatial3DView(origin="world", name="world (north up, X east, Y north, m)",
                                   eye_controls=rrb.EyeControls3D(kind="Orbital", position=position,
                                                                  look_target=target, eye_up=(0.0, 0.0, 1.0))),
        "chart": rrb.MapView(origin="map", name="chart (GPS, goal, tracks, harbour)", zoom=chart_zoom(start_m, goal_m)),
        "plots": rrb.Grid(*(plot(k) for k in PANELS), grid_columns=2),
        "states": rrb.StateTimelineView(origin="states", name="states: planner (why), guidance (what)",
                                        time_ranges=window),
        "legend": rrb.TextDocumentView(origin="legend", name="legend"),
    }


def blueprint(start_m=(0.0, 0.0), goal_m=(0.0, 20.0), plot_window_s: float = 0.0):
    """The layout: the sonar view above the world view and the chart side by side; the plots,
    the states and the legend on the right."""
    import rerun.blueprint as rrb

    v = views(start_m, goal_m, plot_window_s)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(v["sonar-view"], rrb.Horizontal(v["world"], v["chart"]), row_shares=[3, 2]),
            rrb.Vertical(v["plots"], v["states"], v["legend"], row_shares=[6, 2, 2]),
            column_shares=[3, 2]),
        rrb.TimePanel(play_state="following"),
        collapse_panels=False)


def chart_zoom(start_m, goal_m) -> float:
    """A web-map zoom level (256-pixel tiles) that puts the run in some 300 pixels."""
    span = max(30.0, math.hypot(goal_m[0] - start_m[0], goal_m[1] - start_m[1]) * 1.5)
    metres_per_pixel = span / 300.0
    return float(min(20.0, max(10.0, math.log2(156543.0 / metres_per_pixel))))


def range_rings(geometry: FanGeometry, every_m: float = 5.0) -> tuple[list[np.ndarray], list[str]]:
    """Arcs across the sector every `every_m` of range, in the vehicle frame, with labels."""
    half = geometry.half_angle_rad
    angles = np.linspace(-half, half, 61)
    rings, labels = [], []
    r = every_m
    while r <= geometry.max_range_m + 1e-9:
        rings.append(np.column_stack([r * np.sin(angles), r * np.cos(angles)]))
        labels.append(f"{r:g} m")
        r += every_m
    return rings, labels


def bearing_marks(geometry: FanGeometry, every_deg: float = 30.0) -> tuple[list[np.ndarray], list[str]]:
    """Lines from the sonar out to full range every `every_deg` of bearing (and the sector's
    edges), in the vehicle frame, with labels (+ to starboard)."""
    half_deg = math.degrees(geometry.half_angle_rad)
    n = int(half_deg // every_deg)
    bearings = sorted({*(k * every_deg for k in range(-n, n + 1)), -half_deg, half_deg})
    lines, labels = [], []
    for b in bearings:
        a = math.radians(b)
        lines.append(np.array([[0.0, 0.0], [geometry.max_range_m * math.sin(a), geometry.max_range_m * math.cos(a)]]))
        labels.append(f"{b:+.0f}°" if b else "0°")
    return lines, labels
