"""Byte links to instruments: a serial port (pyserial), a UDP port or a TCP connection,
read by a thread of its own and reopened with backoff when the device goes away (a USB
cable pulled and plugged in again, a gpsd restarted).

A link knows nothing of what the bytes mean. The service that owns it drains what arrived
(`take()`, each chunk with the wall time it arrived at) from its main loop and writes
through `write()`; `wake` (the runtime's) is called when bytes arrive so that the main loop
does not wait for its next tick.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

log = logging.getLogger("sonarnav")

KINDS = ("serial", "udp", "tcp")


def host_port(text: str, what: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{what} must be HOST:PORT, not {text!r}")
    return host, int(port)


@dataclass(frozen=True)
class LinkParams:
    kind: str = "serial"  # "serial" (device, baud), "udp" (listen), "tcp" (connect)
    device: str = "/dev/ttyUSB0"  # serial: prefer /dev/serial/by-id/... or a udev symlink
    baud: int = 4800  # serial: NMEA 0183's standard rate; GNSS receivers often use 9600-115200
    listen: str = "0.0.0.0:10110"  # udp: where the instrument sends (10110 is NMEA-over-IP's port)
    connect: str = "127.0.0.1:2947"  # tcp: the server (gpsd's port)
    backoff_min_s: float = 0.25  # the first retry after a lost device; doubles up to backoff_max_s
    backoff_max_s: float = 1.0  # a device plugged in again is open within about this long

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, not {self.kind!r}")
        if self.kind == "serial" and not self.device:
            raise ValueError("a serial link needs device")
        if self.baud not in (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600):
            raise ValueError(f"baud {self.baud} is not a standard rate")
        if self.kind == "udp":
            host_port(self.listen, "listen")
        if self.kind == "tcp":
            host_port(self.connect, "connect")
        if not (0 < self.backoff_min_s <= self.backoff_max_s):
            raise ValueError("backoff_min_s must be positive and at most backoff_max_s")

    def describe(self) -> str:
        if self.kind == "serial":
            return f"serial {self.device} at {self.baud} baud"
        return f"udp {self.listen}" if self.kind == "udp" else f"tcp {self.connect}"


class Link:
    """One instrument link. `on_open(link)` runs in the reader thread each time the link
    opens (gpsd's ?WATCH; a thruster controller's neutral)."""

    def __init__(self, params: LinkParams, name: str, wake: Callable[[], None] = lambda: None,
                 on_open: Callable[["Link"], None] | None = None, max_queue: int = 4096):
        self.params = params
        self.name = name
        self.wake = wake
        self.on_open = on_open
        self._chunks: deque[tuple[float, bytes]] = deque(maxlen=max_queue)
        self._lock = threading.Lock()
        self._wlock = threading.Lock()  # the owner and on_open (the reader thread) both write
        self._stop = threading.Event()
        self._handle = None  # serial.Serial or socket
        self.connected = False
        self.opens = 0  # times the link opened (1 + reconnections)
        self.failures = 0  # times it failed or could not be opened
        self.bytes_in = 0
        self.last_error = ""
        self.lost_at: float | None = None  # when (monotonic) the link was last lost
        self.reconnect_s: list[float] = []  # lost -> open again, each time
        self._thread = threading.Thread(target=self._run, name=f"link-{name}", daemon=True)

    # -- the owner's side --------------------------------------------------------------------
    def start(self) -> "Link":
        self._thread.start()
        return self

    def take(self) -> list[tuple[float, bytes]]:
        with self._lock:
            out = list(self._chunks)
            self._chunks.clear()
        return out

    def write(self, data: bytes) -> bool:
        """False when the link is down or the write failed (the reader thread reopens it)."""
        h = self._handle
        # before the link counts as open, only its own thread writes (on_open's neutral goes first)
        if h is None or not (self.connected or threading.current_thread() is self._thread):
            return False
        try:
            with self._wlock:
                if self.params.kind == "serial":
                    h.write(data)
                elif self.params.kind == "tcp":
                    h.sendall(data)
                else:
                    return False  # a udp link only listens
            return True
        except Exception as exc:  # serial.SerialException, OSError
            self._lost(f"write failed: {exc}")
            return False

    def close(self) -> None:
        self._stop.set()
        self._close_handle()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)

    # -- the reader thread -------------------------------------------------------------------
    def _open(self):
        p = self.params
        if p.kind == "serial":
            import serial

            # exclusive: a second process on the same port would steal half the bytes
            return serial.Serial(p.device, p.baud, timeout=0.2, exclusive=True)
        if p.kind == "udp":
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(host_port(p.listen, "listen"))
            s.settimeout(0.2)
            return s
        s = socket.create_connection(host_port(p.connect, "connect"), timeout=2.0)
        s.settimeout(0.2)
        return s

    def _read(self, h) -> bytes:
        if self.params.kind == "serial":
            data = h.read(max(1, h.in_waiting))
            if not data and not h.is_open:
                raise OSError("port closed")
            return data
        try:
            data = h.recv(65536)
        except socket.timeout:
            return b""
        if not data and self.params.kind == "tcp":
            raise OSError("the server closed the connection")
        return data

    def _close_handle(self) -> None:
        h, self._handle = self._handle, None
        self.connected = False
        if h is not None:
            try:
                h.close()
            except Exception:
                pass

    def _lost(self, why: str) -> None:
        if self.connected:
            self.lost_at = time.monotonic()
            log.warning("%s: lost %s: %s", self.name, self.params.describe(), why)
        self.last_error = why
        self.failures += 1
        self._close_handle()

    def _run(self) -> None:
        backoff = self.params.backoff_min_s
        while not self._stop.is_set():
            if self._handle is None:
                try:
                    self._handle = self._open()
                except Exception as exc:
                    self.last_error = f"cannot open {self.params.describe()}: {exc}"
                    self.failures += 1
                    if self.failures <= 3 or self.failures % 50 == 0:
                        log.warning("%s: %s (trying again in %.2g s)", self.name, self.last_error, backoff)
                    self._stop.wait(backoff)
                    backoff = min(2 * backoff, self.params.backoff_max_s)
                    continue
                if self.on_open is not None:
                    try:
                        self.on_open(self)
                    except Exception as exc:
                        self._lost(f"on open: {exc}")
                        continue
                self.connected = True
                self.opens += 1
                backoff = self.params.backoff_min_s
                if self.lost_at is not None:
                    self.reconnect_s.append(time.monotonic() - self.lost_at)
                    log.info("%s: %s open again after %.2f s", self.name, self.params.describe(),
                             self.reconnect_s[-1])
                    self.lost_at = None
                else:
                    log.info("%s: %s open", self.name, self.params.describe())
            try:
                data = self._read(self._handle)
            except Exception as exc:
                if self._stop.is_set():
                    break
                self._lost(str(exc) or type(exc).__name__)  # it was open: _lost notes when
                self._stop.wait(self.params.backoff_min_s)
                continue
            if data:
                self.bytes_in += len(data)
                with self._lock:
                    self._chunks.append((time.time(), data))
                self.wake()
