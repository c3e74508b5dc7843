"""MessagePack codec for the bus messages: encoding, and decoding that validates.

A message is a frozen dataclass; each field may carry a `spec(...)` in its metadata
(unit, range, array dtype and shape). On the wire a message is a MessagePack map
``{<field>: <value>, ..., "type": <name>, "v": <schema version>}``; numpy arrays are
maps ``{"dtype": "<u1", "shape": [...], "data": <bytes>}``.

Evolution rules (after msgspec's): fields added later must have defaults, decoders skip
fields they do not know, and a payload of a newer *major* version is rejected.

Two decoders read the same specs. The fast one (`decode`) is compiled once per message
class: into a msgspec Struct whose types carry the ranges, so msgspec checks them in C, and
a builder written out as Python for the class, with each array's checks written out for its
spec (a few numpy calls; an array that `repeats` is looked at again only when it changes).
When it refuses a payload, the reference decoder (`decode_reference`, field by field in
Python) runs on it to name the field and the reason. Both accept and refuse the same
payloads; tests/test_messages.py holds them to it.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from dataclasses import dataclass, field
from typing import Any

import msgpack
import msgspec
import numpy as np


class DecodeError(ValueError):
    """A payload that is not a valid message; `field` names the part at fault."""

    def __init__(self, message_type: str, field_path: str, reason: str):
        self.message_type = message_type
        self.field = field_path
        self.reason = reason
        super().__init__(f"{message_type}.{field_path}: {reason}" if field_path else f"{message_type}: {reason}")


@dataclass(frozen=True)
class Spec:
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    dtype: str | None = None  # numpy dtype of an array field
    shape: tuple[int | None, ...] | None = None  # None entries: any length
    choices: tuple[str, ...] | None = None
    doc: str = ""
    repeats: bool = False  # an array usually the same from one message to the next: checked once


def spec(default: Any = dataclasses.MISSING, *, factory: Any = dataclasses.MISSING, **kw: Any) -> Any:
    """A dataclass field with validation metadata."""
    meta = {"spec": Spec(**kw)}
    if factory is not dataclasses.MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


# --- encoding --------------------------------------------------------------------------


def _to_wire(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": arr.tobytes()}
    if dataclasses.is_dataclass(value):
        return {f.name: _to_wire(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [_to_wire(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_wire(v) for k, v in value.items()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def encode_reference(msg: Any) -> bytes:
    """The encoder in Python, kept as the benchmark's reference; same bytes as `encode`."""
    cls = type(msg)
    body = _to_wire(msg)
    body["type"] = cls.__name__
    body["v"] = cls.SCHEMA_VERSION
    return msgpack.packb(body, use_bin_type=True)


# --- decoding --------------------------------------------------------------------------


def _check_range(name: str, path: str, x: float, s: Spec) -> None:
    if s.lo is not None and x < s.lo:
        raise DecodeError(name, path, f"{x} is below the minimum {s.lo}{s.unit and ' ' + s.unit}")
    if s.hi is not None and x > s.hi:
        raise DecodeError(name, path, f"{x} is above the maximum {s.hi}{s.unit and ' ' + s.unit}")


def _decode_array(name: str, path: str, raw: Any, s: Spec) -> np.ndarray:
    if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
        raise DecodeError(name, path, "expected an array map {dtype, shape, data}")
    try:
        dtype = np.dtype(raw["dtype"])
    except (TypeError, ValueError):
        raise DecodeError(name, path, f"unknown dtype {raw['dtype']!r}") from None
    if s.dtype is not None and dtype != np.dtype(s.dtype):
        raise DecodeError(name, path, f"dtype {dtype} where {np.dtype(s.dtype)} is required")
    shape = raw["shape"]
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise DecodeError(name, path, f"bad shape {shape!r}")
    if s.shape is not None:
        if len(shape) != len(s.shape) or any(w is not None and w != n for w, n in zip(s.shape, shape)):
            want = "×".join("N" if w is None else str(w) for w in s.shape)
            raise DecodeError(name, path, f"shape {tuple(shape)} where {want} is required")
    data = raw["data"]
    if not isinstance(data, bytes) or len(data) != dtype.itemsize * math.prod(shape):
        raise DecodeError(name, path, f"data of {len(data) if isinstance(data, bytes) else type(data).__name__} bytes does not fit shape {tuple(shape)} of {dtype}")
    arr = np.frombuffer(data, dtype=dtype).reshape(shape)
    if dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise DecodeError(name, path, "contains NaN or infinity")
    if arr.size and (s.lo is not None or s.hi is not None):
        lo, hi = arr.min(), arr.max()
        _check_range(name, path, float(lo), s)
        _check_range(name, path, float(hi), s)
    return arr


def _decode_value(name: str, path: str, tp: Any, raw: Any, s: Spec) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if raw is None:
            return None
        return _decode_value(name, path, args[0], raw, s)
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            raise DecodeError(name, path, f"expected a number, got {type(raw).__name__}")
        x = float(raw)
        if not math.isfinite(x):
            raise DecodeError(name, path, "is NaN or infinite")
        _check_range(name, path, x, s)
        return x
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise DecodeError(name, path, f"expected an integer, got {type(raw).__name__}")
        _check_range(name, path, raw, s)
        return raw
    if tp is bool:
        if not isinstance(raw, bool):
            raise DecodeError(name, path, f"expected true/false, got {type(raw).__name__}")
        return raw
    if tp is str:
        if not isinstance(raw, str):
            raise DecodeError(name, path, f"expected a string, got {type(raw).__name__}")
        if s.choices is not None and raw not in s.choices:
            raise DecodeError(name, path, f"{raw!r} is not one of {', '.join(s.choices)}")
        return raw
    if tp is bytes:
        if not isinstance(raw, bytes):
            raise DecodeError(name, path, f"expected bytes, got {type(raw).__name__}")
        return raw
    if tp is np.ndarray:
        return _decode_array(name, path, raw, s)
    if origin in (list, tuple):
        (item_tp, *_rest) = typing.get_args(tp)
        if not isinstance(raw, list):
            raise DecodeError(name, path, f"expected a list, got {type(raw).__name__}")
        item_spec = Spec(unit=s.unit, lo=s.lo, hi=s.hi)  # a tuple field's range holds for each item
        items = [_decode_value(name, f"{path}[{i}]", item_tp, v, item_spec) for i, v in enumerate(raw)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        key_tp, val_tp = typing.get_args(tp)
        if not isinstance(raw, dict):
            raise DecodeError(name, path, f"expected a map, got {type(raw).__name__}")
        return {
            _decode_value(name, f"{path}<key>", key_tp, k, Spec()): _decode_value(name, f"{path}[{k!r}]", val_tp, v, s)
            for k, v in raw.items()
        }
    if dataclasses.is_dataclass(tp):
        return _decode_fields(tp, raw, prefix=f"{path}.", message_name=name)
    raise TypeError(f"codec cannot decode field type {tp!r}")  # a bug in a message definition


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _decode_fields(cls: type, raw: Any, prefix: str = "", message_name: str | None = None) -> Any:
    name = message_name or cls.__name__
    if not isinstance(raw, dict):
        raise DecodeError(name, prefix.rstrip("."), f"expected a map, got {type(raw).__name__}")
    hints = _hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        path = f"{prefix}{f.name}"
        if f.name not in raw:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise DecodeError(name, path, "is missing")
            continue
        kwargs[f.name] = _decode_value(name, path, hints[f.name], raw[f.name], f.metadata.get("spec", Spec()))
    try:
        obj = cls(**kwargs)
    except (ValueError, TypeError) as exc:  # __post_init__ cross-field checks
        raise DecodeError(name, prefix.rstrip("."), str(exc)) from None
    return obj


def decode_reference(cls: type, payload: bytes) -> Any:
    """Decode and validate `payload` as a `cls` message field by field; raises DecodeError."""
    name = cls.__name__
    try:
        raw = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several types for corrupt input
        raise DecodeError(name, "", f"not valid MessagePack ({type(exc).__name__})") from None
    if not isinstance(raw, dict):
        raise DecodeError(name, "", f"expected a map, got {type(raw).__name__}")
    if raw.get("type") != name:
        raise DecodeError(name, "type", f"is {raw.get('type')!r}, expected {name!r}")
    v = raw.get("v")
    if isinstance(v, bool) or not isinstance(v, int):
        raise DecodeError(name, "v", "schema version is missing or not an integer")
    if v > cls.SCHEMA_VERSION:
        raise DecodeError(name, "v", f"schema version {v} is newer than this decoder's {cls.SCHEMA_VERSION}")
    return _decode_fields(cls, raw)



# --- the compiled codec -----------------------------------------------------------------


_DTYPE_STR: dict[np.dtype, str] = {}  # dtype.str is a quarter of a microsecond; a look-up a twentieth


def _dtype_str(dtype: np.dtype) -> str:
    name = _DTYPE_STR[dtype] = dtype.str
    return name


# An array on the wire, as msgspec writes it: the map {dtype, shape, data} in that order. A
# struct rather than a dict because it is made in a third of the time; gc=False: it lives
# for one encode and holds nothing that could hold it.
_ArrayOut = msgspec.defstruct("_ArrayOut", [("dtype", object), ("shape", object), ("data", object)], gc=False)


def _enc_hook(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        arr = value if value.flags.c_contiguous and value.ndim else np.ascontiguousarray(value)
        return _ArrayOut(_DTYPE_STR.get(arr.dtype) or _dtype_str(arr.dtype), arr.shape,
                         arr.data)  # (a tuple is a list on the wire)
    if isinstance(value, np.generic):
        return value.item()
    raise NotImplementedError(f"the codec cannot encode a {type(value).__name__}")


_ENCODER = msgspec.msgpack.Encoder(enc_hook=_enc_hook)
_ENCODERS: dict[type, Any] = {}  # message class -> its encoder


def _encoder_of(cls: type) -> Any:
    """The encoder of a message class, written out as Python: the map of its fields in their
    order, as the reference encoder writes it, with "type" and "v" last. The map is a struct
    of the class's own (msgspec writes a struct as the map of its fields, in order; it is made
    in a quarter of a dict's time and written faster). Its own arrays go into the map here
    rather than through _enc_hook (a call back from msgspec into Python costs as much as the
    map); arrays in nested parts still go to the hook."""
    hints = _hints(cls)
    code, values = ["def encode(msg):", "    d = msg.__dict__"], []
    namespace = {"ndarray": np.ndarray, "dtype_strs": _DTYPE_STR, "dtype_str": _dtype_str, "array_out": _ArrayOut}
    for i, f in enumerate(dataclasses.fields(cls)):
        if np.ndarray in (hints[f.name], *typing.get_args(hints[f.name])):
            # (the array's buffer says whether it is contiguous, and its shape, in less time
            # than the array's flags)
            repeats = f.metadata.get("spec", Spec()).repeats
            make = [f"if value_{i}.__class__ is ndarray:",
                    f"    data = value_{i}.data",
                    "    if data.c_contiguous and data.ndim:",
                    f"        wire = array_out(dtype_strs.get(value_{i}.dtype) or dtype_str(value_{i}.dtype), "
                    "data.shape, data)",
                    *([f"        sent_{i} = value_{i}, value_{i}.dtype, value_{i}.shape, wire"] if repeats else []),
                    f"        value_{i} = wire"]
            code.append(f"    value_{i} = d[{f.name!r}]")
            if repeats:
                # The same array as last time (a sonar's beam angles, every ping), its shape and
                # dtype unchanged: the wire map made then, whose view shows the array's values
                # now. (One tuple, set at once, as the decoder's.)
                namespace[f"sent_{i}"] = (object(), None, None, None)  # (no array is that one)
                code.insert(1, f"    global sent_{i}")
                code += [f"    last = sent_{i}",
                         f"    if value_{i} is last[0] and value_{i}.dtype is last[1] and value_{i}.shape == last[2]:",
                         f"        value_{i} = last[3]", "    else:"]
                code += [f"        {line}" for line in make]
            else:
                code += [f"    {line}" for line in make]
            values.append(f"value_{i}")
        else:
            values.append(f"d[{f.name!r}]")
    code.append(f"    return encode_map(out({', '.join(values)}))")
    namespace["out"] = msgspec.defstruct(f"Out{cls.__name__}", [(f.name, object) for f in dataclasses.fields(cls)] + [
        ("type", object, cls.__name__), ("v", object, cls.SCHEMA_VERSION)], gc=False)  # (gc: as _ArrayOut)
    namespace["encode_map"] = _ENCODER.encode
    exec(compile("\n".join(code) + "\n", f"<codec: encode {cls.__name__}>", "exec"), namespace)
    _ENCODERS[cls] = namespace["encode"]
    return namespace["encode"]


def encode(msg: Any) -> bytes:
    return (_ENCODERS.get(msg.__class__) or _encoder_of(msg.__class__))(msg)


class _Refused(Exception):
    """The compiled decoder will not take a payload; the reference decoder says why."""


# gc=False: a wire struct holds numbers, strings, lists, tuples, views and other wire structs, never
# itself, so the collector need not track it (a few per cent of a decode)
class _WireArray(msgspec.Struct, forbid_unknown_fields=True, gc=False):
    dtype: str
    shape: tuple[typing.Annotated[int, msgspec.Meta(ge=0)], ...]  # (numpy takes a tuple faster than a list)
    data: memoryview  # a view into the payload: the array is not copied out of it


_FLOAT_LIMIT = sys.float_info.max  # a bound on every float, so NaN and infinity fail in C


def _wire_type(tp: Any, s: Spec) -> tuple[Any, Any]:
    """(msgspec type, converter from the decoded value or None) for a field type and its spec."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        (inner, *_rest) = [a for a in typing.get_args(tp) if a is not type(None)]
        wire, convert = _wire_type(inner, s)
        return wire | None, convert and (lambda v: None if v is None else convert(v))
    if tp is float:
        lo = -_FLOAT_LIMIT if s.lo is None else s.lo
        hi = _FLOAT_LIMIT if s.hi is None else s.hi
        return typing.Annotated[float, msgspec.Meta(ge=lo, le=hi)], None
    if tp is int:
        bounds = {}
        if s.lo is not None:
            bounds["ge"] = math.ceil(s.lo)
        if s.hi is not None:
            bounds["le"] = math.floor(s.hi)
        return (typing.Annotated[int, msgspec.Meta(**bounds)] if bounds else int), None
    if tp is str:
        return (typing.Literal[s.choices] if s.choices else str), None
    if tp in (bool, bytes):
        return tp, None
    if tp is np.ndarray:
        return _WireArray, _array_builder(s)
    if origin in (list, tuple):
        (item_tp, *_rest) = typing.get_args(tp)
        item, convert = _wire_type(item_tp, Spec(unit=s.unit, lo=s.lo, hi=s.hi))
        wire = list[item] if origin is list else tuple[item, ...]
        if convert is None:
            return wire, None
        container = list if origin is list else tuple
        return wire, lambda v: container([convert(x) for x in v])
    if origin is dict:
        key_tp, val_tp = typing.get_args(tp)
        key, key_convert = _wire_type(key_tp, Spec())
        val, val_convert = _wire_type(val_tp, s)
        if key_convert or val_convert:
            raise TypeError(f"codec cannot decode field type {tp!r}")  # no message needs it
        return dict[key, val], None
    if dataclasses.is_dataclass(tp):
        compiled = _compiled(tp, top_level=False)
        return compiled.struct, compiled.build
    raise TypeError(f"codec cannot decode field type {tp!r}")  # a bug in a message definition


def _array_lines(s: Spec, src: str, dst: str, namespace: dict, tag: str) -> tuple[list[str], list[str]]:
    """(lines, globals) that check the wire array `src` against its spec and bind the array to
    `dst`: only the checks the spec asks for, written out. Names it needs go in `namespace`,
    with `tag` on them."""
    want = np.dtype(s.dtype) if s.dtype is not None else None
    lo, hi = s.lo, s.hi
    if s.repeats and want is None:
        raise TypeError("a field that repeats needs a dtype")  # a bug in a message definition
    namespace.update({"ndarray": np.ndarray, "np_dtype": np.dtype, "Refused": _Refused, "isfinite": np.isfinite,
                      f"want_{tag}": want, f"lo_{tag}": lo, f"hi_{tag}": hi})
    x = f"wire_{tag}"
    code = [f"    {x} = {src}"]
    if want is None:
        code.append(f"    dtype_{tag} = np_dtype({x}.dtype)")
    else:  # another spelling of the same dtype ("<u1" for "|u1") is the same dtype
        code += [f"    if {x}.dtype != {want.str!r} and np_dtype({x}.dtype) != want_{tag}: raise Refused",
                 f"    dtype_{tag} = want_{tag}"]
    code.append(f"    shape_{tag} = {x}.shape")
    if s.shape is not None:
        code.append(f"    if len(shape_{tag}) != {len(s.shape)}: raise Refused")
        code += [f"    if shape_{tag}[{i}] != {n}: raise Refused" for i, n in enumerate(s.shape) if n is not None]
    code.append(f"    data_{tag} = {x}.data")
    build = [f"{dst} = ndarray(shape_{tag}, dtype_{tag}, data_{tag})  # read-only, as the payload is; "
             "refuses too little data",
             f"if {dst}.nbytes != data_{tag}.nbytes: raise Refused"]
    checks = []
    if lo == 0 and hi is not None and want is not None and want.kind == "i" and hi < 2 ** (8 * want.itemsize - 1):
        # Seen as unsigned, a negative integer is above any such maximum: one extreme to find.
        namespace[f"unsigned_{tag}"] = np.dtype(f"{want.byteorder}u{want.itemsize}")
        checks += [f"as_unsigned = {dst}.view(unsigned_{tag})",
                   f"if not as_unsigned.item(as_unsigned.argmax()) <= hi_{tag}: raise Refused"]
    else:
        # The extremes by argmin/argmax (an index into the flat array), a fifth of min/max on a
        # message's small arrays; both give the first NaN where there is one, and a NaN fails
        # both comparisons (an infinity the one on its side).
        if lo is not None:
            checks.append(f"if not {dst}.item({dst}.argmin()) >= lo_{tag}: raise Refused")
        if hi is not None:
            checks.append(f"if not {dst}.item({dst}.argmax()) <= hi_{tag}: raise Refused")
        if (lo is None or hi is None) and (want is None or want.kind == "f"):
            checks.append(f"if dtype_{tag}.kind == 'f' and not isfinite({dst}).all(): raise Refused")
    if not s.repeats or not checks:
        code += [f"    {line}" for line in build]
        if checks:
            code += [f"    if {dst}.size:"] + [f"        {c}" for c in checks]
        return code, []
    # The same values in the same shape as the last ones that passed are the same array: the
    # one kept from then (read-only, over bytes of its own), without a look at each value. The
    # copy to compare costs a tenth of the look and half the array's making. (One tuple, set
    # at once: another thread's decoder sees the old one or the new one, never half of each.)
    namespace[f"checked_{tag}"] = (b"", None, None)
    code += [f"    key = bytes(data_{tag})",
             f"    last = checked_{tag}",
             f"    if key == last[0] and shape_{tag} == last[1]:",
             f"        {dst} = last[2]",
             "    else:"]
    code += [f"        {line}" for line in build]
    code += [f"        if {dst}.size:"] + [f"            {c}" for c in checks]
    code += [f"        {dst} = ndarray(shape_{tag}, dtype_{tag}, key)",
             f"        checked_{tag} = key, shape_{tag}, {dst}"]
    return code, [f"checked_{tag}"]


def _array_builder(s: Spec):
    """The converter of an array in a part of a message."""
    namespace: dict[str, Any] = {}
    code, names = _array_lines(s, "w", "arr", namespace, "a")
    source = "def build(w):\n" + "".join(f"    global {n}\n" for n in names) + "\n".join(code) + "\n    return arr\n"
    exec(compile(source, f"<codec: array {s.dtype}>", "exec"), namespace)
    return namespace["build"]


@dataclass(frozen=True)
class _Compiled:
    struct: type
    build: Any  # wire struct -> part of a message (None for a message)
    decode: Any  # payload -> message (None for a part)


_COMPILED: dict[tuple[type, bool], _Compiled] = {}


def _compiled(cls: type, top_level: bool = True) -> _Compiled:
    """The compiled decoder of a message (`top_level`: with its "type" and "v") or of a part of one."""
    if (cls, top_level) in _COMPILED:
        return _COMPILED[cls, top_level]
    hints = _hints(cls)
    fields, values, code, names = [], [], [], []
    # The builder is written out as Python for each class, as dataclasses writes __init__: no
    # loop over the fields nor dict of them, a converter only where a field has one, and the
    # message's own arrays checked in it.
    namespace = {"new": object.__new__, "cls": cls, "post_init": getattr(cls, "__post_init__", None)}
    for i, f in enumerate(dataclasses.fields(cls)):
        s = f.metadata.get("spec", Spec())
        # (the message's own arrays are checked in its builder, below, not by a converter)
        wire, convert = (_WireArray, None) if hints[f.name] is np.ndarray else _wire_type(hints[f.name], s)
        if f.default is not dataclasses.MISSING:
            fields.append((f.name, wire, f.default))
        elif f.default_factory is not dataclasses.MISSING:
            fields.append((f.name, wire, msgspec.field(default_factory=f.default_factory)))
        else:
            fields.append((f.name, wire))
        if hints[f.name] is np.ndarray:
            lines, globals_ = _array_lines(s, f"w.{f.name}", f"field_{i}", namespace, str(i))
            code += lines
            names += globals_
            values.append(f"field_{i}")
        elif convert is None:
            values.append(f"w.{f.name}")
        else:
            namespace[f"convert_{f.name}"] = convert
            values.append(f"convert_{f.name}(w.{f.name})")
    if top_level:  # checked in C: the name, and a version no newer than this decoder's
        fields += [("type", typing.Literal[cls.__name__]),
                   ("v", typing.Annotated[int, msgspec.Meta(le=cls.SCHEMA_VERSION)])]
    struct = msgspec.defstruct(f"Wire{cls.__name__}", fields, kw_only=True, gc=False)
    namespace["wire_of"] = msgspec.msgpack.Decoder(struct).decode if top_level else None
    # What a frozen dataclass's __init__ does, without its object.__setattr__ per field (the
    # wire struct has given every field a value): a store each, in the fields' order.
    head = "".join(f"    global {n}\n" for n in names)
    body = "".join(f"{line}\n" for line in code) + "    msg = new(cls)\n    fields = msg.__dict__\n" + "".join(
        f"    fields[{f.name!r}] = {value}\n" for f, value in zip(dataclasses.fields(cls), values)) + (
        "    post_init(msg)\n" if namespace["post_init"] else "") + "    return msg\n"
    # A message is built from its payload (the wire struct decoded in the same function: a
    # call less); a part of one from the wire struct its message's decoder gives it.
    source = (f"def decode(payload):\n{head}    w = wire_of(payload)\n{body}" if top_level
              else f"def build(w):\n{head}{body}")
    exec(compile(source, f"<codec: decode {cls.__name__}>", "exec"), namespace)
    compiled = _Compiled(struct, namespace.get("build"), namespace.get("decode"))
    _COMPILED[cls, top_level] = compiled
    return compiled


_REFUSALS = (msgspec.MsgspecError, _Refused, ValueError, TypeError)


_DECODERS: dict[type, Any] = {}  # message class -> its compiled decoder


def _decoder_of(cls: type) -> Any:
    _DECODERS[cls] = _compiled(cls).decode
    return _DECODERS[cls]


def _decode_compiled(cls: type, payload: bytes) -> Any:
    """The compiled decoder alone; raises one of _REFUSALS, without saying why."""
    return (_DECODERS.get(cls) or _decoder_of(cls))(payload)


def decode(cls: type, payload: bytes) -> Any:
    """Decode and validate `payload` as a `cls` message; raises DecodeError naming the field."""
    try:
        return (_DECODERS.get(cls) or _decoder_of(cls))(payload)  # (`_decode_compiled`, written out: a call less)
    except _REFUSALS:
        pass
    # Refused: the reference decoder names the field and the reason. Were it to accept what the
    # compiled one refused (the tests say it does not), its result is as good.
    return decode_reference(cls, payload)


def describe(cls: type) -> list[tuple[str, str, str]]:
    """(field, type, unit/range) rows, for --interface and the docs."""
    rows = []
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        s: Spec = f.metadata.get("spec", Spec())
        tp = getattr(hints[f.name], "__name__", str(hints[f.name]))
        extra = []
        if s.dtype:
            extra.append(f"{s.dtype} {'×'.join('N' if n is None else str(n) for n in s.shape or ())}")
        if s.unit:
            extra.append(s.unit)
        if s.lo is not None or s.hi is not None:
            extra.append(f"[{s.lo}, {s.hi}]")
        if s.choices:
            extra.append("|".join(s.choices))
        rows.append((f.name, tp, " ".join(extra) + (f" — {s.doc}" if s.doc else "")))
    return rows
