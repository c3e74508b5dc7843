"""Messages: round trips, validation of malformed payloads, and old payloads still decoding."""

import math
from pathlib import Path

import msgpack
import numpy as np
import pytest

from samples import samples
from sonarnav.schemas import DecodeError, decode, encode
from sonarnav.schemas import keys as K
from sonarnav.schemas import messages as m

FIXTURES = Path(__file__).parent / "fixtures"
TYPES = {cls.__name__: cls for cls in m.ALL_MESSAGES}


def same(a, b):
    for f in a.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), f
        elif isinstance(x, list) and x and hasattr(x[0], "__dataclass_fields__"):
            assert len(x) == len(y), f
            for xi, yi in zip(x, y):
                same(xi, yi)
        else:
            assert x == y, f


@pytest.mark.parametrize("name", sorted(samples()))
def test_round_trip(name):
    msg = samples()[name]
    same(decode(TYPES[name], encode(msg)), msg)


@pytest.mark.parametrize("name", sorted(samples()))
def test_golden_fixtures_still_decode(name):
    """Payloads written by schema version 1 must decode forever (add fields with defaults)."""
    same(decode(TYPES[name], (FIXTURES / f"{name}.v1.msgpack").read_bytes()), samples()[name])


def test_every_topic_has_a_sample():
    assert {t.message.__name__ for t in K.TOPICS.values()} <= set(samples())


def raw(name):
    return msgpack.unpackb(encode(samples()[name]), raw=False)


def mutate(name, **changes):
    d = raw(name)
    d.update(changes)
    return msgpack.packb(d, use_bin_type=True)


@pytest.mark.parametrize("name, changes, field, words", [
    ("Heading", {"heading_rad": "north"}, "heading_rad", "expected a number"),
    ("Heading", {"heading_rad": math.nan}, "heading_rad", "NaN"),
    ("Heading", {"heading_rad": 99.0}, "heading_rad", "above the maximum"),
    ("GpsFix", {"latitude_deg": 91.0}, "latitude_deg", "above the maximum"),
    ("ThrustCommand", {"left": 256}, "left", "above the maximum"),
    ("ThrustCommand", {"left": 12.5}, "left", "expected an integer"),
    ("ThrustCommand", {"left": True}, "left", "expected an integer"),
    ("GuidanceCommand", {"state": "dancing"}, "state", "not one of"),
    ("Mission", {"goal_m": [1.0]}, "", "goal_m must be two"),
    ("Mission", {"start_m": [0.0, 1e12]}, "start_m[1]", "above the maximum"),
    ("Heading", {"type": "GpsFix"}, "type", "expected 'Heading'"),
    ("Heading", {"v": 2}, "v", "newer"),
    ("PoseEstimate", {"x_m": None}, "x_m", "expected a number"),
])
def test_malformed_fields_are_named(name, changes, field, words):
    with pytest.raises(DecodeError) as e:
        decode(TYPES[name], mutate(name, **changes))
    assert e.value.field == field and words in str(e.value)


def test_missing_field_is_named():
    d = raw("Heading")
    del d["heading_rad"]
    with pytest.raises(DecodeError, match="heading_rad: is missing"):
        decode(m.Heading, msgpack.packb(d))


def test_ping_array_checks():
    d = raw("SonarPing")
    bad = dict(d, intensities=dict(d["intensities"], data=d["intensities"]["data"][:-1]))
    with pytest.raises(DecodeError, match="does not fit"):
        decode(m.SonarPing, msgpack.packb(bad, use_bin_type=True))
    bad = dict(d, intensities=dict(d["intensities"], dtype="<f4"))
    with pytest.raises(DecodeError, match="dtype float32 where uint8"):
        decode(m.SonarPing, msgpack.packb(bad, use_bin_type=True))
    angles = np.frombuffer(d["beam_angles_rad"]["data"], "<f4").copy()
    angles[3] = np.nan
    bad = dict(d, beam_angles_rad=dict(d["beam_angles_rad"], data=angles.tobytes()))
    with pytest.raises(DecodeError, match="beam_angles_rad: contains NaN"):
        decode(m.SonarPing, msgpack.packb(bad, use_bin_type=True))
    short = np.linspace(-1, 1, 119).astype("<f4")
    bad = dict(d, beam_angles_rad={"dtype": "<f4", "shape": [119], "data": short.tobytes()})
    with pytest.raises(DecodeError, match="119 beam angles for 120 beams"):
        decode(m.SonarPing, msgpack.packb(bad, use_bin_type=True))


@pytest.mark.parametrize("payload", [b"", b"\xc1", b"\x92\x01\x02", b"not msgpack at all", b"\xde\xff"])
def test_garbage_is_rejected_cleanly(payload):
    with pytest.raises(DecodeError):
        decode(m.Obstacles, payload)


def test_unknown_fields_are_skipped_for_forward_compatibility():
    msg = decode(m.Heading, mutate("Heading", added_in_v1_5=[1, 2, 3]))
    assert msg.heading_rad == 0.25


def test_keys_carry_the_vehicle():
    assert K.key("boat-7", "control/thrust") == "sonarnav/boat-7/control/thrust"
    with pytest.raises(ValueError):
        K.key("boat/7", "control/thrust")
    with pytest.raises(KeyError):
        K.key("boat7", "control/warp")
