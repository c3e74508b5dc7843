"""The Oculus's links, non-blocking, for the sonar service's loop: the client a boat runs
(TCP to the head, its status broadcasts on UDP to find it) and the simulated head sonarnav's
simulator runs in its place. The protocol itself is oculus.py."""

from __future__ import annotations

import errno
import logging
import socket
import time
from dataclasses import dataclass

import numpy as np

from ..instruments.links import host_port
from . import oculus

log = logging.getLogger("sonarnav.services.sonar")
RETRY_S = 1.0  # a lost or refused connection is tried again this often
OUTBOX_LIMIT = 8 << 20  # the head drops pings while a slow client has this much unread


@dataclass(frozen=True)
class OculusLink:
    """[params.oculus] of the sonar service."""

    address: str = "auto"  # the head's HOST:PORT; "auto": the host its status broadcasts give, on TCP 52100
    status_listen: str = f"0.0.0.0:{oculus.STATUS_PORT}"  # auto: where the broadcasts arrive
    tcp_port: int = oculus.TCP_PORT  # auto: the head's port (52100 on every M-series)
    range_m: float = 30.0
    gain_percent: float = 50.0
    frequency: str = "high"  # "low" (master mode 1: wide, far) or "high" (master mode 2)
    ping_rate: str = "normal"  # normal (10 Hz), high (15), highest (40), low (5), lowest (2)
    bits: int = 8  # 8 or 16 (16 is scaled to 8 for the bus)
    keepalive_s: float = 1.0  # the fire message is sent again this often
    serve: str = ""  # sim: be the head: listen on HOST:PORT and send the connected client every ping
    status_to: str = ""  # sim: send the head's status datagram to HOST:PORT once a second

    def __post_init__(self):
        if self.address != "auto":
            host_port(self.address, "oculus.address")
        host_port(self.status_listen, "oculus.status_listen")
        if self.serve:
            host_port(self.serve, "oculus.serve")
        if self.status_to:
            host_port(self.status_to, "oculus.status_to")
        if self.frequency not in ("low", "high"):
            raise ValueError(f"oculus.frequency must be 'low' or 'high', not {self.frequency!r}")
        if self.ping_rate not in oculus.PING_RATES:
            raise ValueError(f"oculus.ping_rate must be one of {', '.join(oculus.PING_RATES)}, not {self.ping_rate!r}")
        if self.bits not in (8, 16):
            raise ValueError(f"oculus.bits must be 8 or 16, not {self.bits}")
        if not 0 < self.tcp_port < 65536:
            raise ValueError(f"oculus.tcp_port must be a port number, not {self.tcp_port}")
        if not (0 < self.range_m <= 300 and 0 <= self.gain_percent <= 100 and self.keepalive_s > 0):
            raise ValueError("oculus: range_m in (0, 300], gain_percent in [0, 100], keepalive_s positive")

    def fire(self) -> oculus.Fire:
        flags = oculus.FLAG_RANGE_IN_METRES | oculus.FLAG_SIMPLE_RETURN | (oculus.FLAG_16_BIT if self.bits == 16 else 0)
        return oculus.Fire(range_m=self.range_m, gain_percent=self.gain_percent,
                           master_mode=1 if self.frequency == "low" else 2,
                           ping_rate=oculus.PING_RATES[self.ping_rate], flags=flags)


class OculusClient:
    """Finds the head (or is told where it is), connects, asks it to ping, and returns the
    pings that arrive; reconnects when the link drops. Bad messages are counted and skipped."""

    def __init__(self, link: OculusLink):
        self.link = link
        self.fire = oculus.encode_fire(link.fire())
        self.head = None if link.address == "auto" else host_port(link.address, "oculus.address")
        self.status_sock = None
        if self.head is None:
            self.status_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.status_sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.status_sock.bind(host_port(link.status_listen, "oculus.status_listen"))
            self.status_sock.setblocking(False)
        self.sock: socket.socket | None = None
        self.connecting = False
        self.framer = oculus.Framer()
        self.next_try = 0.0
        self.last_fire = 0.0
        self.rejected = 0
        self.connections = 0
        self.statuses = 0

    @property
    def connected(self) -> bool:
        return self.sock is not None and not self.connecting

    def reject(self, what: str, exc: Exception) -> None:
        """Counted, and logged (the first ten, then every hundredth)."""
        self.rejected += 1
        if self.rejected <= 10 or self.rejected % 100 == 0:
            log.warning("sonar: rejected an Oculus %s (%d so far): %s", what, self.rejected, exc)

    def _discover(self) -> None:
        while self.status_sock is not None:
            try:
                data = self.status_sock.recv(4096)
            except BlockingIOError:
                return
            try:
                status = oculus.decode_status(data)
            except oculus.OculusError as exc:
                self.reject("status datagram", exc)
                continue
            self.statuses += 1
            if self.head is None or self.head[0] != status.ip_address:
                self.head = (status.ip_address, self.link.tcp_port)
                log.info("sonar: an Oculus (part %d, device %d) at %s", status.part_number, status.device_id,
                         status.ip_address)

    def _drop(self, why: str) -> None:
        if self.sock is not None:
            log.warning("sonar: Oculus link to %s:%d lost: %s; trying again every %.0f s", *self.head, why, RETRY_S)
            self.sock.close()
        self.sock, self.connecting = None, False
        self.framer = oculus.Framer()
        self.next_try = time.monotonic() + RETRY_S

    def _connect(self, now: float) -> None:
        if self.sock is None:
            if self.head is None or now < self.next_try:
                return
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.sock.setblocking(False)
            err = self.sock.connect_ex(self.head)
            if err not in (0, errno.EINPROGRESS):
                self.sock.close()
                self.sock, self.next_try = None, now + RETRY_S
                return
            self.connecting = True
        if self.connecting:
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err == 0:
                try:
                    self.sock.getpeername()
                except OSError:
                    return  # still connecting
                self.connecting = False
                self.connections += 1
                self.last_fire = 0.0
                log.info("sonar: connected to the Oculus at %s:%d", *self.head)
            else:
                self.sock.close()
                self.sock, self.connecting, self.next_try = None, False, now + RETRY_S

    def poll(self) -> list[oculus.PingResult]:
        now = time.monotonic()
        self._discover()
        self._connect(now)
        if not self.connected:
            return []
        pings = []
        try:
            if now - self.last_fire >= self.link.keepalive_s:
                self.sock.send(self.fire)  # a few dozen bytes: the socket's buffer takes them
                self.last_fire = now
            while True:
                data = self.sock.recv(1 << 20)
                if not data:
                    self._drop("the head closed the connection")
                    return pings
                skipped = self.framer.skipped_bytes
                for message in self.framer.feed(data):
                    try:
                        pings.append(oculus.decode_ping_result(message))
                    except oculus.OculusError as exc:
                        self.reject("message", exc)
                if self.framer.skipped_bytes > skipped:
                    self.reject("stream", oculus.OculusError(
                        f"{self.framer.skipped_bytes - skipped} byte(s) before the next message's id skipped"))
        except BlockingIOError:
            pass
        except OSError as exc:
            self._drop(str(exc))
        return pings

    def close(self) -> None:
        for s in (self.sock, self.status_sock):
            if s is not None:
                s.close()


class OculusHead:
    """The simulated head: one client at a time on `serve`; it pings for the client once the
    client has sent a fire message, and sends 8- or 16-bit images as the message asks."""

    def __init__(self, link: OculusLink, part_number: int = 1032):
        self.link = link
        self.part_number = part_number  # an M750d
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(host_port(link.serve, "oculus.serve"))
        self.server.listen(1)
        self.server.setblocking(False)
        self.status_to = host_port(link.status_to, "oculus.status_to") if link.status_to else None
        self.status_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if self.status_to else None
        self.client: socket.socket | None = None
        self.framer = oculus.Framer()
        self.fire: oculus.Fire | None = None
        self.outbox = bytearray()
        self.dropped = 0
        self.last_status = 0.0

    def poll(self) -> None:
        now = time.monotonic()
        if self.status_sock is not None and now - self.last_status >= 1.0:
            host = self.server.getsockname()[0]
            self.status_sock.sendto(oculus.encode_status(oculus.Status(1, self.part_number, host)), self.status_to)
            self.last_status = now
        try:
            conn, peer = self.server.accept()
            if self.client is not None:
                self.client.close()
            conn.setblocking(False)
            self.client, self.framer, self.fire, self.outbox = conn, oculus.Framer(), None, bytearray()
            log.info("sonar: simulated Oculus: a client from %s:%d", *peer)
        except BlockingIOError:
            pass
        if self.client is None:
            return
        try:
            while True:
                data = self.client.recv(65536)
                if not data:
                    self._lose("the client closed the connection")
                    return
                for message in self.framer.feed(data):
                    try:
                        fire = oculus.decode_fire(message)
                    except oculus.OculusError as exc:
                        log.warning("sonar: simulated Oculus: not a fire message: %s", exc)
                        continue
                    if self.fire is None:
                        log.info("sonar: simulated Oculus: pinging for the client (asked %.1f m, %d-bit)",
                                 fire.range_m, 16 if fire.flags & oculus.FLAG_16_BIT else 8)
                    self.fire = fire
        except BlockingIOError:
            pass
        except OSError as exc:
            self._lose(str(exc))
            return
        self._flush()

    def _lose(self, why: str) -> None:
        log.info("sonar: simulated Oculus: client gone (%s)", why)
        self.client.close()
        self.client, self.fire, self.outbox = None, None, bytearray()

    def _flush(self) -> None:
        while self.outbox and self.client is not None:
            try:
                sent = self.client.send(self.outbox)
            except BlockingIOError:
                return
            except OSError as exc:
                self._lose(str(exc))
                return
            del self.outbox[:sent]

    def send(self, ping_id: int, intensities: np.ndarray, beam_angles_rad: np.ndarray, range_resolution_m: float,
             sound_speed_m_s: float, frequency_hz: float, stamp_s: float) -> None:
        """One ping (sonarnav's beams x bins) to the client, if one has asked for pings."""
        self.poll()
        if self.fire is None:
            return
        if len(self.outbox) > OUTBOX_LIMIT:
            self.dropped += 1
            return
        image = intensities.T  # range-major
        if self.fire.flags & oculus.FLAG_16_BIT:
            image = image.astype(np.uint16) * 257
        result = oculus.PingResult(self.fire, ping_id & 0xFFFFFFFF, np.ascontiguousarray(image),
                                   np.asarray(beam_angles_rad, float), range_resolution_m, sound_speed_m_s,
                                   frequency_hz, ping_start_time_s=stamp_s)
        self.outbox += oculus.encode_ping_result(result)
        self._flush()

    def close(self) -> None:
        for s in (self.client, self.server, self.status_sock):
            if s is not None:
                s.close()
