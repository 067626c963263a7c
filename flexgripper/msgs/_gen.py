"""Message classes made from the rosbags Jazzy typestore: each type's fields (names, order,
types, sequence-ness) and constants as the library defines them, its defaults as rclpy gives
them, and a constructor that sets the defaults as they are and checks what it is given."""

from __future__ import annotations

import array
from dataclasses import dataclass, field
from functools import partial

from ._base import _REGISTRY, _Field, _Message, _checked

_TYPESTORE = None


def typestore():
    """The rosbags typestore of ROS 2 Jazzy (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def _short(ros_type: str) -> str:
    """``std_msgs/msg/Header`` -> ``std_msgs/Header``, as field types are written."""
    package, _, name = ros_type.split("/")
    return f"{package}/{name}"


# --------------------------------------------------------------------------------------------
# What the typestore knows of a type


def _fields(ros_type: str) -> tuple[_Field, ...]:
    """The fields of ``ros_type`` in the typestore's order (scalars, nested messages and
    unbounded sequences of them: all our types hold)."""
    from rosbags.interfaces import Nodetype

    out = []
    for name, (kind, detail) in typestore().fielddefs[ros_type][1]:
        seq, bound = kind == Nodetype.SEQUENCE, 0
        if seq:
            (kind, detail), bound = detail
        if bound or kind not in (Nodetype.NAME, Nodetype.BASE) or \
                (kind == Nodetype.BASE and detail[1]):
            raise NotImplementedError(f"{ros_type}.{name}: fixed-size arrays and bounded "
                                      "types are not supported")
        out.append(_Field(name, _short(detail) if kind == Nodetype.NAME else detail[0], seq))
    return tuple(out)


def _constants(ros_type: str) -> dict:
    """The constants of ``ros_type``; a ``byte`` one as 1-byte ``bytes``, as rclpy has it."""
    return {name: bytes([value]) if typ == "byte" else value
            for name, typ, value in typestore().fielddefs[ros_type][0]}


def library_text(ros_type: str) -> str:
    """The field and constant lines of ``ros_type`` as the library writes them, with the
    types of its own package named bare, as Jazzy's .msg files name them (``Pose pose`` in
    geometry_msgs/PoseStamped; the library qualifies every name)."""
    text, _ = typestore().gendefhash(ros_type, {}, ros_version=2)
    own = ros_type.split("/")[0] + "/"
    return "\n".join(line[len(own):] if line.startswith(own) else line
                     for line in text.split("\n"))


def _written_defaults(text: str) -> dict[str, str]:
    """``{field: literal}`` of the defaults a .msg text writes after a field name
    (``float64 w 1``); the typestore keeps none."""
    out = {}
    for line in text.splitlines():
        words = line.split("#")[0].split()
        if len(words) == 3 and "=" not in line:
            out[words[1]] = words[2]
    return out


# --------------------------------------------------------------------------------------------
# Defaults and the constructor


def _default(ros_type: str, spec: _Field, written: str | None):
    """What rclpy gives the field at first: a value, or (for a message or a sequence) what
    makes a fresh one."""
    prim = spec.prim
    if prim is None:
        return list if spec.seq else _REGISTRY[spec.base]
    if spec.seq:
        return partial(array.array, prim.typecode) if prim.typecode else list
    if written is None:
        return b"\x00" if prim.py is bytes else prim.py()
    if prim.py not in (int, float):
        raise NotImplementedError(f"{ros_type}.{spec.name}: written default {written!r}")
    return _checked(ros_type, spec, prim.py(written))


def _annotation(spec: _Field):
    if spec.prim is None:
        return list if spec.seq else _REGISTRY[spec.base]
    if spec.seq:
        return array.array if spec.prim.typecode else list
    return spec.prim.py


class _Factory:
    """The default of a field made fresh for each message (a message, a sequence)."""

    def __repr__(self):
        return "<factory>"


_NEW = _Factory()


def _field_source(i: int, name: str, default, namespace: dict) -> tuple[str, str]:
    """(parameter, statements) of one field in the constructor's source."""
    if callable(default):
        namespace[f"_new{i}"] = default
        param, first, test = f"{name}=_NEW", f"_new{i}()", f"{name} is _NEW"
    else:
        namespace[f"_v{i}"] = default
        param, first, test = f"{name}=_v{i}", name, f"{name} is _v{i}"
    return param, (f"    if {test}:\n        _put(self, {name!r}, {first})\n"
                   f"    else:\n        self.{name} = {name}\n")


def _constructor(cls_name: str, defaults: dict):
    """``__init__(self, *, field=default, ...)``: each default set as it is (it is valid, so
    unchecked), each given value through the checked assignment. Written as source, as
    dataclasses writes its constructors, for speed: messages are made at every tick."""
    namespace = {"_put": object.__setattr__, "_NEW": _NEW}
    parts = [_field_source(i, n, d, namespace) for i, (n, d) in enumerate(defaults.items())]
    source = (f"def __init__(self, *, {', '.join(p for p, _ in parts)}):\n"
              + "".join(body for _, body in parts))
    exec(source, namespace)             # our own source, from the typestore's field names
    init = namespace["__init__"]
    init.__qualname__ = f"{cls_name}.__init__"
    return init


def _dataclass_defaults(defaults: dict) -> dict:
    """The defaults as ``dataclasses.fields`` reports them (our constructor sets them)."""
    return {n: field(default_factory=d) if callable(d) else d for n, d in defaults.items()}


def generate(ros_type: str, doc: str, module: str, text: str | None = None) -> type:
    """The slotted dataclass of ``ros_type`` from the typestore, registered; ``text`` is its
    .msg text where the library's differs (:func:`library_text` otherwise)."""
    text = library_text(ros_type) if text is None else text
    specs = _fields(ros_type)
    written = _written_defaults(text)
    defaults = {s.name: _default(ros_type, s, written.get(s.name)) for s in specs}
    name = ros_type.split("/")[-1]
    namespace = {"__doc__": doc, "__module__": module, "__init__": _constructor(name, defaults),
                 "__annotations__": {s.name: _annotation(s) for s in specs},
                 **_constants(ros_type), **_dataclass_defaults(defaults)}
    cls = dataclass(init=False, slots=True, kw_only=True)(type(name, (_Message,), namespace))
    cls.ROS_TYPE = ros_type
    cls.DEFINITION = text
    cls._FIELDS = specs
    cls._BY_NAME = {s.name: s for s in specs}
    cls._PLAIN = {s.name: {"float64": float, "string": str}[s.base] for s in specs
                  if not s.seq and s.base in ("float64", "string")}
    _REGISTRY[_short(ros_type)] = cls
    return cls
