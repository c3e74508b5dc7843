"""An ArduPilot Rover/Boat flight controller (Pixhawk, BlueBoat's Navigator) as the
thrusters, with sonarnav as its companion computer, over MAVLink (pymavlink).

Command: Guided mode, SET_POSITION_TARGET_LOCAL_NED in the body frame with a forward
speed and a yaw rate (position, acceleration and yaw ignored). Why Guided rather than RC
override of the throttle channels:
- the autopilot stays in an autonomous mode, so its own failsafes (EKF, battery, fence,
  GCS) act as its operator configured them; sonarnav never arms it nor changes its mode;
- a companion that dies or hangs is a vehicle that stops: ArduPilot stops by itself when
  heading-and-speed targets stop for 3 s, where an RC override would hand the throttle
  back to a radio that an unmanned boat may not have;
- speed and turn rate are physical units that the autopilot's tuned controllers track
  (and its skid-steering mixer, its thrust curves and limits stay its own).
The actuator's left/right commands are turned back into the SurgeRef and HeadRef they
came from (eq. 13-14 inverted), then into a speed (k_u * SurgeRef) and a yaw rate
(k_r * HeadRef). Neutral is speed 0, yaw rate 0.

Nothing is commanded unless the flight controller is heard (HEARTBEAT within
`heartbeat_timeout_s`), armed, and in GUIDED; each refusal is a `not_ready` reason the
actuator publishes. The flight controller is also the vehicle's GPS and heading:
GLOBAL_POSITION_INT (with GPS_RAW_INT's fix type, HDOP and satellites) and ATTITUDE's yaw
(NED: 0 north, clockwise, as sonarnav's headings) become sensors/gps/fix and
sensors/ahrs/heading.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass

from ...schemas import messages as m
from .core import thrust_to_drive
from .drivers import ThrusterDriver

log = logging.getLogger("sonarnav")

GUIDED = 15  # ArduPilot Rover's custom mode number
ROVER_MODES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE", 8: "DOCK",
               9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}
# SET_POSITION_TARGET_LOCAL_NED type_mask: ignore x, y, z (1|2|4), accelerations (64|128|256), yaw (1024)
VELOCITY_AND_YAW_RATE = 1 | 2 | 4 | 64 | 128 | 256 | 1024
FRAME_BODY_NED = 8
ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
# GPS_RAW_INT fix_type -> GGA quality: 0/1 none, 2 2-D and 3 3-D GPS, 4 DGPS, 5 RTK float, 6 RTK fixed
FIX_QUALITY = {0: 0, 1: 0, 2: 1, 3: 1, 4: 2, 5: 5, 6: 4, 7: 1, 8: 1}


@dataclass(frozen=True)
class MavlinkParams:
    # pymavlink's connection string: "udpin:0.0.0.0:14550" (the flight controller or
    # mavlink-router sends here), "tcp:127.0.0.1:5760", or a serial device
    # "/dev/serial/by-id/usb-ArduPilot_..." (with baud)
    url: str = "udpin:0.0.0.0:14550"
    baud: int = 115200
    source_system: int = 1  # the companion shares the vehicle's system id ...
    source_component: int = 191  # ... as MAV_COMP_ID_ONBOARD_COMPUTER, so it never passes for the GCS
    target_system: int = 1
    target_component: int = 1
    heartbeat_timeout_s: float = 3.0  # no HEARTBEAT for this long: the link is lost
    speed_per_unit_m_s: float = 0.01  # k_u: forward speed per unit of SurgeRef
    yaw_rate_per_unit_rad_s: float = 0.005  # k_r: yaw rate per unit of HeadRef (starboard positive)
    max_speed_m_s: float = 2.0
    telemetry: bool = True  # publish the flight controller's position and heading
    heading_rate_hz: float = 20.0  # at most this many headings a second from ATTITUDE
    reconnect_s: float = 1.0  # a serial or tcp link that failed is reopened after this long

    def __post_init__(self):
        if not self.url:
            raise ValueError("url must name the flight controller's link")
        if not (1 <= self.source_system <= 255 and 0 <= self.source_component <= 255):
            raise ValueError("source_system must be 1..255 and source_component 0..255")
        if self.heartbeat_timeout_s <= 0 or self.max_speed_m_s <= 0 or self.heading_rate_hz <= 0:
            raise ValueError("heartbeat_timeout_s, max_speed_m_s and heading_rate_hz must be positive")


def targets_for(left: int, right: int, p: MavlinkParams) -> tuple[float, float]:
    """(forward speed m/s, yaw rate rad/s) for the thrust commands, eq. 13-14 inverted."""
    tl, tr = thrust_to_drive(left), thrust_to_drive(right)
    speed = max(-p.max_speed_m_s, min(p.max_speed_m_s, p.speed_per_unit_m_s * (tl + tr)))
    return speed, p.yaw_rate_per_unit_rad_s * (tl - tr)


class MavlinkDriver(ThrusterDriver):
    publishes = ("sensors/gps/fix", "sensors/ahrs/heading")

    def __init__(self, params: MavlinkParams, wake=lambda: None):
        self.params = params
        self.wake = wake
        self.conn = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._readings: deque = deque(maxlen=200)
        self.heard_at: float | None = None  # wall (monotonic) time of the flight controller's last heartbeat
        self.armed = False
        self.mode = ""
        self.fix_type = 0
        self.hdop = 0.0
        self.satellites = -1
        self.link_lost_at: float | None = None
        self.reconnects_s: list[float] = []
        self.refused: dict[str, int] = {}
        self.sent = 0
        self.heartbeats = 0
        self.failures = 0
        self.last_heading_at = -math.inf
        self.boot = time.monotonic()
        self.now = 0.0  # the service's clock, for the stamps of readings
        self._was_ready = ""
        self._thread = threading.Thread(target=self._run, name="mavlink", daemon=True)
        self._thread.start()

    # -- the link ----------------------------------------------------------------------------
    def _open(self):
        from pymavlink import mavutil

        p = self.params
        return mavutil.mavlink_connection(p.url, baud=p.baud, source_system=p.source_system,
                                          source_component=p.source_component, dialect="ardupilotmega")

    def _run(self):
        next_heartbeat = 0.0
        while not self._stop.is_set():
            if self.conn is None:
                try:
                    self.conn = self._open()
                    log.info("actuator: MAVLink link on %s", self.params.url)
                except Exception as exc:
                    self.failures += 1
                    if self.failures <= 3 or self.failures % 50 == 0:
                        log.warning("actuator: cannot open MAVLink %s: %s", self.params.url, exc)
                    self._stop.wait(self.params.reconnect_s)
                    continue
            wall = time.monotonic()
            try:
                if wall >= next_heartbeat:
                    next_heartbeat = wall + 1.0
                    with self._lock:
                        # MAV_TYPE_ONBOARD_CONTROLLER (18), MAV_AUTOPILOT_INVALID (8): a companion, not a GCS
                        self.conn.mav.heartbeat_send(18, 8, 0, 0, 4)
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except Exception as exc:  # a serial device pulled, a tcp peer gone
                if self._stop.is_set():
                    break
                self.failures += 1
                log.warning("actuator: MAVLink link failed: %s", exc)
                self._close_conn()
                self._stop.wait(self.params.reconnect_s)
                continue
            if msg is not None:
                self._take(msg)

    def _close_conn(self):
        c, self.conn = self.conn, None
        if c is not None:
            try:
                c.close()
            except Exception:
                pass

    def _take(self, msg) -> None:
        p = self.params
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if msg.get_srcSystem() != p.target_system or msg.get_srcComponent() != p.target_component:
            return  # another node on the link (a GCS, a camera)
        wall = time.monotonic()
        if kind == "HEARTBEAT":
            self.heartbeats += 1
            if self.heard_at is None or wall - self.heard_at > p.heartbeat_timeout_s:
                if self.link_lost_at is not None:
                    self.reconnects_s.append(wall - self.link_lost_at)
                    log.info("actuator: the flight controller is heard again after %.2f s", self.reconnects_s[-1])
                    self.link_lost_at = None
                else:
                    log.info("actuator: the flight controller is heard (system %d)", p.target_system)
            self.heard_at = wall
            self.armed = bool(msg.base_mode & ARMED)
            self.mode = ROVER_MODES.get(msg.custom_mode, str(msg.custom_mode))
        elif kind == "GPS_RAW_INT":
            self.fix_type = msg.fix_type
            self.hdop = msg.eph / 100.0 if msg.eph != 65535 else 0.0
            self.satellites = msg.satellites_visible if msg.satellites_visible != 255 else -1
        elif kind == "GLOBAL_POSITION_INT" and p.telemetry:
            quality = FIX_QUALITY.get(self.fix_type, 0)
            if quality == 0:
                self._refuse("no_fix", "the flight controller reports no GPS fix")
                return
            fix = m.GpsFix(stamp_s=max(0.0, self.now), latitude_deg=msg.lat / 1e7, longitude_deg=msg.lon / 1e7,
                           fix_quality=quality, hdop=min(100.0, self.hdop), satellites=min(255, self.satellites),
                           fix_mode=3 if self.fix_type >= 3 else 2,
                           speed_m_s=min(1000.0, math.hypot(msg.vx, msg.vy) / 100.0),
                           course_rad=math.atan2(msg.vy, msg.vx))
            self._push("sensors/gps/fix", fix)
        elif kind == "ATTITUDE" and p.telemetry:
            if self.now - self.last_heading_at < 1.0 / p.heading_rate_hz - 1e-3:
                return  # on the service's clock (simulated seconds in a simulation)
            self.last_heading_at = self.now
            yaw = (msg.yaw + math.pi) % (2 * math.pi) - math.pi
            self._push("sensors/ahrs/heading", m.Heading(stamp_s=max(0.0, self.now), heading_rad=yaw))

    def _push(self, suffix, msg):
        self._readings.append((suffix, msg))
        self.wake()

    def _refuse(self, reason, detail):
        n = self.refused[reason] = self.refused.get(reason, 0) + 1
        if n <= 5 or n % 100 == 0:
            log.warning("actuator: %s (%d so far)", detail, n)

    # -- the actuator's side -------------------------------------------------------------------
    @property
    def not_ready(self):
        if self.conn is None or self.heard_at is None:
            return "no_flight_controller"
        if time.monotonic() - self.heard_at > self.params.heartbeat_timeout_s:
            return "link_lost"
        if not self.armed:
            return "disarmed"
        if self.mode != "GUIDED":
            return f"mode_{self.mode.lower()}"
        return ""

    def poll(self, now):
        self.now = now
        reason = self.not_ready
        if reason != self._was_ready:
            if reason == "link_lost" and self.link_lost_at is None:
                self.link_lost_at = self.heard_at
                log.warning("actuator: no heartbeat from the flight controller for %.1f s: commanding nothing "
                            "(it stops by itself after 3 s without targets)", self.params.heartbeat_timeout_s)
            elif reason == "no_flight_controller":
                log.warning("actuator: no flight controller heard yet on %s: commanding nothing", self.params.url)
            elif reason:
                state = "disarmed" if reason == "disarmed" else f"in {self.mode}, not GUIDED"
                log.warning("actuator: the flight controller is %s: sonarnav commands nothing until its operator "
                            "arms it and sets GUIDED", state)
            else:
                log.info("actuator: the flight controller is armed and in GUIDED: commanding")
                try:
                    self._target(0.0, 0.0)  # neutral first, whatever was asked before
                except Exception as exc:
                    log.warning("actuator: cannot send a MAVLink target: %s", exc)
            self._was_ready = reason

    def readings(self):
        out = []
        while self._readings:
            out.append(self._readings.popleft())
        return out

    def _target(self, speed, yaw_rate) -> None:
        p = self.params
        with self._lock:
            self.conn.mav.set_position_target_local_ned_send(
                int((time.monotonic() - self.boot) * 1e3) & 0xFFFFFFFF, p.target_system, p.target_component,
                FRAME_BODY_NED, VELOCITY_AND_YAW_RATE, 0, 0, 0, speed, 0, 0, 0, 0, 0, 0, yaw_rate)

    def send(self, left, right, now):
        if self.not_ready:
            return False
        speed, yaw_rate = targets_for(left, right, self.params)
        try:
            self._target(speed, yaw_rate)
        except Exception as exc:
            self.failures += 1
            log.warning("actuator: cannot send a MAVLink target: %s", exc)
            return False
        self.sent += 1
        return True

    def detail(self):
        d = {"driver_sent": float(self.sent), "heartbeats": float(self.heartbeats), "armed": float(self.armed),
             "guided": float(self.mode == "GUIDED"), "gps_fix_type": float(self.fix_type),
             "link_failures": float(self.failures)}
        d.update({f"refused_{k}": float(v) for k, v in self.refused.items()})
        if self.reconnects_s:
            d["last_reconnect_s"] = self.reconnects_s[-1]
        return d

    def close(self):
        try:
            if self.conn is not None and not self.not_ready:
                self._target(0.0, 0.0)  # neutral: stop where it is
        except Exception:
            pass
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._close_conn()
