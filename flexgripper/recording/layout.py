"""The CDR layout of a message of fixed shape, learnt from the library's serialiser, to
encode many at once with numpy.

Why: the rosbags serialiser takes one message at a time (2.5-7 us each in Python), and a
run at 1 kHz records three a millisecond. The numeric fields of a message whose strings and
sequence lengths do not change (point_c, joint_states, force_command) sit at fixed byte
offsets, so a batch is the first message's bytes repeated with those fields filled in.

Nothing here knows CDR: the fields and their types come from the rosbags Jazzy typestore's
definitions, and each field's bytes are found by serialising the message (with
:func:`flexgripper.msgs.to_cdr`) with the field all zero bytes and all 0x11 bytes, and
seeing which bytes change. A layout is used only if it encodes its own prototype to the
library's exact bytes; ``test_recording`` checks it on random messages too.
"""

from __future__ import annotations

import re
import struct
from array import array

import numpy as np

from .. import msgs

__all__ = ["Layout"]

# numeric .msg types a layout fills: numpy type, and the value whose bytes are all 0x11.
# 64-bit integers are left to the library (a float64 column would round them).
_NUMERIC = {
    "float64": "<f8", "float32": "<f4", "int32": "<i4", "uint32": "<u4",
    "int16": "<i2", "uint16": "<u2", "int8": "i1", "uint8": "u1", "char": "u1",
}
_MARK = {t: np.frombuffer(b"\x11" * np.dtype(d).itemsize, dtype=d)[0].item()
         for t, d in _NUMERIC.items()}
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4           # rosbags' Nodetype values


class _Unsupported(Exception):
    """The message has a field a layout cannot fill (a 64-bit integer, a bool, bytes)."""


class Layout:
    """Fixed byte offsets of one message shape's numeric fields.

    ``values(msg)``: the numeric fields as a tuple; ``fits(msg)``: whether msg has the
    prototype's strings and sequence lengths; ``encode(rows)``: CDR bytes of N messages
    given their values, (N, size) uint8, each row what ``to_cdr`` gives; ``decode(data)``:
    the values back from one message's bytes (None if they are of another shape).
    ``message``: the prototype, a message of this shape (its strings are every one's).
    """

    def __init__(self, proto, leaves, values, shape, offsets):
        self.message = proto
        self.prototype = np.frombuffer(msgs.to_cdr(proto), dtype=np.uint8)
        self.size = self.prototype.size
        self.leaves = leaves                 # (expression, .msg type) per value
        self.values, self._shape_of = values, shape
        self._shape = shape(proto)
        self._blocks = _blocks(leaves, offsets)   # (first value, count, offset, dtype)
        self._struct, self._fixed = _reader(leaves, offsets, self.prototype.tobytes())

    @classmethod
    def learn(cls, msg) -> "Layout | None":
        """The layout of ``msg``'s shape, or None if a field is not a plain number or the
        learnt layout does not reproduce the library's bytes."""
        type_name = type(msg).ROS_TYPE
        try:
            leaves, parts, shape_parts = _walk(msgs.typestore().fielddefs, type_name, "m",
                                               msg)
        except _Unsupported:
            return None
        if not leaves:                         # a text message: no numbers to lay out
            return None
        values = _compile(f"({''.join(p + ', ' for p in parts)})")
        shape = _compile(f"({''.join(p + ', ' for p in shape_parts)})")
        proto = msgs.from_dict(type_name, msgs.to_dict(msg))
        offsets = _offsets(proto, leaves)
        if any(o is None for o in offsets):
            return None
        layout = cls(proto, leaves, values, shape, offsets)
        if layout.encode([values(proto)]).tobytes() != layout.prototype.tobytes():
            return None
        return layout

    def packer(self):
        """``pack(values) -> bytes``: one message's CDR bytes from its values (``values``'
        order), what ``to_cdr`` gives: the prototype's bytes with each run of values packed
        in place by a struct. A message at a time, where :meth:`encode`'s numpy costs more
        than the packing (a publisher's sample)."""
        proto = self.prototype.tobytes()
        runs = [(struct.Struct("<" + _CODES[self.leaves[first][1]] * count), first,
                 first + count, offset, dtype.kind in "iu")
                for first, count, offset, dtype in self._blocks]

        def pack(values) -> bytes:
            buf = bytearray(proto)
            for code, a, b, offset, integer in runs:
                v = values[a:b]
                code.pack_into(buf, offset, *(map(int, v) if integer else v))
            return bytes(buf)
        return pack

    def filler(self):
        """``fill(out, msg)``: ``values(msg)`` appended to the array('d') ``out``, whole
        float64 sequences copied at once (see :func:`_filler`)."""
        return _filler(self)

    def head(self, msg, row) -> array | None:
        """The values of ``msg`` before its last ``len(row)`` ones when those are ``row``
        (a multiarray's layout constants before its data), as array('d'); None when they
        are not: a transport that sends ``head + row`` by numbers checks its rows so."""
        got = self.values(msg)
        head = got[:len(got) - len(row)]
        return array("d", head) if tuple(head) + tuple(row) == got else None

    def fits(self, msg) -> bool:
        try:
            return self._shape_of(msg) == self._shape
        except IndexError:                  # a sequence of messages shorter than ours
            return False

    def decode(self, data) -> tuple | None:
        """The values of one message of this shape from its CDR bytes, or None when the
        bytes are not of this shape (another length, byte order, string or sequence
        length). Up to 3 bytes of end padding (the encapsulation options) are allowed."""
        extra = len(data) - self.size
        if not 0 <= extra <= 3 or data[3] & 3 != extra:      # padding as the options say
            return None
        for a, b, want in self._fixed:
            if data[a:b] != want:
                return None
        return self._struct.unpack_from(data)

    def encode(self, rows, out=None) -> np.ndarray:
        """(N, size) uint8: the CDR bytes of the N messages whose values are ``rows``: N
        tuples of ``values(msg)``, or all of them one after another in a flat
        ``array('d')`` (what a writer keeps: no per-value conversion); written into
        ``out`` (N, size) if given (a view of a larger block, say)."""
        if isinstance(rows, array):
            vals = np.frombuffer(rows, dtype=np.float64) if len(rows) else np.empty(0)
        else:
            vals = np.array(rows, dtype=np.float64)
        vals = vals.reshape(-1, len(self.leaves))
        if out is None:
            out = np.empty((vals.shape[0], self.size), dtype=np.uint8)
        out[:] = self.prototype
        for first, count, offset, dtype in self._blocks:
            col = vals[:, first:first + count].astype(dtype)
            out[:, offset:offset + count * dtype.itemsize] = col.view(np.uint8)
        return out


def _walk(defs, type_name: str, expr: str, msg):
    """(leaves, parts, shape) of ``msg`` (a ``type_name``) reached by ``expr``: each numeric
    field's expression and type; the expressions that give their values in that order (a
    numeric sequence unpacked whole); the expressions of its strings and sequence lengths."""
    leaves, parts, shape = [], [], []
    for name, (node, desc) in defs[type_name][1]:
        e, value = f"{expr}.{name}", getattr(msg, name)
        if node == _BASE:
            if _leaf(desc[0], e, leaves, shape):
                parts.append(e)
        elif node == _NAME:
            _extend((leaves, parts, shape), _walk(defs, desc, e, value))
        elif node in (_ARRAY, _SEQUENCE):
            (inner, idesc), _ = desc
            shape.append(f"len({e})")
            if inner == _BASE and idesc[0] in _NUMERIC:
                parts.append(f"*{e}")
            elif inner == _BASE and idesc[0] == "string":
                shape.append(e)                   # the strings, compared as one list
                continue
            for i, item in enumerate(value):
                if inner == _BASE:
                    _leaf(idesc[0], f"{e}[{i}]", leaves, shape)
                else:
                    _extend((leaves, parts, shape), _walk(defs, idesc, f"{e}[{i}]", item))
        else:
            raise _Unsupported(name)
    return leaves, parts, shape


def _extend(into, more) -> None:
    for a, b in zip(into, more):
        a += b


def _leaf(base: str, expr: str, leaves: list, shape: list) -> bool:
    """Note one field: a number (True) or a string (part of the shape)."""
    if base == "string":
        shape.append(expr)
        return False
    if base in _NUMERIC:
        leaves.append((expr, base))
        return True
    raise _Unsupported(base)


def _compile(body: str):
    return eval(f"lambda m: {body}", {})       # noqa: S307 -- expressions built above


def _offsets(proto, leaves) -> list:
    """Each field's byte offset: all at once where each 4- or 8-byte field, given a value
    whose bytes say which field it is, is found exactly once in one encoding; the others
    (and any not found once) one at a time by :func:`_offset`. The layout's final check
    (its encoding of the prototype is the library's) stands behind both."""
    setters = [_compile_setter(e) for e, _ in leaves]
    old = [eval(e, {"m": proto}) for e, _ in leaves]            # noqa: S307
    marks = [_unique_mark(i, base) for i, (_, base) in enumerate(leaves)]
    try:
        for setter, (value, _) in zip(setters, marks):
            if value is not None:
                setter(proto, value)
        data = msgs.to_cdr(proto)
    finally:
        for setter, value in zip(setters, old):
            setter(proto, value)
    out = []
    for (expr, base), (_, pattern) in zip(leaves, marks):
        at = data.find(pattern) if pattern else -1
        if at < 0 or data.find(pattern, at + 1) >= 0:
            at = _offset(proto, expr, base)
        out.append(at)
    return out


def _unique_mark(i: int, base: str):
    """(value, its bytes) telling field i apart, for 4- and 8-byte types; (None, b"")."""
    size = np.dtype(_NUMERIC[base]).itemsize
    if size < 4 or i >= 1 << 16:
        return None, b""
    pattern = (b"\xa5\x5a" + i.to_bytes(2, "little") + b"\x3c\xc3\x69\x96")[:size]
    return np.frombuffer(pattern, dtype=_NUMERIC[base])[0].item(), pattern


def _offset(proto, expr: str, base: str) -> int | None:
    """The byte offset of the field ``expr`` in the CDR of ``proto``: where the bytes
    change between the field all 0x00 and all 0x11 (None if that is not one block)."""
    setter = _compile_setter(expr)
    old = eval(expr, {"m": proto})              # noqa: S307
    zero = 0.0 if _NUMERIC[base][1] == "f" else 0
    try:
        setter(proto, zero)
        a = np.frombuffer(msgs.to_cdr(proto), dtype=np.uint8)
        setter(proto, _MARK[base])
        b = np.frombuffer(msgs.to_cdr(proto), dtype=np.uint8)
    finally:
        setter(proto, old)
    size = np.dtype(_NUMERIC[base]).itemsize
    diff = np.flatnonzero(a != b)
    if a.size != b.size or diff.size != size or diff[-1] - diff[0] != size - 1:
        return None
    return int(diff[0])


def _compile_setter(expr: str):
    namespace: dict = {}
    exec(f"def set(m, v):\n    {expr} = v\n", namespace)     # noqa: S102 -- built above
    return namespace["set"]


_CODES = {"float64": "d", "float32": "f", "int32": "i", "uint32": "I", "int16": "h",
          "uint16": "H", "int8": "b", "uint8": "B", "char": "B"}


def _reader(leaves, offsets, proto: bytes):
    """A struct reading the values at their offsets, and the spans of bytes that are not
    values (start, end, the prototype's bytes), the encapsulation options left out."""
    fmt, pos, fixed = "<", 0, []
    for (_, base), off in zip(leaves, offsets):
        fmt += "x" * (off - pos) + _CODES[base]
        if off > pos:
            fixed.append((pos, off))
        pos = off + np.dtype(_NUMERIC[base]).itemsize
    if pos < len(proto):
        fixed.append((pos, len(proto)))
    spans = []
    for a, b in fixed:                       # bytes 2-3: options (the end padding's count)
        spans += [(x, y) for x, y in ((a, min(b, 2)), (max(a, 4), b)) if x < y]
    return struct.Struct(fmt), [(a, b, proto[a:b]) for a, b in spans]


def _blocks(leaves, offsets):
    """Runs of values of one type at consecutive offsets: one numpy assignment each."""
    blocks = []
    for i, ((_, base), off) in enumerate(zip(leaves, offsets)):
        dtype = np.dtype(_NUMERIC[base])
        if blocks:
            first, count, start, dt = blocks[-1]
            if dt == dtype and start + count * dt.itemsize == off and first + count == i:
                blocks[-1] = (first, count + 1, start, dt)
                continue
        blocks.append((i, 1, off, dtype))
    return blocks


_ITEM = re.compile(r"(.+)\[(\d+)\]")


def _filler(layout: "Layout"):
    """``fill(out, msg)``: the values of ``layout.values(msg)`` appended to the array('d')
    ``out``, a float64 sequence extended whole (a memory copy where it is an array('d'), not
    its values one by one); all of them or none, as the library's sequences are."""
    lines, leaves, i = [], layout.leaves, 0
    while i < len(leaves):
        item = _ITEM.fullmatch(leaves[i][0])
        seq = item.group(1) if item and item.group(2) == "0" else None
        k = 0
        while seq and i + k < len(leaves) and leaves[i + k] == (f"{seq}[{k}]", "float64"):
            k += 1                        # the sequence's items, all of them (the shape's)
        lines.append(f"out.extend({seq})" if k else f"out.append({leaves[i][0]})")
        i += k or 1
    if not any(line.startswith("out.extend") for line in lines):
        lines = ["out.extend(values(m))"]           # no sequence: the tuple is as fast
    body = "".join(f"        {line}\n" for line in lines)
    namespace = {"values": layout.values}
    exec(f"def fill(out, m):\n    n = len(out)\n    try:\n{body}"          # noqa: S102
         f"    except BaseException:\n        del out[n:]\n        raise\n", namespace)
    return namespace["fill"]
