"""Messages: round trips, validation of malformed payloads, and old payloads still decoding."""

import math
from pathlib import Path

import msgpack
import numpy as np
import pytest

from helpers import samples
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


# --- the compiled decoder and the reference decoder agree ------------------------------

ODD_VALUES = [None, True, False, 0, -1, 1, 2**40, -2**62, 0.5, -1e300, 1e300, math.nan, math.inf, -math.inf,
              "", "circle", "x" * 3, b"\x00\x01", [], [1.0], [1.0, 2.0], [0.0, 0.0, 0.0], ["a", 1], {},
              {"a": 1}, {"dtype": "<f8", "shape": [0, 2], "data": b""},
              {"dtype": "<f8", "shape": [1, 2], "data": b"\x00" * 16},
              {"dtype": "<f8", "shape": [1, 2], "data": b"\x00" * 15},
              {"dtype": "|u1", "shape": [2, 2], "data": b"\x00" * 4},
              {"dtype": "zz", "shape": [1], "data": b"\x00"},
              {"dtype": "<f8", "shape": [-1], "data": b""}]


def both_decoders(cls, payload):
    """(compiled result or None, reference result or None)."""
    from sonarnav.schemas import codec
    try:
        fast = codec._decode_compiled(cls, payload)
    except codec._REFUSALS:
        fast = None
    try:
        slow = codec.decode_reference(cls, payload)
    except DecodeError:
        slow = None
    return fast, slow


def mutations(name, rng):
    """Payloads one change away from a valid message: a field, a nested field or an array part replaced."""
    base = raw(name)
    for key in list(base):
        for value in ODD_VALUES:
            yield dict(base, **{key: value})
        value = base[key]
        if isinstance(value, dict) and "data" in value:  # an array: its parts
            for part, odd in [("dtype", "<f4"), ("dtype", "<i8"), ("shape", [1]), ("shape", [value["shape"][0], 3]),
                              ("data", value["data"][:-1]), ("data", value["data"] + b"\x00")]:
                yield dict(base, **{key: dict(value, **{part: odd})})
            kind = np.dtype(value["dtype"]).kind
            odds = {"f": (math.nan, math.inf, -math.inf, -1e12, 1e12), "i": (-1, -2**31, 2**31 - 1)}.get(kind, ())
            size = np.frombuffer(value["data"], value["dtype"]).size
            for odd in odds:  # first, last and anywhere: the extremes are found wherever they are
                for at in {0, size - 1, int(rng.integers(size))} if size else ():
                    arr = np.frombuffer(value["data"], value["dtype"]).copy()
                    arr.flat[at] = odd
                    yield dict(base, **{key: dict(value, data=arr.tobytes())})
        if isinstance(value, list) and value and isinstance(value[0], dict):  # nested messages
            for inner in list(value[0]):
                for odd in ODD_VALUES[:16]:
                    yield dict(base, **{key: [dict(value[0], **{inner: odd})] + value[1:]})
    yield {k: v for k, v in base.items() if k != "type"}
    yield dict(base, unknown_field=[1, 2])


@pytest.mark.parametrize("name", sorted(samples()))
def test_the_compiled_decoder_agrees_with_the_reference(name):
    """They accept and refuse the same payloads and build the same message: the fast one may
    not let through what the reference refuses, nor refuse what it takes."""
    rng = np.random.default_rng(7)
    cls = TYPES[name]
    n = 0
    for changed in mutations(name, rng):
        payload = msgpack.packb(changed, use_bin_type=True)
        fast, slow = both_decoders(cls, payload)
        assert (fast is None) == (slow is None), (name, {k: changed[k] for k in changed if changed[k] != raw(name).get(k)})
        if fast is not None:
            same(fast, slow)
        n += 1
    payload = encode(samples()[name])
    for i in range(0, len(payload), max(1, len(payload) // 64)):  # corrupt bytes
        broken = payload[:i] + bytes([payload[i] ^ 0x5A]) + payload[i + 1:]
        fast, slow = both_decoders(cls, broken)
        assert (fast is None) == (slow is None), (name, i)
        n += 1
    assert n > 50


@pytest.mark.parametrize("name", sorted(samples()))
def test_the_compiled_encoder_writes_the_reference_bytes(name):
    from sonarnav.schemas import codec
    msg = samples()[name]
    assert encode(msg) == codec.encode_reference(msg)


def test_numpy_scalars_encode_as_numbers():
    msg = m.Heading(stamp_s=np.float64(1.5), heading_rad=np.float32(0.25))
    assert decode(m.Heading, encode(msg)).heading_rad == 0.25
    thrust = m.ThrustCommand(stamp_s=1.0, left=np.int64(150), right=np.uint8(190))
    assert decode(m.ThrustCommand, encode(thrust)).right == 190


@pytest.mark.parametrize("name", sorted(samples()))
def test_valid_payloads_take_the_compiled_path(name):
    """The fast decoder takes every valid message and every version-1 fixture itself."""
    from sonarnav.schemas import codec
    same(codec._decode_compiled(TYPES[name], encode(samples()[name])), samples()[name])
    same(codec._decode_compiled(TYPES[name], (FIXTURES / f"{name}.v1.msgpack").read_bytes()), samples()[name])


def test_a_repeated_array_is_checked_again_when_it_changes():
    """Beam angles that repeat are looked at once, by the decoder and by SonarPing itself; a
    change, even after many repeats, is looked at again."""
    d = raw("SonarPing")
    good = d["beam_angles_rad"]["data"]
    angles = np.frombuffer(good, "<f4").copy()
    for _ in range(3):
        assert decode(m.SonarPing, msgpack.packb(d, use_bin_type=True)).beam_angles_rad.tobytes() == good
    for at, odd, words in [(5, 2.0, "above the maximum"), (0, np.nan, "NaN"), (7, angles[6], "strictly ascending")]:
        bad = angles.copy()
        bad[at] = odd
        payload = msgpack.packb(dict(d, beam_angles_rad=dict(d["beam_angles_rad"], data=bad.tobytes())),
                                use_bin_type=True)
        with pytest.raises(DecodeError, match=words):
            decode(m.SonarPing, payload)
        assert decode(m.SonarPing, msgpack.packb(d, use_bin_type=True)).beam_angles_rad.tobytes() == good
    ping = samples()["SonarPing"]
    with pytest.raises(ValueError, match="strictly ascending"):
        m.SonarPing(**{**ping.__dict__, "beam_angles_rad": ping.beam_angles_rad[::-1].copy()})


def test_repeated_beam_angles_decode_to_one_read_only_array():
    d = raw("SonarPing")
    payload = msgpack.packb(d, use_bin_type=True)
    first, second = decode(m.SonarPing, payload), decode(m.SonarPing, payload)
    assert second.beam_angles_rad is first.beam_angles_rad  # kept from the first, not made again
    assert not first.beam_angles_rad.flags.writeable
    with pytest.raises(ValueError):
        first.beam_angles_rad.flags.writeable = True  # over bytes: nothing can change it
    assert first.beam_angles_rad.tobytes() == d["beam_angles_rad"]["data"]


def test_an_array_that_repeats_is_encoded_as_it_is_now():
    """The encoder keeps the wire map of the last beam angles it sent; the same array again,
    changed in place, in its values, its shape or its dtype, is still written as it is."""
    from sonarnav.schemas import codec
    ping = samples()["SonarPing"]
    angles = np.array(ping.beam_angles_rad)  # writeable, as a sonar driver's may be
    n = len(angles)

    def with_angles(a):
        msg = m.SonarPing(**ping.__dict__)
        msg.__dict__["beam_angles_rad"] = a  # (past SonarPing's checks: this is about the bytes)
        return msg

    def sent(msg):
        wire = encode(msg)
        assert wire == codec.encode_reference(msg)
        return msgpack.unpackb(wire)["beam_angles_rad"]

    first = sent(with_angles(angles))
    assert sent(with_angles(angles)) == first
    angles[0] -= 0.01  # in place
    assert np.frombuffer(sent(with_angles(angles))["data"], "<f4")[0] == angles[0]
    angles.shape = (n // 2, 2)
    assert sent(with_angles(angles))["shape"] == [n // 2, 2]
    angles.shape = (n,)
    angles.dtype = "<i4"
    assert sent(with_angles(angles))["dtype"] == "<i4"
    angles.dtype = "<f4"
    assert sent(with_angles(angles)) == dict(first, data=angles.tobytes())
    assert sent(with_angles(angles[::-1])) == dict(first, data=angles[::-1].tobytes())  # not contiguous: the hook
