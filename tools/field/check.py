"""`sonarnav instruments check DIR`: on the dock, open every instrument a deployment
(deploy/boat, or the installed /etc/sonarnav) configures — with the same adapter and driver code the services run, but no Zenoh — and
say, for each, what arrives (message rate, last value, fix quality, checksum errors,
latency) and what is missing. `--thrusters` adds a bump test: each thruster, when the
operator says so on the terminal, gets a low command for a second, then neutral.

Run it with the boat's services stopped (`systemctl stop sonarnav-boat.target`): a serial
port is opened exclusively, and a UDP port can be bound by one process only.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ...services.actuator.core import NEUTRAL
from ...services.shell.config import ConfigError, load_toml
from ...services.shell.registry import SERVICES, service_class
from ...services.shell.runtime import config_class
from .deploy import Deployment

INSTRUMENTED = ("gps", "heading", "ais", "actuator", "sonar")  # the services that open an instrument
BUMP = 20  # steps above neutral: a low command (about 1563 us with the default pulse widths)


class RecordingBus:
    def __init__(self):
        self.messages: dict[str, list[tuple[float, Any]]] = {}

    def publish(self, suffix, msg):
        self.messages.setdefault(suffix, []).append((time.monotonic(), msg))


@dataclass
class Report:
    name: str  # the service
    what: str  # the instrument, in words
    ready: bool = False
    lines: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)

    def text(self) -> str:
        head = f"{self.name:9s} {self.what}: {'OK' if self.ready else 'NOT READY'}"
        body = [f"    {line}" for line in self.lines] + [f"    MISSING: {m}" for m in self.missing]
        return "\n".join([head, *body])


def _rate(stamps: list[float], duration: float) -> float:
    return len(stamps) / duration if duration > 0 else 0.0


def _counters(d: dict[str, float]) -> str:
    parts = [f"{k.replace('refused_', 'refused ')} {int(v)}" for k, v in sorted(d.items())
             if (k.startswith("refused_") or k in ("checksum_errors", "malformed", "garbage_bytes")) and v]
    return ", ".join(parts) or "none"


def _latency(d: dict[str, float]) -> str:
    if "latency_ms_median" not in d:
        return "n/a"
    return f"{d['latency_ms_median']:.2f} ms median, {d['latency_ms_max']:.2f} ms max (bytes in -> reading out)"


def run_for(duration: float, poll: Callable[[float], None]) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration:
        poll(time.time())
        time.sleep(0.01)
    return time.monotonic() - t0


def listen(adapter_cls, params, duration: float):
    """An adapter run for `duration` with no bus but a recording one: (the adapter, its
    status detail, what it published by key, how long it listened)."""
    bus = RecordingBus()
    a = adapter_cls(params, bus)
    try:
        took = run_for(duration, a.poll)
        d = a.detail()
    finally:
        a.shutdown(None)
    return a, d, bus.messages, took


def check_gps(params, duration: float) -> Report:
    from ...services.instruments.adapters import GpsAdapter

    where = params.link.describe() if params.source == "nmea" else f"gpsd at {params.link.connect}"
    r = Report("gps", f"GPS ({params.source}, {where})")
    a, d, published, took = listen(GpsAdapter, params, duration)
    fixes = published.get("sensors/gps/fix", [])
    r.lines.append(f"link: {'up' if d['link_up'] else 'DOWN'} ({a.link.last_error or 'no error'}); "
                   f"{int(d['bytes_in'])} bytes, {int(d['sentences'])} sentences/reports")
    r.lines.append(f"fixes used: {len(fixes)} ({_rate([t for t, _ in fixes], took):.1f} Hz); refused and errors: "
                   f"{_counters(d)}")
    if a.last_fix is not None:
        f = a.last_fix
        r.lines.append(f"last fix: {f.latitude_deg:.7f}, {f.longitude_deg:.7f}  quality {f.fix_quality}  "
                       f"HDOP {f.hdop:.1f}  satellites {f.satellites}  age "
                       f"{'n/a' if f.age_s == -1 else f'{f.age_s:.3f} s'}")
    r.lines.append(f"latency: {_latency(d)}")
    if not d["link_up"]:
        r.missing.append(f"the device: {a.link.last_error}")
    elif not d["sentences"]:
        r.missing.append("data: the link is open but nothing readable arrives (wiring, baud rate, receiver output)")
    elif not fixes:
        r.missing.append("a usable fix (see the refusals above)")
    r.ready = bool(fixes)
    return r


def check_heading(params, duration: float) -> Report:
    from ...services.instruments.adapters import HeadingAdapter

    r = Report("heading", f"heading sensor ({params.link.describe()})")
    a, d, published, took = listen(HeadingAdapter, params, duration)
    hs = published.get("sensors/ahrs/heading", [])
    r.lines.append(f"link: {'up' if d['link_up'] else 'DOWN'}; {int(d['bytes_in'])} bytes, "
                   f"{int(d['sentences'])} sentences")
    r.lines.append(f"headings: {len(hs)} ({_rate([t for t, _ in hs], took):.1f} Hz); refused and errors: "
                   f"{_counters(d)}")
    if hs:
        r.lines.append(f"last heading: {math.degrees(hs[-1][1].heading_rad) % 360:.1f} deg true")
    r.lines.append(f"latency: {_latency(d)}")
    if not d["link_up"]:
        r.missing.append(f"the device: {a.link.last_error}")
    elif not hs:
        r.missing.append("headings (HDT, THS, or HDG with a variation)")
    r.ready = bool(hs)
    return r


def check_ais(params, duration: float) -> Report:
    """The AIS receiver: ready when its link is open and what arrives is AIS. No vessel heard
    is no fault (the harbour may be empty); bytes that never make a report are."""
    from ...services.instruments.ais import AisAdapter

    r = Report("ais", f"AIS receiver ({params.link.describe()})")
    a, d, published, took = listen(AisAdapter, params, duration)
    reports = published.get("sensors/ais/report", [])
    r.lines.append(f"link: {'up' if d['link_up'] else 'DOWN'}; {int(d['bytes_in'])} bytes, "
                   f"{int(d['sentences'])} sentences")
    r.lines.append(f"position reports: {len(reports)} from {int(d['vessels'])} vessel(s); refused and errors: "
                   f"{_counters(d)}")
    if reports:
        last = reports[-1][1]
        r.lines.append(f"last: MMSI {last.mmsi} at {last.latitude_deg:.6f}, {last.longitude_deg:.6f}, "
                       f"{last.speed_m_s:.1f} m/s, class {last.ais_class}")
    elif d["sentences"] == 0:
        r.lines.append("no vessel heard (none may be about)")
    if not d["link_up"]:
        r.missing.append(f"the device: {a.link.last_error}")
    elif d["bytes_in"] > 0 and not d["sentences"]:
        r.missing.append("AIS sentences: bytes arrive but none is !AIVDM (baud rate: AIS is 38400)")
    r.ready = bool(d["link_up"]) and not r.missing
    return r


def _ask(prompt: str, ask: Callable[[str], str]) -> bool:
    try:
        return ask(prompt).strip().lower() in ("y", "yes")
    except EOFError:
        return False


def bump(driver, side: str, say, ask) -> str:
    """A low command to one thruster for a second, then neutral."""
    if not _ask(f"  bump the {side} thruster ({NEUTRAL + BUMP}, 1 s)? keep clear of the propeller [y/N] ", ask):
        return f"{side}: skipped"
    command = (NEUTRAL + BUMP, NEUTRAL) if side == "left" else (NEUTRAL, NEUTRAL + BUMP)
    t0 = time.monotonic()
    delivered = 0
    try:
        while time.monotonic() - t0 < 1.0:
            delivered += bool(driver.send(*command, time.time()))
            driver.poll(time.time())
            time.sleep(0.05)
    finally:
        driver.send(NEUTRAL, NEUTRAL, time.time())
    say(f"  {side}: {delivered} commands delivered, then neutral")
    return f"{side}: bumped ({delivered} commands delivered), neutral after"


def check_actuator(params, duration: float, thrusters: bool, say, ask) -> Report:
    from ...services.actuator.service import make_driver

    if params.driver == "sim":
        r = Report("actuator", "thrusters (driver sim)")
        r.missing.append("a thruster driver: driver = \"sim\" drives only the simulator")
        return r
    what = (f"Pololu Maestro ({params.maestro.link.describe()})" if params.driver == "maestro"
            else f"ArduPilot flight controller (MAVLink {params.mavlink.url})")
    r = Report("actuator", what)
    driver = make_driver(params)
    readings: list = []

    def poll(now):
        driver.poll(now)
        readings.extend(driver.readings())

    try:
        run_for(duration, poll)
        d = driver.detail()
        reason = driver.not_ready
        if params.driver == "maestro":
            r.lines.append(f"link: {'up' if d['link_up'] else 'DOWN'} ({driver.link.last_error or 'no error'}); "
                           f"neutral sent on open; error bits 0x{int(d['maestro_error_bits']):04x}")
            if not d["link_up"]:
                r.missing.append(f"the Maestro: {driver.link.last_error}")
            elif reason:
                r.missing.append("answers to Get Errors (is it a Maestro, in USB Dual Port mode?)")
            r.ready = not reason and not d["maestro_error_bits"]
        else:
            beats = d["heartbeats"]
            r.lines.append(f"heartbeats: {int(beats)}; armed {'yes' if driver.armed else 'no'}; "
                           f"mode {driver.mode or 'n/a'}; GPS fix type {int(d['gps_fix_type'])}")
            by_key: dict[str, int] = {}
            for k, _ in readings:
                by_key[k] = by_key.get(k, 0) + 1
            r.lines.append("telemetry: " + (", ".join(f"{k} {n / duration:.1f} Hz" for k, n in by_key.items())
                                            or "none"))
            if not beats:
                r.missing.append(f"the flight controller's heartbeat on {params.mavlink.url}")
            for k in ("sensors/gps/fix", "sensors/ahrs/heading"):
                if params.mavlink.telemetry and beats and k not in by_key:
                    r.missing.append(f"{k} (GLOBAL_POSITION_INT with a GPS fix / ATTITUDE)")
            if beats and (reason == "disarmed" or reason.startswith("mode_")):
                r.lines.append(f"commands: not now ({reason.replace('_', ' ')}): its operator arms it and "
                               f"sets GUIDED for a mission")
            r.ready = bool(beats) and not r.missing
        if thrusters:
            if params.driver == "mavlink" and reason:
                r.lines.append(f"bump test: not possible while the flight controller is {reason.replace('_', ' ')}")
            elif not reason:
                for side in ("left", "right"):
                    r.lines.append("bump test " + bump(driver, side, say, ask))
    finally:
        driver.close()
    return r


def check_sonar(params, duration: float) -> Report | None:
    import socket

    from ...services.instruments.links import host_port
    from ...services.sonar import deltat

    if params.source != "udp":
        return None
    r = Report("sonar", f"DeltaT 83B over udp {params.listen}")
    good, bad, last = 0, 0, None
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(host_port(params.listen, "listen"))
            s.settimeout(0.1)
            t0 = time.monotonic()
            while time.monotonic() - t0 < duration:
                try:
                    data = s.recv(1 << 17)
                except socket.timeout:
                    continue
                try:
                    last = deltat.decode(data)
                    good += 1
                except deltat.DeltaTError:
                    bad += 1
    except OSError as exc:
        r.missing.append(f"the port: {exc}")
        return r
    r.lines.append(f"pings: {good} ({good / duration:.1f} Hz); rejected datagrams {bad}")
    if last is not None:
        r.lines.append(f"last ping: number {last.ping_number}, {last.intensities.shape[0]} beams x "
                       f"{last.intensities.shape[1]} samples")
    if not good:
        r.missing.append("83B datagrams (DeltaT.exe's network output to this host and port)")
    r.ready = good > 0
    return r


def check(directory: str, duration: float = 5.0, thrusters: bool = False, say=print,
          ask: Callable[[str], str] = input) -> tuple[bool, list[Report]]:
    d = Path(directory)
    if (d / "deployment.toml").exists():  # a deployment directory (deploy/boat)
        dep = load_toml(Deployment, d / "deployment.toml")
        names, base = dep.services, (d / dep.base if dep.base else None)
    else:  # an installed one: /etc/sonarnav/NAME.toml
        names, base = tuple(n for n in INSTRUMENTED if (d / f"{n}.toml").exists()), None
    reports: list[Report] = []
    for name in names:
        if name not in SERVICES or name not in INSTRUMENTED:
            continue
        candidates = [d / "config" / f"{name}.toml", d / f"{name}.toml"]
        if base is not None:
            candidates.append(base / "config" / f"{name}.toml")
        path = next((c for c in candidates if c.exists()), candidates[0])
        try:
            cfg = load_toml(config_class(service_class(name)), path)
        except ConfigError as exc:
            rep = Report(name, "configuration")
            rep.missing.append(str(exc))
            reports.append(rep)
            continue
        say(f"checking {name} for {duration:g} s ...")
        if name == "gps":
            reports.append(check_gps(cfg.params, duration))
        elif name == "heading":
            reports.append(check_heading(cfg.params, duration))
        elif name == "ais":
            reports.append(check_ais(cfg.params, duration))
        elif name == "actuator":
            reports.append(check_actuator(cfg.params, duration, thrusters, say, ask))
        else:
            rep = check_sonar(cfg.params, duration)
            if rep is not None:
                reports.append(rep)
    return all(r.ready for r in reports) and bool(reports), reports


def main(args) -> int:
    try:
        ok, reports = check(args.dir, args.duration, args.thrusters,
                            say=lambda text: print(text, file=sys.stderr, flush=True))
    except ConfigError as exc:
        print(f"sonarnav instruments check: {exc}", file=sys.stderr)
        return 2
    for r in reports:
        print(r.text())
    if not reports:
        print(f"{args.dir}: no instrument is configured")
    print(f"{args.dir}: {'READY' if ok else 'NOT READY'}")
    return 0 if ok else 1

