"""The message base: the .msg primitive types, a message's fields, and the base class whose
assignments are checked and stored the way rclpy checks and stores them."""

from __future__ import annotations

import array
import math
from collections import UserList, UserString
from collections.abc import Sequence, Set
from typing import NamedTuple

from ..errors import InputError

# --------------------------------------------------------------------------------------------
# .msg primitive types: Python type rclpy stores, array.array typecode of a sequence, IDL name
# (rclpy's get_fields_and_field_types), and the value range rclpy checks.


class _Prim(NamedTuple):
    py: type
    typecode: str | None
    idl: str
    lo: float | None = None
    hi: float | None = None


_F32_MAX = 3.402823466e+38
_F64_MAX = 1.7976931348623157e+308

_PRIMITIVES = {
    "bool": _Prim(bool, None, "boolean"),
    "byte": _Prim(bytes, None, "octet"),
    "char": _Prim(int, "B", "uint8", 0, 2**8),        # .msg char is IDL uint8
    "int8": _Prim(int, "b", "int8", -2**7, 2**7),
    "uint8": _Prim(int, "B", "uint8", 0, 2**8),
    "int16": _Prim(int, "h", "int16", -2**15, 2**15),
    "uint16": _Prim(int, "H", "uint16", 0, 2**16),
    "int32": _Prim(int, "i", "int32", -2**31, 2**31),
    "uint32": _Prim(int, "I", "uint32", 0, 2**32),
    "int64": _Prim(int, "q", "int64", -2**63, 2**63),
    "uint64": _Prim(int, "Q", "uint64", 0, 2**64),
    "float32": _Prim(float, "f", "float", -_F32_MAX, _F32_MAX),
    "float64": _Prim(float, "d", "double", -_F64_MAX, _F64_MAX),
    "string": _Prim(str, None, "string"),
}


class _Field(NamedTuple):
    """One field of a message: ``base`` is a primitive or ``pkg/Type``; ``seq`` for an
    unbounded sequence of it."""

    name: str
    base: str
    seq: bool

    @property
    def prim(self) -> _Prim | None:
        return _PRIMITIVES.get(self.base)


# --------------------------------------------------------------------------------------------
# The message base: rclpy-style checked assignment on slotted dataclasses.

_REGISTRY: dict[str, type] = {}     # "pkg/Type" -> class


def _describe(value) -> str:
    """``float``, ``numpy.ndarray``...: the type of a value, for error messages."""
    t = type(value)
    return t.__name__ if t.__module__ == "builtins" else f"{t.__module__}.{t.__name__}"


class _Message:
    """Base of all message classes: assignments are checked and stored the way rclpy does."""

    __slots__ = ()
    ROS_TYPE = ""
    DEFINITION = ""
    FULL_TEXT = ""
    _FIELDS: tuple[_Field, ...] = ()
    _BY_NAME: dict[str, _Field] = {}
    _PLAIN: dict[str, type] = {}

    def __setattr__(self, name, value):
        # a float into a float64 field, a str into a string field: nothing to check
        if self._PLAIN.get(name) is type(value):
            object.__setattr__(self, name, value)
            return
        spec = self._BY_NAME.get(name)
        if spec is None:
            raise AttributeError(f"{self.ROS_TYPE} has no field {name!r} "
                                 f"(fields: {', '.join(f.name for f in self._FIELDS)})")
        object.__setattr__(self, name, _checked(self.ROS_TYPE, spec, value))

    @classmethod
    def get_fields_and_field_types(cls) -> dict[str, str]:
        """Field names and IDL types, as rclpy's method of that name returns them."""
        out = {}
        for f in cls._FIELDS:
            t = f.prim.idl if f.prim else f.base
            out[f.name] = f"sequence<{t}>" if f.seq else t
        return out


def _fail(where: str, expected: str, value) -> InputError:
    shown = repr(value)
    shown = shown if len(shown) <= 60 else shown[:57] + "..."
    return InputError(f"must be {expected} (as rclpy requires), got {_describe(value)} {shown}",
                      where=where)


def _check_scalar(where: str, prim: _Prim, value):
    if prim.py is bytes:
        if not (isinstance(value, (bytes, bytearray)) and len(value) == 1):
            raise _fail(where, "bytes of length 1, e.g. b'\\x02'", value)
        return bytes(value)
    if prim.py is float:
        if not isinstance(value, float):
            raise _fail(where, "a float", value)
        if (value < prim.lo or value > prim.hi) and not math.isinf(value):
            raise InputError(f"{value!r} is outside the {prim.idl} range", where=where)
        return value
    if prim.py is int:
        if not isinstance(value, int):
            raise _fail(where, "an int", value)
        if not prim.lo <= value < prim.hi:
            raise InputError(f"{value} is outside [{prim.lo}, {prim.hi - 1}]", where=where)
        return value
    if not isinstance(value, prim.py):
        raise _fail(where, f"a {prim.py.__name__}", value)
    return value


def _checked(ros_type: str, spec: _Field, value):
    """The value rclpy would store for ``spec``, or InputError naming ``Type.field``."""
    where = f"{ros_type}.{spec.name}"
    prim = spec.prim
    if not spec.seq:
        if prim is not None:
            return _check_scalar(where, prim, value)
        cls = _REGISTRY[spec.base]
        if not isinstance(value, cls):
            raise _fail(where, f"a {cls.ROS_TYPE} message", value)
        return value
    if prim is not None and prim.typecode and isinstance(value, array.array):
        if value.typecode != prim.typecode:
            raise InputError(f"array.array must have type code {prim.typecode!r}, "
                             f"got {value.typecode!r}", where=where)
        return value
    if not (isinstance(value, (Sequence, Set, UserList))
            and not isinstance(value, (str, UserString))):
        raise _fail(where, "a list, tuple or array.array (numpy arrays: use .tolist())", value)
    if prim is None:
        cls = _REGISTRY[spec.base]
        for i, v in enumerate(value):
            if not isinstance(v, cls):
                raise _fail(f"{where}[{i}]", f"a {cls.ROS_TYPE} message", v)
        return value
    for i, v in enumerate(value):
        _check_scalar(f"{where}[{i}]", prim, v)
    return array.array(prim.typecode, value) if prim.typecode else value
