"""The harbour on the shore's chart without the internet: a GeoJSON file of quays, pontoons
and marks, which the operator provides, read into lines and points of (lat, lon)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Chart:
    lines: list[list[tuple[float, float]]] = field(default_factory=list)  # each (lat, lon) ...
    labels: list[str] = field(default_factory=list)  # one a line ("" when unnamed)
    points: list[tuple[float, float]] = field(default_factory=list)
    point_labels: list[str] = field(default_factory=list)


def _latlon(position, where: str) -> tuple[float, float]:
    """GeoJSON positions are (lon, lat[, alt])."""
    if not (isinstance(position, (list, tuple)) and len(position) >= 2
            and all(isinstance(v, (int, float)) for v in position[:2])):
        raise ValueError(f"{where}: a position must be [longitude, latitude], not {position!r}")
    lon, lat = float(position[0]), float(position[1])
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"{where}: [{lon}, {lat}] is not a longitude and latitude in degrees")
    return lat, lon


def _add(chart: Chart, geometry: dict, name: str, where: str) -> None:
    kind, coords = geometry.get("type"), geometry.get("coordinates")
    if kind == "Point":
        chart.points.append(_latlon(coords, where))
        chart.point_labels.append(name)
    elif kind == "MultiPoint":
        for c in coords:
            chart.points.append(_latlon(c, where))
            chart.point_labels.append(name)
    elif kind == "LineString":
        chart.lines.append([_latlon(c, where) for c in coords])
        chart.labels.append(name)
    elif kind in ("MultiLineString", "Polygon"):
        for ring in coords:  # a polygon's rings are closed lines already
            chart.lines.append([_latlon(c, where) for c in ring])
            chart.labels.append(name)
    elif kind == "MultiPolygon":
        for polygon in coords:
            for ring in polygon:
                chart.lines.append([_latlon(c, where) for c in ring])
                chart.labels.append(name)
    elif kind == "GeometryCollection":
        for i, g in enumerate(geometry.get("geometries", [])):
            _add(chart, g, name, f"{where}.geometries[{i}]")
    else:
        raise ValueError(f"{where}: geometry type {kind!r} is not GeoJSON "
                         f"(Point, LineString, Polygon, their Multi-, GeometryCollection)")


def read_chart(path: str | Path) -> Chart:
    """A GeoJSON FeatureCollection, Feature or bare geometry (RFC 7946: WGS 84, [lon, lat]).
    A feature's `name` property labels it. Raises ValueError saying what is wrong."""
    try:
        doc = json.loads(Path(path).read_text())
    except OSError as exc:
        raise ValueError(f"chart {path}: {exc.strerror or exc}") from exc
    except json.JSONDecodeError as exc:
        raise ValueError(f"chart {path}: not JSON ({exc})") from exc
    chart = Chart()
    features = doc.get("features") if isinstance(doc, dict) and doc.get("type") == "FeatureCollection" else [doc]
    for i, f in enumerate(features or []):
        where = f"chart {path}: feature {i}"
        if not isinstance(f, dict):
            raise ValueError(f"{where}: not a GeoJSON object")
        geometry = f.get("geometry") if f.get("type") == "Feature" else f
        if geometry is None:
            continue  # a feature without a place (RFC 7946 allows it)
        name = str((f.get("properties") or {}).get("name", "")) if f.get("type") == "Feature" else ""
        _add(chart, geometry, name, where)
    if not (chart.lines or chart.points):
        raise ValueError(f"chart {path}: no geometry in it")
    return chart
