"""The simulated world's instruments, speaking the real protocols (hardware in the loop):
a GPS that writes NMEA to a pseudo-terminal or a UDP port or serves gpsd's JSON on TCP; a
heading sensor that writes HDT/HDG/THS; an AIS receiver that writes the other vessels'
!AIVDM reports (encoded with pyais); a Pololu Maestro that reads the compact protocol
from a pseudo-terminal and drives the thrusters; an ArduPilot Rover that talks MAVLink over
UDP (position, attitude, heartbeats out; Guided-mode targets in).

Each device takes the world's truth (with the sensors' noise) and, for thrusters, commands
the world's propellers. The plant runs them inside the simulation; `sonarnav instruments
simulate` runs them on their own for a dock-side check or a fault test. A device can be
"unplugged" (its pseudo-terminal closed and its path gone, its sockets closed) and plugged
in again, as a USB cable would be.
"""

from __future__ import annotations

import json
import logging
import math
import os
import socket
import time
import tty
from collections import deque
from dataclasses import dataclass, field

from pynmeagps import GET, NMEAMessage
from pyais.encode import encode_dict

from ..actuator.core import NEUTRAL, thrust_mapping, pulse_to_command
from ..actuator.maestro import MaestroParams, decode_commands
from ..actuator.mavlink import GUIDED
from ..instruments.links import host_port
from .core import World
from .faults import Fault, active

log = logging.getLogger("sonarnav")
GPS_KINDS = ("", "nmea-serial", "nmea-udp", "gpsd")
HEADING_KINDS = ("", "nmea-serial", "nmea-udp")
MODES = {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "GUIDED": GUIDED}


@dataclass(frozen=True)
class InstrumentSimParams:
    """Which instruments speak a real protocol, and where. Empty: the plant publishes
    that instrument's readings on the bus itself (or takes control/thrust from it)."""

    gps: str = ""  # "", "nmea-serial", "nmea-udp", "gpsd"
    gps_at: str = ""  # nmea-serial: the device path to create; nmea-udp: HOST:PORT to send to; gpsd: HOST:PORT to serve
    heading: str = ""  # "", "nmea-serial", "nmea-udp"
    heading_at: str = ""
    heading_sentence: str = "HDT"  # HDT, HDG (magnetic, with the variation below) or THS
    ais: str = ""  # "", "nmea-serial", "nmea-udp": the AIS receiver's output
    ais_at: str = ""
    magnetic_variation_deg: float = -1.5  # east positive: what an HDG sensor's variation field says
    thrusters: str = ""  # "": control/thrust from the bus; "maestro": a Maestro on a pseudo-terminal
    maestro: MaestroParams = MaestroParams()  # its link.device is the path to create
    autopilot_at: str = ""  # HOST:PORT: an ArduPilot Rover over MAVLink UDP (GPS, heading and thrusters)
    autopilot_mode: str = "GUIDED"
    autopilot_armed: bool = True
    satellites: int = 10
    hdop: float = 0.9
    faults: tuple[str, ...] = ()  # "KIND@T0-T1" in simulated seconds (services/plant/faults.py)

    def __post_init__(self):
        if self.gps not in GPS_KINDS:
            raise ValueError(f"gps must be one of {GPS_KINDS}, not {self.gps!r}")
        if self.heading not in HEADING_KINDS:
            raise ValueError(f"heading must be one of {HEADING_KINDS}, not {self.heading!r}")
        if self.ais not in HEADING_KINDS:
            raise ValueError(f"ais must be one of {HEADING_KINDS}, not {self.ais!r}")
        if self.heading_sentence not in ("HDT", "HDG", "THS"):
            raise ValueError("heading_sentence must be HDT, HDG or THS")
        if self.thrusters not in ("", "maestro"):
            raise ValueError("thrusters must be '' or 'maestro'")
        if self.autopilot_mode not in MODES:
            raise ValueError(f"autopilot_mode must be one of {', '.join(MODES)}")
        for kind, at, what in ((self.gps, self.gps_at, "gps_at"), (self.heading, self.heading_at, "heading_at"),
                               (self.ais, self.ais_at, "ais_at")):
            if kind and not at:
                raise ValueError(f"{what} must say where the instrument is")
            if kind in ("nmea-udp", "gpsd"):
                host_port(at, what)
        for f in self.faults:
            Fault.parse(f)
        if self.autopilot_at:
            host_port(self.autopilot_at, "autopilot_at")
            if self.gps or self.heading or self.thrusters:
                raise ValueError("with an autopilot, it is the GPS, the heading and the thrusters")

    @property
    def bus_gps(self) -> bool:
        return not self.gps and not self.autopilot_at

    @property
    def bus_heading(self) -> bool:
        return not self.heading and not self.autopilot_at

    @property
    def bus_ais(self) -> bool:
        return not self.ais

    @property
    def bus_thrust(self) -> bool:
        return not self.thrusters and not self.autopilot_at


# --- transports -----------------------------------------------------------------------------


class Pty:
    """A pseudo-terminal whose slave is reached through `path` (a symlink, as udev makes
    /dev/serial/by-id/...). The plant keeps the slave open too, so writes never fail for
    want of a reader."""

    def __init__(self, path: str):
        self.path = path
        self.master = self.slave = -1
        self.plug()

    def plug(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = f"{self.path}.new"
        if os.path.lexists(tmp):
            os.unlink(tmp)
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.path)

    def unplug(self) -> None:
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1
        if os.path.lexists(self.path):
            os.unlink(self.path)

    @property
    def plugged(self) -> bool:
        return self.master >= 0

    def write(self, data: bytes) -> None:
        if self.master < 0:
            return
        try:
            os.write(self.master, data)
        except (BlockingIOError, OSError):
            pass  # nobody reads: the bytes are lost, as on a wire

    def read(self) -> bytes:
        if self.master < 0:
            return b""
        try:
            return os.read(self.master, 4096)
        except (BlockingIOError, OSError):
            return b""

    def close(self) -> None:
        self.unplug()


class UdpOut:
    def __init__(self, at: str):
        self.to = host_port(at, "udp target")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.plugged = True

    def plug(self):
        self.plugged = True

    def unplug(self):
        self.plugged = False

    def write(self, data: bytes) -> None:
        if self.plugged:
            try:
                self.sock.sendto(data, self.to)
            except OSError:
                pass

    def close(self):
        self.sock.close()


def port_for(kind: str, at: str):
    return Pty(at) if kind == "nmea-serial" else UdpOut(at)


# --- sentences ------------------------------------------------------------------------------


def _utc(wall_s: float):
    import datetime as dt

    return dt.datetime.fromtimestamp(wall_s, tz=dt.timezone.utc)


def gps_sentences(lat: float, lon: float, speed_m_s: float, course_deg: float, wall_s: float, quality: int = 1,
                  satellites: int = 10, hdop: float = 0.9, talker: str = "GN", sigma_m: float = -1.0) -> bytes:
    """The GGA, RMC and VTG of one epoch, and a GST after them when the error is known."""
    when = _utc(wall_s)
    ns, ew = ("N" if lat >= 0 else "S"), ("E" if lon >= 0 else "W")
    knots = speed_m_s / (1852.0 / 3600.0)
    course = course_deg % 360.0
    status = "A" if quality > 0 else "V"
    gga = NMEAMessage(talker, "GGA", GET, time=when.time(), lat=lat, NS=ns, lon=lon, EW=ew, quality=quality,
                      numSV=satellites, HDOP=hdop, alt=1.0, altUnit="M", sep=47.0, sepUnit="M")
    rmc = NMEAMessage(talker, "RMC", GET, time=when.time(), status=status, lat=lat, NS=ns, lon=lon, EW=ew,
                      spd=round(knots, 3), cog=round(course, 2), date=when.date(), mv="", mvEW="",
                      posMode="A" if quality > 0 else "N")
    vtg = NMEAMessage(talker, "VTG", GET, cogt=round(course, 2), cogtUnit="T", cogm="", cogmUnit="M",
                      sogn=round(knots, 3), sognUnit="N", sogk=round(speed_m_s * 3.6, 3), sogkUnit="K",
                      posMode="A" if quality > 0 else "N")
    out = gga.serialize() + rmc.serialize() + vtg.serialize()
    if sigma_m > 0:
        sd = round(sigma_m, 3)
        out += NMEAMessage(talker, "GST", GET, time=when.time(), rangeRms=sd, stdMajor=sd, stdMinor=sd, orient=0.0,
                           stdLat=sd, stdLong=sd, stdAlt=round(2 * sd, 3)).serialize()
    return out


def heading_sentence(kind: str, true_deg: float, variation_deg: float = 0.0) -> bytes:
    h = true_deg % 360.0
    if kind == "HDT":
        return NMEAMessage("HE", "HDT", GET, headingT=round(h, 2), headingTu="T").serialize()
    if kind == "THS":
        return NMEAMessage("GN", "THS", GET, headt=round(h, 2), mi="A").serialize()
    magnetic = (h - variation_deg) % 360.0
    return NMEAMessage("HC", "HDG", GET, headingM=round(magnetic, 2), deviation="", deviationEW="",
                       variation=abs(variation_deg), variationEW="E" if variation_deg >= 0 else "W").serialize()


# --- devices --------------------------------------------------------------------------------


def ais_sentences(mmsi: int, lat: float, lon: float, speed_m_s: float, course_deg: float,
                  length_m: float = 0.0, beam_m: float = 0.0) -> bytes:
    """A class A vessel's position report (message 1), with a size after its static report
    (message 5, two sentences), as an AIS receiver writes them."""
    knots = min(102.2, round(speed_m_s / (1852.0 / 3600.0), 1))
    out = []
    if length_m > 0:  # first: the receiver then knows the size of the position that follows
        bow, side = math.ceil(length_m / 2), math.ceil(beam_m / 2)
        out += encode_dict({"type": 5, "mmsi": mmsi, "ais_version": 0, "shipname": f"SIM{mmsi % 10000}",
                            "to_bow": bow, "to_stern": bow, "to_port": side, "to_starboard": side},
                           talker_id="AI", sentence_type="VDM", seq_id=mmsi % 10)
    out += encode_dict({"type": 1, "mmsi": mmsi, "status": 0, "lat": lat, "lon": lon, "speed": knots,
                       "course": round(course_deg % 360.0, 1), "heading": round(course_deg) % 360, "accuracy": 0},
                      talker_id="AI", sentence_type="VDM")
    return "".join(x + "\r\n" for x in out).encode()


@dataclass
class Faults:
    """What can go wrong with the simulated instruments (dock-side checks and fault tests)."""

    gps_quality: int | None = None  # e.g. 0: the receiver has lost its fix
    gps_silent: bool = False
    heading_silent: bool = False
    garbage: bool = False  # bytes that are not sentences between the sentences
    bad_checksums: bool = False
    scrambled: bool = False  # what a baud-rate mismatch looks like: nothing but noise
    autopilot_silent: bool = False  # no heartbeat, no telemetry
    autopilot_mode: str | None = None
    autopilot_armed: bool | None = None


class Gpsd:
    """A gpsd on TCP: VERSION on connection; after ?WATCH, DEVICES, WATCH, then a TPV and
    a SKY report per fix."""

    def __init__(self, at: str):
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(host_port(at, "gpsd"))
        self.server.listen(4)
        self.server.setblocking(False)
        self.clients: list[list] = []  # [socket, watching, buffer]
        self.plugged = True

    def plug(self):
        self.plugged = True

    def unplug(self):
        self.plugged = False
        for c in self.clients:
            c[0].close()
        self.clients = []

    def _accept(self):
        while True:
            try:
                s, _ = self.server.accept()
            except (BlockingIOError, OSError):
                return
            if not self.plugged:
                s.close()
                continue
            s.setblocking(False)
            self.clients.append([s, False, b""])
            self._send(self.clients[-1], {"class": "VERSION", "release": "3.25", "rev": "sonarnav-sim",
                                          "proto_major": 3, "proto_minor": 15})

    def _send(self, c, obj) -> None:
        try:
            c[0].sendall((json.dumps(obj) + "\r\n").encode())
        except OSError:
            c[0].close()
            c[1] = None

    def poll(self):
        self._accept()
        for c in self.clients:
            if c[1] is None:
                continue
            try:
                data = c[0].recv(4096)
                if not data:
                    c[1] = None
                    continue
                c[2] += data
            except BlockingIOError:
                pass
            except OSError:
                c[1] = None
                continue
            if b"?WATCH" in c[2] and not c[1]:
                c[1] = True
                c[2] = b""
                self._send(c, {"class": "DEVICES", "devices": [{"class": "DEVICE", "path": "/dev/ttyACM0",
                                                                  "driver": "u-blox", "activated": "now"}]})
                self._send(c, {"class": "WATCH", "enable": True, "json": True})
        self.clients = [c for c in self.clients if c[1] is not None]

    def report(self, lat, lon, speed, course_deg, wall_s, mode, satellites, hdop):
        when = _utc(wall_s).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"
        tpv = {"class": "TPV", "device": "/dev/ttyACM0", "mode": mode, "time": when, "ept": 0.005}
        if mode >= 2:
            tpv.update(lat=lat, lon=lon, speed=speed, track=course_deg % 360.0, eph=2 * hdop)
        sky = {"class": "SKY", "device": "/dev/ttyACM0", "hdop": hdop, "nSat": satellites + 2, "uSat": satellites}
        for c in self.clients:
            if c[1]:
                self._send(c, sky)
                self._send(c, tpv)

    def close(self):
        self.unplug()
        self.server.close()


class Autopilot:
    """An ArduPilot Rover over MAVLink: HEARTBEAT at 1 Hz, GPS_RAW_INT and
    GLOBAL_POSITION_INT at the GPS rate, ATTITUDE at the heading rate; in GUIDED and armed
    it follows SET_POSITION_TARGET_LOCAL_NED (speed, yaw rate) through the same thrust
    mapping as the actuator's, and stops when targets stop for 3 s."""

    TARGET_TIMEOUT_S = 3.0

    def __init__(self, at: str, params: InstrumentSimParams, k_u: float, k_r: float):
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpout:{at}", source_system=1, source_component=1,
                                               dialect="ardupilotmega")
        self.params = params
        self.k_u, self.k_r = k_u, k_r
        self.target: tuple[float, float] | None = None
        self.target_at = -math.inf
        self.next_heartbeat = 0.0
        self.targets = 0
        self.boot = time.monotonic()

    def heartbeat(self, wall: float, faults: Faults) -> None:
        if wall < self.next_heartbeat:
            return
        self.next_heartbeat = wall + 1.0
        mode = MODES[faults.autopilot_mode or self.params.autopilot_mode]
        armed = self.params.autopilot_armed if faults.autopilot_armed is None else faults.autopilot_armed
        # MAV_TYPE_SURFACE_BOAT 11, MAV_AUTOPILOT_ARDUPILOTMEGA 3, CUSTOM_MODE_ENABLED 1 (+ SAFETY_ARMED 128)
        self.conn.mav.heartbeat_send(11, 3, 1 | (128 if armed else 0), mode, 4)

    def telemetry_position(self, lat, lon, speed, heading_rad, quality, satellites, hdop):
        t_ms = int((time.monotonic() - self.boot) * 1e3)
        fix_type = 3 if quality > 0 else 1
        self.conn.mav.gps_raw_int_send(t_ms * 1000, fix_type, int(lat * 1e7), int(lon * 1e7), 1000,
                                       int(hdop * 100), 65535, int(speed * 100), 0, satellites)
        vn, ve = speed * math.cos(heading_rad), speed * math.sin(heading_rad)
        self.conn.mav.global_position_int_send(t_ms, int(lat * 1e7), int(lon * 1e7), 1000, 0, int(vn * 100),
                                               int(ve * 100), 0, int(math.degrees(heading_rad) % 360 * 100))

    def telemetry_attitude(self, heading_rad, yaw_rate):
        t_ms = int((time.monotonic() - self.boot) * 1e3)
        self.conn.mav.attitude_send(t_ms, 0.0, 0.0, heading_rad, 0.0, 0.0, yaw_rate)

    def receive(self, wall: float, faults: Faults) -> None:
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                return
            if msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED" or faults.autopilot_silent:
                continue
            mode = faults.autopilot_mode or self.params.autopilot_mode
            armed = self.params.autopilot_armed if faults.autopilot_armed is None else faults.autopilot_armed
            if mode != "GUIDED" or not armed:
                continue  # ArduPilot ignores guided targets outside GUIDED
            self.target, self.target_at = (msg.vx, msg.yaw_rate), wall
            self.targets += 1

    def thrust(self, wall: float) -> tuple[int, int]:
        if self.target is None or wall - self.target_at > self.TARGET_TIMEOUT_S:
            return NEUTRAL, NEUTRAL
        speed, yaw_rate = self.target
        surge = max(-100, min(100, round(speed / self.k_u)))
        head = max(-100, min(100, round(yaw_rate / self.k_r)))
        if surge == 0 and head == 0:
            return NEUTRAL, NEUTRAL
        return thrust_mapping(surge, head)

    def close(self):
        self.conn.close()


@dataclass
class InstrumentBench:
    """Every protocol-speaking instrument of a simulation, driven from the world."""

    world: World
    params: InstrumentSimParams
    gps_period_s: float = 0.2  # simulated seconds
    heading_period_s: float = 0.05
    faults: Faults = field(default_factory=Faults)
    gps_port: object = None
    heading_port: object = None
    ais_port: object = None
    ais_sent: dict = field(default_factory=dict)  # mmsi -> position reports sent
    gpsd: Gpsd | None = None
    maestro: Pty | None = None
    autopilot: Autopilot | None = None
    maestro_tail: bytes = b""
    maestro_targets: dict = field(default_factory=dict)
    next_gps: float = 0.0
    next_heading: float = 0.0
    thrust_commands: int = 0
    unplugged: bool = False
    autopilot_thrust: tuple[int, int] | None = None
    # every (left, right) the thrusters were told, in order, for whoever watches (drained by them)
    received: deque = field(default_factory=lambda: deque(maxlen=10000))
    schedule: tuple = ()  # (Fault, ...) in simulated seconds (the plant's `faults`)

    def __post_init__(self):
        p = self.params
        self.schedule = tuple(Fault.parse(f) for f in p.faults)
        if p.gps in ("nmea-serial", "nmea-udp"):
            self.gps_port = port_for(p.gps, p.gps_at)
        elif p.gps == "gpsd":
            self.gpsd = Gpsd(p.gps_at)
        if p.heading:
            self.heading_port = port_for(p.heading, p.heading_at)
        if p.ais:
            self.ais_port = port_for(p.ais, p.ais_at)
        if p.thrusters == "maestro":
            self.maestro = Pty(p.maestro.link.device)
        if p.autopilot_at:
            v = self.world.vehicle
            self.autopilot = Autopilot(p.autopilot_at, p, v.k_u_m_s_per_unit, v.k_r_rad_s_per_unit)

    def set_faults(self, kinds: set[str]) -> None:
        """Put these faults (services/plant/faults.py) in force, and end the others."""
        f = self.faults
        f.gps_quality = 0 if "gps-no-fix" in kinds else None
        f.gps_silent = "gps-silent" in kinds
        f.heading_silent = "heading-silent" in kinds
        f.garbage = "garbage" in kinds
        f.bad_checksums = "bad-checksum" in kinds
        f.scrambled = "scrambled" in kinds
        f.autopilot_armed = False if "disarm" in kinds else None
        f.autopilot_mode = "MANUAL" if "mode-manual" in kinds else None
        if ("unplug" in kinds) != self.unplugged:
            (self.unplug if "unplug" in kinds else self.plug)()
            log.info("instruments: %s", "unplugged" if self.unplugged else "plugged in again")
        f.autopilot_silent = self.unplugged or "autopilot-silent" in kinds

    def devices(self):
        return [d for d in (self.gps_port, self.heading_port, self.ais_port, self.gpsd, self.maestro) if d is not None]

    def unplug(self) -> None:
        for d in self.devices():
            d.unplug()
        self.unplugged = True
        self.faults.autopilot_silent = True

    def plug(self) -> None:
        for d in self.devices():
            if not d.plugged:
                d.plug()
        self.unplugged = False
        self.faults.autopilot_silent = False

    def _noise(self, text: bytes) -> bytes:
        f = self.faults
        if f.scrambled:
            return bytes((b * 37 + 101) & 0xFF | 0x80 for b in text)  # no byte a sentence could hold
        if f.bad_checksums:  # every sentence's checksum wrong
            text = b"".join(s[:-2] + (b"00" if s[-2:] != b"00" else b"FF") + b"\r\n"
                            for s in text.split(b"\r\n") if b"*" in s)
        if f.garbage:
            text = b"\x00\xff#%garbage$GPGGA,12" + text  # garbage and a truncated sentence first
        return text

    def step(self, wall: float) -> None:
        """After a world step: read the thrusters' inputs, send what is due."""
        w, f = self.world, self.faults
        t = w.t
        if self.schedule:
            self.set_faults(active(self.schedule, t))
        if self.maestro is not None:
            self._maestro(t)
        if self.gpsd is not None:
            self.gpsd.poll()
        if self.autopilot is not None:
            self.autopilot.receive(wall, f)
            thrust = self.autopilot.thrust(wall)
            if thrust != self.autopilot_thrust:
                self.received.append(thrust)
                self.autopilot_thrust = thrust
            w.command(*thrust, t)
            if not f.autopilot_silent:
                self.autopilot.heartbeat(wall, f)
        if t >= self.next_gps:
            self.next_gps = t + self.gps_period_s
            if not f.gps_silent:
                self._gps(wall)
        if t >= self.next_heading:
            self.next_heading = t + self.heading_period_s
            if not f.heading_silent:
                self._heading()

    def _gps(self, wall: float) -> None:
        w, p = self.world, self.params
        lat, lon = w.gps_fix()
        s = w.state
        quality = 1 if self.faults.gps_quality is None else self.faults.gps_quality
        course = math.degrees(s.heading_rad)
        if self.gps_port is not None:
            self.gps_port.write(self._noise(gps_sentences(lat, lon, abs(s.surge_m_s), course, wall, quality,
                                                          p.satellites, p.hdop,
                                                          sigma_m=w.sensors.reported_gps_sigma_m)))
        if self.gpsd is not None:
            self.gpsd.report(lat, lon, abs(s.surge_m_s), course, wall, 3 if quality > 0 else 1, p.satellites, p.hdop)
        if self.autopilot is not None and not self.faults.autopilot_silent:
            self.autopilot.telemetry_position(lat, lon, abs(s.surge_m_s), s.heading_rad, quality, p.satellites,
                                              p.hdop)

    def ais(self, vessel, x: float, y: float, vx: float, vy: float) -> None:
        """A vessel's AIS report (`World.ais_due`); its size with the first and every sixth."""
        if self.ais_port is None:
            return
        n = self.ais_sent[vessel.ais_mmsi] = self.ais_sent.get(vessel.ais_mmsi, 0) + 1
        size = 2 * vessel.radius_m if n % 6 == 1 else 0.0
        lat, lon = self.world.latlon(x, y)
        self.ais_port.write(self._noise(ais_sentences(vessel.ais_mmsi, lat, lon, math.hypot(vx, vy),
                                                      math.degrees(math.atan2(vx, vy)), size, size)))

    def _heading(self) -> None:
        w = self.world
        h = w.ahrs_heading()
        if self.heading_port is not None:
            self.heading_port.write(self._noise(heading_sentence(self.params.heading_sentence, math.degrees(h),
                                                                 self.params.magnetic_variation_deg)))
        if self.autopilot is not None and not self.faults.autopilot_silent:
            self.autopilot.telemetry_attitude(h, w.state.yaw_rate_rad_s)

    def _maestro(self, t: float) -> None:
        data = self.maestro.read()
        if not data:
            return
        targets, errors, self.maestro_tail = decode_commands(self.maestro_tail + data)
        for _ in range(errors):
            self.maestro.write(b"\x00\x00")  # Get Errors: none
        mp = self.params.maestro
        for i, (ch, q) in enumerate(targets):
            self.maestro_targets[ch] = q
            if ch != mp.right_channel and i < len(targets) - 1:
                continue  # a frame sets the left channel, then the right: the pair is whole after the right
            left = pulse_to_command(self.maestro_targets.get(mp.left_channel, 6000) / 4, mp.pwm, mp.reverse_left)
            right = pulse_to_command(self.maestro_targets.get(mp.right_channel, 6000) / 4, mp.pwm, mp.reverse_right)
            self.world.command(left, right, t)
            self.thrust_commands += 1
            self.received.append((left, right))

    def close(self) -> None:
        for d in self.devices():
            d.close()
        if self.autopilot is not None:
            self.autopilot.close()
