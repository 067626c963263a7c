"""Our messages as plain values (to_dict/from_dict), as ROS 2 CDR through the rosbags Jazzy
typestore, and the builtin_interfaces time helpers."""

from __future__ import annotations

import array
import operator
from typing import Any

from ..errors import InputError
from ._base import _REGISTRY, _checked, _describe, _Prim
from ._gen import typestore
from ._types import Duration, Time, _check_names, _class_of, _resolve

# --------------------------------------------------------------------------------------------
# Plain dicts


def to_dict(msg) -> dict:
    """The message as JSON-compatible values: dicts, lists, numbers, strings; bytes -> int."""
    cls = _class_of(msg)
    out = {}
    for f in cls._FIELDS:
        v = getattr(msg, f.name)
        if f.seq and isinstance(v, list):     # lists can change in place: check them again
            _checked(cls.ROS_TYPE, f, v)
        if f.prim is None:
            out[f.name] = [to_dict(x) for x in v] if f.seq else to_dict(v)
        elif f.base == "byte":
            out[f.name] = [x[0] for x in v] if f.seq else v[0]
        else:
            out[f.name] = list(v) if f.seq else v
    return out


def _coerce(where: str, prim: _Prim, v):
    """A plain value (from JSON/YAML) converted to what the field stores."""
    if prim.py is bytes and isinstance(v, int) and not isinstance(v, bool):
        if not 0 <= v < 256:
            raise InputError(f"{v} is outside [0, 255]", where=where)
        return bytes([v])
    if prim.py is float and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def from_dict(cls_or_type, data) -> Any:
    """A message of ``cls_or_type`` (a class or ``pkg/msg/Type``) from :func:`to_dict`'s form.

    Missing fields keep their defaults; ints are accepted for float fields and for ``byte``.
    Unknown fields and wrong types raise InputError naming ``Type.field`` (or ``[i]``).
    """
    cls = _resolve(cls_or_type)
    if not isinstance(data, dict):
        raise InputError(f"must be a mapping, got {_describe(data)}", where=cls.ROS_TYPE)
    _check_names(cls, data)
    kwargs = {}
    for name, v in data.items():
        f = cls._BY_NAME[name]
        where = f"{cls.ROS_TYPE}.{name}"
        if f.prim is None:
            sub = _REGISTRY[f.base]
            if f.seq:
                if not isinstance(v, (list, tuple)):
                    raise InputError(f"must be a list, got {_describe(v)}", where=where)
                v = [x if isinstance(x, sub) else from_dict(sub, x) for x in v]
            elif not isinstance(v, sub):
                v = from_dict(sub, v)
        elif f.seq and isinstance(v, (list, tuple)):
            v = [_coerce(f"{where}[{i}]", f.prim, x) for i, x in enumerate(v)]
        elif not f.seq:
            v = _coerce(where, f.prim, v)
        kwargs[name] = v
    return cls(**kwargs)


# --------------------------------------------------------------------------------------------
# CDR (the encoding rosbag2 records), through the rosbags Jazzy typestore's serialisers. Its
# generated code reads the fields by name, so our messages pass as they are; only the fields
# it reads differently are given to it converted: numeric sequences as numpy views of their
# array.array (no copy), ``byte`` as an int.

_PLANS: dict[type, Any] = {}


def _plan(cls):
    """(field, kind, detail) of the fields the library reads differently, or None."""
    if cls in _PLANS:
        return _PLANS[cls]
    import numpy as np

    steps = []
    for f in cls._FIELDS:
        if f.prim is None:
            sub = _REGISTRY[f.base]
            if _plan(sub) is not None:
                steps.append((f.name, "messages" if f.seq else "message", sub))
        elif f.base == "byte":
            steps.append((f.name, "bytes" if f.seq else "byte", None))
        elif f.seq and f.prim.typecode:
            steps.append((f.name, "numbers", np.dtype(f.prim.typecode)))
        elif f.seq and f.base == "bool":
            steps.append((f.name, "bools", None))
    _PLANS[cls] = tuple(steps) or None
    return _PLANS[cls]


def _library_form(msg, cls):
    """The message as the library's serialiser reads it (itself when nothing differs)."""
    plan = _plan(cls)
    if plan is None:
        return msg
    import numpy as np
    from types import SimpleNamespace

    out = SimpleNamespace(**{f.name: getattr(msg, f.name) for f in cls._FIELDS})
    for name, kind, detail in plan:
        v = getattr(msg, name)
        if kind == "message":
            v = _library_form(v, detail)
        elif kind == "messages":
            v = [_library_form(x, detail) for x in v]
        elif kind == "byte":
            v = v[0]
        elif kind == "bytes":
            v = np.array([x[0] for x in v], dtype=np.uint8)
        elif kind == "numbers":
            v = np.frombuffer(v, dtype=detail) if isinstance(v, array.array) else \
                np.asarray(v, dtype=detail)
        else:
            v = np.asarray(v, dtype=bool)
        setattr(out, name, v)
    return out


def to_cdr(msg) -> bytes:
    """The message serialised as ROS 2 CDR (little endian, with the 4-byte header)."""
    cls = _class_of(msg)
    for f in cls._FIELDS:                   # lists can change in place: check them again
        if f.seq:
            v = getattr(msg, f.name)
            if isinstance(v, list):
                _checked(cls.ROS_TYPE, f, v)
    try:
        return bytes(typestore().serialize_cdr(_library_form(msg, cls), cls.ROS_TYPE))
    except Exception as exc:    # struct.error, ValueError...: a value changed in place
        raise InputError(f"cannot be CDR-encoded: {exc}", where=cls.ROS_TYPE) from None


def from_decoded(cls, obj):
    """Our message from an object with the same fields (a decoder's form: numpy arrays or
    lists for sequences, ints for ``byte``).

    Trusted input (a decoder's output for the same layout): values are converted to what
    rclpy stores, without re-checking them.
    """
    msg = object.__new__(cls)
    for f in cls._FIELDS:
        v = getattr(obj, f.name)
        if f.prim is None:
            sub = _REGISTRY[f.base]
            v = [from_decoded(sub, x) for x in v] if f.seq else from_decoded(sub, v)
        elif f.base == "byte":
            v = [bytes([int(x)]) for x in v] if f.seq else bytes([int(v)])
        elif f.seq:
            v = _as_stored(f.prim, v)
        elif f.prim.py is not str:
            v = f.prim.py(v)                   # numpy scalars as the Python type rclpy keeps
        object.__setattr__(msg, f.name, v)
    return msg


def _as_stored(prim: _Prim, v):
    if not prim.typecode:
        return [prim.py(x) for x in v]
    out = array.array(prim.typecode)
    if hasattr(v, "tobytes") and getattr(v, "dtype", None) is not None and \
            v.dtype.itemsize == out.itemsize and v.dtype.kind in "fiu":
        out.frombytes(v.astype(v.dtype.newbyteorder("=")).tobytes())
    else:
        out.extend(v)
    return out


def from_cdr(cls_or_type, data: bytes):
    """A message of ``cls_or_type`` decoded from ROS 2 CDR bytes."""
    cls = _resolve(cls_or_type)
    try:
        return from_decoded(cls, typestore().deserialize_cdr(bytes(data), cls.ROS_TYPE))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"cannot decode {len(data)} bytes of CDR: {exc}",
                         where=cls.ROS_TYPE) from None


# --------------------------------------------------------------------------------------------
# builtin_interfaces time helpers

_NS = 1_000_000_000


def _split_ns(ns, where: str) -> tuple[int, int]:
    try:
        ns = operator.index(ns)
    except TypeError:
        raise InputError(f"must be an integer number of nanoseconds, got {_describe(ns)} "
                         f"{ns!r}", where=where) from None
    sec, nanosec = divmod(ns, _NS)
    if not -2**31 <= sec < 2**31:
        raise InputError(f"{ns} ns is outside the int32 seconds range of "
                         "builtin_interfaces", where=where)
    return sec, nanosec


def time_from_ns(ns, out=None):
    """A builtin_interfaces/Time for ``ns`` nanoseconds [ns >= 0]; fills ``out`` if given.

    ``out`` may be any Time-like object (ours or rclpy's ``msg.header.stamp``); it is returned.
    """
    sec, nanosec = _split_ns(ns, "time_ns")
    if sec < 0:
        raise InputError(f"must be >= 0, got {ns}", where="time_ns")
    out = Time() if out is None else out
    out.sec, out.nanosec = sec, nanosec
    return out


def duration_from_ns(ns, out=None):
    """A builtin_interfaces/Duration for ``ns`` nanoseconds (may be negative: sec < 0,
    0 <= nanosec < 1e9, as rclpy's Duration.to_msg); fills ``out`` if given."""
    sec, nanosec = _split_ns(ns, "duration_ns")
    out = Duration() if out is None else out
    out.sec, out.nanosec = sec, nanosec
    return out


def to_ns(t) -> int:
    """Nanoseconds of a Time or Duration (ours or rclpy's): sec·1e9 + nanosec."""
    return int(t.sec) * _NS + int(t.nanosec)
