"""The Blueprint Subsea Oculus M-series protocol, as its public header describes it (Oculus.h
of Blueprint's GPL Oculus Viewer): every structure packed, little-endian.

A client connects to the head on TCP 52100 and sends SimpleFire messages (what range, gain and
ping rate to use); the head answers each ping with a SimplePingResult (version 1) or
SimplePingResult2 (version 2): the fire message echoed, the ping's metadata, the beams'
bearings (int16, 0.01 degree) and the image, range-major (one line of beams per range), 8 or
16 bits, each line optionally led by a 4-byte gain. The head broadcasts an OculusStatusMsg on
UDP 52102 about once a second, which tells a client where it is.

Pure: bytes in, messages out, every header checked. OculusError says what is wrong.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

OCULUS_ID = 0x4F53
MSG_SIMPLE_FIRE = 0x15
MSG_SIMPLE_PING_RESULT = 0x23
TCP_PORT = 52100
STATUS_PORT = 52102

HEADER = struct.Struct("<HHHHHIH")  # oculusId, srcDeviceId, dstDeviceId, msgId, msgVersion, payloadSize, partNumber
FIRE = struct.Struct("<BBBBBdddd")  # masterMode, pingRate, networkSpeed, gammaCorrection, flags, range, gain, c, salinity
FIRE2_EXTRA = struct.Struct("<I2II5I")  # extFlags, reserved0[2], beaconLocatorFrequency, reserved1[5]
# pingId, status, frequency, temperature, pressure, speedOfSoundUsed, pingStartTime (u32), dataSize,
# rangeResolution, nRanges, nBeams, imageOffset, imageSize, messageSize
RESULT1 = struct.Struct("<IIddddIBdHHIII")
# pingId, status, frequency, temperature, pressure, heading, pitch, roll, speedOfSoundUsed, pingStartTime
# (double), dataSize, rangeResolution, nRanges, nBeams, spare0-3, imageOffset, imageSize, messageSize
RESULT2 = struct.Struct("<IIddddddddBdHHIIIIIII")
# deviceId, deviceType, partNumber, status, versionInfo (6 x u32), ipAddr, ipMask, connectedIpAddr,
# macAddr (6 bytes), temperature0-7, pressure
STATUS = struct.Struct("<IHHI6IIII6B8dd")

FIRE1_SIZE = HEADER.size + FIRE.size
FIRE2_SIZE = FIRE1_SIZE + FIRE2_EXTRA.size
RESULT1_SIZE = FIRE1_SIZE + RESULT1.size
RESULT2_SIZE = FIRE2_SIZE + RESULT2.size
STATUS_SIZE = HEADER.size + STATUS.size

# SimpleFire flags, as the Oculus Viewer sets them
FLAG_RANGE_IN_METRES = 0x01  # else percent of the maximum
FLAG_16_BIT = 0x02
FLAG_SEND_GAIN = 0x04  # each range line led by its 4-byte gain
FLAG_SIMPLE_RETURN = 0x08  # answer with SimplePingResult (not the full PingResult)
PING_RATES = {"normal": 0, "high": 1, "highest": 2, "low": 3, "lowest": 4, "standby": 5}
MAX_MESSAGE = 16 << 20  # larger than any image the M-series makes (512 beams x 2000 ranges x 2 bytes)
MAX_BEAMS, MAX_RANGES = 1024, 8192


class OculusError(ValueError):
    pass


@dataclass(frozen=True)
class Header:
    msg_id: int
    version: int
    payload_size: int
    src_device: int = 0
    dst_device: int = 0
    part_number: int = 0

    def pack(self) -> bytes:
        return HEADER.pack(OCULUS_ID, self.src_device, self.dst_device, self.msg_id, self.version, self.payload_size,
                           self.part_number)


def read_header(data: bytes) -> Header:
    if len(data) < HEADER.size:
        raise OculusError(f"{len(data)} bytes: shorter than the {HEADER.size}-byte message header")
    oculus_id, src, dst, msg_id, version, payload, part = HEADER.unpack_from(data)
    if oculus_id != OCULUS_ID:
        raise OculusError(f"oculusId 0x{oculus_id:04x}, not 0x{OCULUS_ID:04x}: not an Oculus message")
    if payload > MAX_MESSAGE:
        raise OculusError(f"payloadSize {payload} bytes: larger than any Oculus message")
    return Header(msg_id, version, payload, src, dst, part)


@dataclass(frozen=True)
class Fire:
    """What the client asks of the head (OculusSimpleFireMessage, version 1 or 2)."""

    range_m: float = 30.0
    gain_percent: float = 50.0
    speed_of_sound_m_s: float = 1500.0  # 0: the head's own
    salinity_ppt: float = 35.0
    master_mode: int = 2  # 1: low frequency (wide, long range), 2: high frequency
    ping_rate: int = PING_RATES["normal"]
    flags: int = FLAG_RANGE_IN_METRES | FLAG_SIMPLE_RETURN
    gamma: int = 0xFF
    network_speed: int = 0xFF
    version: int = 2
    ext_flags: int = 0

    def body(self) -> bytes:
        out = FIRE.pack(self.master_mode, self.ping_rate, self.network_speed, self.gamma, self.flags, self.range_m,
                        self.gain_percent, self.speed_of_sound_m_s, self.salinity_ppt)
        if self.version == 2:
            out += FIRE2_EXTRA.pack(self.ext_flags, 0, 0, 0, 0, 0, 0, 0, 0)
        return out


def encode_fire(fire: Fire) -> bytes:
    body = fire.body()
    return Header(MSG_SIMPLE_FIRE, fire.version, len(body)).pack() + body


def _fire_from(data: bytes, version: int) -> Fire:
    mode, rate, speed, gamma, flags, rng, gain, c, sal = FIRE.unpack_from(data, HEADER.size)
    ext = FIRE2_EXTRA.unpack_from(data, FIRE1_SIZE)[0] if version == 2 else 0
    return Fire(rng, gain, c, sal, mode, rate, flags, gamma, speed, version, ext)


def _header_of(data: bytes, msg_id: int, name: str, sizes: dict[int, int]) -> tuple[Header, int]:
    """The header of a `name` message, and the fixed size its version has."""
    h = read_header(data)
    if h.msg_id != msg_id:
        raise OculusError(f"msgId 0x{h.msg_id:02x}, not a {name} (0x{msg_id:02x})")
    size = sizes.get(h.version)
    if size is None:
        raise OculusError(f"{name} version {h.version}: only {', '.join(map(str, sizes))} are known")
    return h, size


def decode_fire(data: bytes) -> Fire:
    h, size = _header_of(data, MSG_SIMPLE_FIRE, "SimpleFire", {1: FIRE1_SIZE, 2: FIRE2_SIZE})
    if len(data) != size or h.payload_size != size - HEADER.size:
        raise OculusError(f"SimpleFire {h.version} of {len(data)} bytes (payloadSize {h.payload_size}): it is "
                          f"{size} bytes")
    fire = _fire_from(data, h.version)
    if not (math.isfinite(fire.range_m) and fire.range_m > 0):
        raise OculusError(f"SimpleFire range {fire.range_m}: must be positive")
    return fire


@dataclass
class PingResult:
    """One ping (SimplePingResult or SimplePingResult2): `image` is range-major, n_ranges x
    n_beams, uint8 or uint16; `gains` the lines' gains when the head sent them."""

    fire: Fire
    ping_id: int
    image: np.ndarray
    bearings_rad: np.ndarray
    range_resolution_m: float
    speed_of_sound_m_s: float
    frequency_hz: float = 750e3
    ping_start_time_s: float = 0.0
    temperature_c: float = 15.0
    pressure_bar: float = 0.0
    heading_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    status: int = 0
    gains: np.ndarray | None = field(default=None)

    @property
    def version(self) -> int:
        return self.fire.version


def encode_ping_result(r: PingResult) -> bytes:
    """The head's answer to a fire message, as version `r.fire.version` lays it out."""
    n_ranges, n_beams = r.image.shape
    data_size = {np.dtype(np.uint8): 0, np.dtype(np.uint16): 1}[r.image.dtype]
    bearings = np.round(np.degrees(r.bearings_rad) * 100).astype("<i2").tobytes()
    rows = r.image.astype(r.image.dtype.newbyteorder("<"))
    if r.gains is not None:
        lines = np.frombuffer(np.asarray(r.gains, "<f4").tobytes(), np.uint8).reshape(n_ranges, 4)
        image = np.hstack([lines, rows.view(np.uint8).reshape(n_ranges, -1)]).tobytes()
    else:
        image = rows.tobytes()
    fixed = RESULT2_SIZE if r.version == 2 else RESULT1_SIZE
    offset = fixed + len(bearings)
    size = offset + len(image)
    fire = r.fire.body()
    if r.version == 2:
        meta = RESULT2.pack(r.ping_id, r.status, r.frequency_hz, r.temperature_c, r.pressure_bar, r.heading_deg,
                            r.pitch_deg, r.roll_deg, r.speed_of_sound_m_s, r.ping_start_time_s, data_size,
                            r.range_resolution_m, n_ranges, n_beams, 0, 0, 0, 0, offset, len(image), size)
    else:
        meta = RESULT1.pack(r.ping_id, r.status, r.frequency_hz, r.temperature_c, r.pressure_bar,
                            r.speed_of_sound_m_s, int(r.ping_start_time_s) & 0xFFFFFFFF, data_size,
                            r.range_resolution_m, n_ranges, n_beams, offset, len(image), size)
    head = Header(MSG_SIMPLE_PING_RESULT, r.version, size - HEADER.size).pack()
    return head + fire + meta + bearings + image


def decode_ping_result(data: bytes) -> PingResult:
    """A SimplePingResult (1 or 2), with every size, offset and value checked. Real heads send
    msgVersion 0 for the version-1 layout (liboculus reads 0 as 1), and fill fields the Viewer
    ignores as they like (an echoed ping rate outside the enumeration, meaningless temperature
    and pressure): those are carried as sent, not judged."""
    h, fixed = _header_of(data, MSG_SIMPLE_PING_RESULT, "SimplePingResult",
                          {0: RESULT1_SIZE, 1: RESULT1_SIZE, 2: RESULT2_SIZE})
    if len(data) < fixed:
        raise OculusError(f"SimplePingResult{h.version} of {len(data)} bytes: its fixed part alone is {fixed}")
    if h.payload_size != len(data) - HEADER.size:
        raise OculusError(f"payloadSize {h.payload_size}, but the message has {len(data) - HEADER.size} bytes "
                          "after its header")
    fire = _fire_from(data, h.version or 1)
    start = FIRE2_SIZE if h.version == 2 else FIRE1_SIZE
    if h.version == 2:
        (ping_id, status, freq, temp, press, heading, pitch, roll, c, t0, data_size, res, n_ranges, n_beams,
         _, _, _, _, offset, image_size, message_size) = RESULT2.unpack_from(data, start)
    else:
        (ping_id, status, freq, temp, press, c, t0, data_size, res, n_ranges, n_beams, offset, image_size,
         message_size) = RESULT1.unpack_from(data, start)
        heading = pitch = roll = 0.0
    if message_size != len(data):
        raise OculusError(f"messageSize {message_size}, but the message has {len(data)} bytes")
    if data_size not in (0, 1):
        raise OculusError(f"dataSize {data_size} ({8 * (data_size + 1)}-bit samples): only 8 and 16 bits are read")
    if not (1 <= n_beams <= MAX_BEAMS and 1 <= n_ranges <= MAX_RANGES):
        raise OculusError(f"{n_beams} beams x {n_ranges} ranges: outside 1-{MAX_BEAMS} x 1-{MAX_RANGES}")
    if not (math.isfinite(res) and 0 < res <= 10.0):
        raise OculusError(f"rangeResolution {res} m: not in (0, 10]")
    if not (math.isfinite(c) and 1300.0 <= c <= 1700.0):
        raise OculusError(f"speedOfSoundUsed {c} m/s: not in 1300-1700")
    bearings_end = fixed + 2 * n_beams
    if offset < bearings_end:
        raise OculusError(f"imageOffset {offset} overlaps the {n_beams} bearings ending at byte {bearings_end}")
    if offset + image_size > len(data):
        raise OculusError(f"the image ({image_size} bytes at {offset}) runs past the message's {len(data)} bytes")
    sample = data_size + 1
    line = n_beams * sample
    if image_size == n_ranges * line:
        with_gain = False
    elif image_size == n_ranges * (line + 4):
        with_gain = True  # each line led by its gain (SimpleFire flag 0x04)
    else:
        raise OculusError(f"imageSize {image_size} bytes is not {n_ranges} ranges x {n_beams} beams x {sample} "
                          f"byte(s), with or without a 4-byte gain per line")
    bearings = np.frombuffer(data, "<i2", n_beams, fixed).astype(np.float64) / 100.0
    if n_beams > 1 and np.any(np.diff(bearings) <= 0):
        raise OculusError("the bearings do not increase from port to starboard")
    if np.any(np.abs(bearings) >= 90.0):
        raise OculusError(f"a bearing of {bearings[np.argmax(np.abs(bearings))]:.2f} deg: beyond +-90")
    raw = np.frombuffer(data, np.uint8, image_size, offset).reshape(n_ranges, -1)
    gains = None
    if with_gain:
        gains = raw[:, :4].copy().view("<f4").ravel().astype(np.float32)
        raw = raw[:, 4:]
    image = raw.copy().view("<u2" if sample == 2 else np.uint8).astype(np.uint16 if sample == 2 else np.uint8)
    return PingResult(fire, ping_id, image, np.radians(bearings), res, c, freq, t0, temp, press, heading, pitch,
                      roll, status, gains)


def sonar_image(r: PingResult) -> np.ndarray:
    """sonarnav's beams x bins, 8 bits: the range-major image turned, 16-bit samples scaled."""
    image = r.image.T
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    return np.ascontiguousarray(image)


@dataclass(frozen=True)
class Status:
    """The head's broadcast (OculusStatusMsg): who it is, and where."""

    device_id: int
    part_number: int
    ip_address: str
    ip_mask: str = "255.255.255.0"
    connected_ip: str = "0.0.0.0"
    status: int = 0
    device_type: int = 1  # an imaging sonar
    temperatures_c: tuple[float, ...] = (20.0,) * 8
    pressure_bar: float = 0.0


def _ip_to_u32(text: str) -> int:
    parts = [int(p) for p in text.split(".")]
    if len(parts) != 4 or not all(0 <= p <= 255 for p in parts):
        raise OculusError(f"{text!r}: not an IPv4 address")
    return parts[0] | parts[1] << 8 | parts[2] << 16 | parts[3] << 24  # network order in memory


def _u32_to_ip(v: int) -> str:
    return ".".join(str((v >> s) & 0xFF) for s in (0, 8, 16, 24))


def encode_status(s: Status) -> bytes:
    body = STATUS.pack(s.device_id, s.device_type, s.part_number, s.status, 0, 0, 0, 0, 0, 0,
                       _ip_to_u32(s.ip_address), _ip_to_u32(s.ip_mask), _ip_to_u32(s.connected_ip),
                       0, 0, 0, 0, 0, 0, *s.temperatures_c, s.pressure_bar)
    return Header(0, 0, len(body), part_number=s.part_number).pack() + body


def decode_status(data: bytes) -> Status:
    """A status datagram: the Oculus Viewer takes one of exactly this size with the right id."""
    if len(data) != STATUS_SIZE:
        raise OculusError(f"a status datagram of {len(data)} bytes: OculusStatusMsg is {STATUS_SIZE}")
    read_header(data)
    v = STATUS.unpack_from(data, HEADER.size)
    return Status(device_id=v[0], device_type=v[1], part_number=v[2], status=v[3], ip_address=_u32_to_ip(v[10]),
                  ip_mask=_u32_to_ip(v[11]), connected_ip=_u32_to_ip(v[12]), temperatures_c=tuple(v[19:27]),
                  pressure_bar=v[27])


class Framer:
    """Cuts a TCP byte stream into whole messages. What does not start with the Oculus id is
    skipped up to the next one (counted in `skipped_bytes`); a header whose size is absurd
    is skipped likewise."""

    def __init__(self):
        self.buffer = bytearray()
        self.skipped_bytes = 0

    def feed(self, data: bytes) -> list[bytes]:
        self.buffer += data
        out = []
        while True:
            start = self.buffer.find(b"\x53\x4f")  # OCULUS_ID, little-endian
            if start < 0:
                keep = 1 if self.buffer[-1:] == b"\x53" else 0  # half an id may end the buffer
                self.skipped_bytes += len(self.buffer) - keep
                del self.buffer[:len(self.buffer) - keep]
                return out
            if start:
                self.skipped_bytes += start
                del self.buffer[:start]
            if len(self.buffer) < HEADER.size:
                return out
            payload = HEADER.unpack_from(self.buffer)[5]
            if payload > MAX_MESSAGE:
                self.skipped_bytes += 2
                del self.buffer[:2]
                continue
            size = HEADER.size + payload
            if len(self.buffer) < size:
                return out
            out.append(bytes(self.buffer[:size]))
            del self.buffer[:size]
