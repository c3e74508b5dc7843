"""The Pololu Maestro USB servo controller driving the ESCs (the common choice on small
boats): its compact serial protocol (Pololu's Maestro user's guide, "Serial Servo
Commands"), and the thruster driver that uses it.

- Set Target: 0x84, channel, target low 7 bits, target high 7 bits; the target is the
  pulse width in quarter-microseconds (1500 us -> 6000).
- Get Errors: 0xA1; the Maestro answers two bytes (error bits, low byte first). It is
  asked once a second: a Maestro that stops answering is a link that is lost.

Configure the Maestro itself (Maestro Control Center) with a serial timeout of about
0.5 s and each thruster channel's "on timeout / startup" set to the neutral pulse: then
the ESCs go neutral even if this computer dies.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from ..instruments.links import Link, LinkParams
from .core import NEUTRAL, PwmParams, command_to_pulse_us
from .drivers import ThrusterDriver

log = logging.getLogger("sonarnav")

SET_TARGET = 0x84
GET_ERRORS = 0xA1


def set_target(channel: int, pulse_us: float) -> bytes:
    q = int(round(pulse_us * 4))
    if not (0 <= channel <= 23) or not (0 <= q <= 0x3FFF):
        raise ValueError(f"channel {channel} or target {q} out of the protocol's range")
    return bytes((SET_TARGET, channel, q & 0x7F, (q >> 7) & 0x7F))


def decode_commands(data: bytes) -> tuple[list[tuple[int, int]], int, bytes]:
    """Parse a controller's input: ([(channel, quarter-us), ...], get-errors requests,
    the unparsed tail). Bytes that start no command are skipped (the simulator's side)."""
    targets, errors, i = [], 0, 0
    while i < len(data):
        b = data[i]
        if b == SET_TARGET:
            if len(data) - i < 4:
                break
            ch, lo, hi = data[i + 1], data[i + 2], data[i + 3]
            if ch < 0x80 and lo < 0x80 and hi < 0x80:
                targets.append((ch, lo | (hi << 7)))
                i += 4
                continue
            i += 1
            continue
        if b == GET_ERRORS:
            errors += 1
        i += 1
    return targets, errors, bytes(data[i:])


@dataclass(frozen=True)
class MaestroParams:
    link: LinkParams = LinkParams(kind="serial", device="/dev/sonarnav-maestro", baud=115200)
    left_channel: int = 0
    right_channel: int = 1
    reverse_left: bool = False
    reverse_right: bool = False
    pwm: PwmParams = PwmParams()
    answer_timeout_s: float = 2.0  # the Maestro has not answered Get Errors for this long: link lost

    def __post_init__(self):
        if self.link.kind != "serial":
            raise ValueError("the Maestro is a serial device (link.kind = \"serial\")")
        if not (0 <= self.left_channel <= 23 and 0 <= self.right_channel <= 23) or \
                self.left_channel == self.right_channel:
            raise ValueError("left_channel and right_channel must be two different channels 0..23")
        if self.answer_timeout_s <= 0:
            raise ValueError("answer_timeout_s must be positive")


class MaestroDriver(ThrusterDriver):
    def __init__(self, params: MaestroParams, wake=lambda: None):
        self.params = params
        self.sent = 0
        self.errors_reported = 0
        self.error_bits = 0
        self.unanswered_since: float | None = None
        self.next_query = 0.0
        self.replies = bytearray()
        self.link = Link(params.link, "actuator: maestro", wake=wake, on_open=self._on_open).start()

    def _frame(self, left: int, right: int) -> bytes:
        p = self.params
        return (set_target(p.left_channel, command_to_pulse_us(left, p.pwm, p.reverse_left))
                + set_target(p.right_channel, command_to_pulse_us(right, p.pwm, p.reverse_right)))

    def _on_open(self, link: Link) -> None:
        link.write(self._frame(NEUTRAL, NEUTRAL))  # whatever it held before: neutral first
        self.unanswered_since = None
        self.replies = bytearray()
        log.info("actuator: maestro neutral on %s", self.params.link.device)

    def send(self, left, right, now):
        ok = self.link.write(self._frame(left, right))
        self.sent += ok
        return ok

    def poll(self, now):
        for _, data in self.link.take():
            self.replies += data
        while len(self.replies) >= 2:  # Get Errors answers: two bytes, low first
            bits = self.replies[0] | (self.replies[1] << 8)
            del self.replies[:2]
            self.unanswered_since = None
            if bits and bits != self.error_bits:
                self.errors_reported += 1
                log.warning("actuator: the Maestro reports error bits 0x%04x", bits)
            self.error_bits = bits
        wall = time.monotonic()
        if self.link.connected and wall >= self.next_query:
            self.next_query = wall + 1.0
            if self.unanswered_since is None:
                self.unanswered_since = wall
            self.link.write(bytes((GET_ERRORS,)))

    @property
    def not_ready(self):
        if not self.link.connected:
            return "link_down"
        if self.unanswered_since is not None and time.monotonic() - self.unanswered_since > self.params.answer_timeout_s:
            return "no_answer"
        return ""

    def detail(self):
        d = {"driver_sent": float(self.sent), "link_up": float(self.link.connected),
             "link_opens": float(self.link.opens), "link_failures": float(self.link.failures),
             "maestro_error_bits": float(self.error_bits), "maestro_errors_reported": float(self.errors_reported)}
        if self.link.reconnect_s:
            d["last_reconnect_s"] = self.link.reconnect_s[-1]
        return d

    def close(self):
        self.link.write(self._frame(NEUTRAL, NEUTRAL))
        time.sleep(0.02)  # let the bytes leave before the port closes
        self.link.close()
