"""Validation shared by every input: numbers and YAML files, each problem named by its path.

Checks add to a :class:`~flexgripper.errors.Problems` collector instead of raising, so one
pass over a file reports everything that is wrong with it.
"""

from __future__ import annotations

import functools
import math
import numbers
import reprlib
import stat
import sys
from pathlib import Path

from .errors import InputError, Problems

__all__ = ["number", "read_yaml", "parse_yaml", "shown", "length", "is_time_step", "time_step",
           "MAX_YAML_BYTES", "MAX_SEGMENTS", "LENGTH_RANGE"]

#: dimensions of a flexure mechanism [m]: 1 nm (thin films, asymptotic checks) to 1 m. A value
#: outside is a unit slip: the geometry would overflow or need arrays of billions of points
LENGTH_RANGE = (1e-9, 1.0)

#: largest mechanism or parameter file read [bytes]: ours are a few kB; a larger one is a
#: mistake (a bag, a mesh) that the YAML parser would chew on for minutes
MAX_YAML_BYTES = 1 << 20
#: most segments per hinge (paper eq. 3): the dynamics converge by 4-8; each segment adds 3
#: dofs to a dense eigen-decomposition
MAX_SEGMENTS = 200


#: longest text of a value in a message [characters]
SHOWN_LENGTH = 80
_REPR = reprlib.Repr()          # a few items of each level: cheap on any value
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother, _REPR.maxlong = 3, SHOWN_LENGTH, \
    SHOWN_LENGTH, SHOWN_LENGTH
_KINDS = {str: "a string", list: "a list", tuple: "a list", dict: "a mapping"}


def _small(value, budget: int) -> int:
    """What is left of ``budget`` (characters, roughly) after ``value``'s repr, or -1 once it
    is spent: a walk that stops early, so a giant value costs no more than a small one."""
    if isinstance(value, str):
        return budget - len(value) - 2
    if isinstance(value, int) and not isinstance(value, bool):
        return budget - (value.bit_length() * 3) // 10 - 2 if value.bit_length() < 4 * budget \
            else -1
    if isinstance(value, dict):
        items = [x for kv in value.items() for x in kv]
    elif isinstance(value, (list, tuple, set, frozenset)):
        items = value
    else:
        return budget - 24                       # (a float, a bool, None, a date)
    budget -= 2
    for item in items:
        budget = _small(item, budget - 2)
        if budget < 0:
            return -1
    return budget


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def shown(value, limit: int = SHOWN_LENGTH) -> str:
    """``value`` for a message: its repr when that is at most ``limit`` characters, else its
    kind, its size and the repr's start (a YAML alias expanded into a giant list is never
    printed whole)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 200:
        return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1} digits"
    if _small(value, 2 * limit) >= 0:
        text = repr(value)
        if len(text) <= limit:
            return text
    kind = _KINDS.get(type(value), f"a {type(value).__name__}")
    if isinstance(value, (str, list, tuple, dict)):
        kind += " of " + _plural(len(value), "character" if isinstance(value, str) else "item")
    try:
        text = _REPR.repr(value)
    except ValueError:                            # (an integer too long to print)
        text = "..."
    start = text[:max(limit - len(kind) - 7, 8)].rstrip()
    return f"{kind} ({start} ...)"


def number(p: Problems, path: str, value, positive: bool = False, nonneg: bool = False,
           required: bool = True):
    """``value`` as a finite float, or None with the problem added under ``path``."""
    if value is None:
        if required:
            p.add(path, "is required")
        return None
    if isinstance(value, bool):
        p.add(path, f"must be a number, got {shown(value)}")
        return None
    try:
        v = float(value)
    except OverflowError:                           # an integer past a float's range
        p.add(path, "must be finite, got an integer past a float's range")
        return None
    except (TypeError, ValueError):
        p.add(path, f"must be a number, got {shown(value)}")
        return None
    if not math.isfinite(v):
        p.add(path, f"must be finite, got {shown(value)}")
        return None
    if positive and v <= 0:
        p.add(path, f"must be > 0, got {v:g}")
        return None
    if nonneg and v < 0:
        p.add(path, f"must be >= 0, got {v:g}")
        return None
    return v


def is_time_step(value) -> bool:
    """A real number (not a bool, a string or an array), finite and > 0."""
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and abs(value) <= sys.float_info.max and math.isfinite(value) and value > 0)


def time_step(value, name: str = "dt", what: str = "time step") -> float:
    """``value`` as a time step [s], or InputError naming ``name`` (the option, field or
    argument the user gave)."""
    if not is_time_step(value):
        raise InputError([f"{name}: must be a finite {what} > 0 [s], got {shown(value)}"])
    return float(value)


def length(p: Problems, path: str, value, required: bool = True):
    """``value`` as a length within :data:`LENGTH_RANGE` [m], or None with the problem."""
    v = number(p, path, value, positive=True, required=required)
    lo, hi = LENGTH_RANGE
    if v is not None and not lo <= v <= hi:
        p.add(path, f"must be a length from {lo:g} to {hi:g} m, got {v:g} (SI units: "
                    f"0.5 mm is 5e-4)")
        return None
    return v


def read_yaml(path):
    """(parsed document, text) of a YAML file; unreadable or malformed files raise
    InputError naming the file (and the line and column of a syntax error, or of a key
    given twice)."""
    where = str(path)
    try:
        info = Path(path).stat()
        if stat.S_ISDIR(info.st_mode):
            raise InputError(["is a folder: name a YAML file"], where=where)
        with open(path, "rb") as f:             # at most the limit and a byte, whatever
            raw = f.read(MAX_YAML_BYTES + 1)    # st_size says (0 for /proc files, a pipe
                                                # of <(...), /dev/zero)
    except OSError as exc:
        raise InputError([f"cannot read the file: {exc.strerror or exc}"], where=where) from None
    if len(raw) > MAX_YAML_BYTES:
        size = max(info.st_size, len(raw)) / 1e6
        raise InputError([f"is {size:.1f} MB or more; a mechanism or parameter file is a few "
                          f"kB (at most {MAX_YAML_BYTES >> 20} MB is read): is this the right "
                          f"file?"], where=where)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError([f"is not UTF-8 text (byte {exc.start} is {raw[exc.start]:#04x}): "
                          f"save it as UTF-8"], where=where) from None
    return parse_yaml(text, where), text


def parse_yaml(text: str, where: str):
    """The YAML document ``text`` parsed safely, refusing a key given twice in one mapping;
    malformed text raises InputError naming ``where`` (and the line and column)."""
    import yaml

    try:
        return yaml.load(text, Loader=_loader())  # noqa: S506 -- a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputError([f"not valid YAML{at}: {problem}"], where=where) from None


@functools.lru_cache(maxsize=None)
def _loader():
    """PyYAML's safe loader (libyaml's when there) that refuses duplicate keys, and names the
    place of a value its constructor cannot read (a 5000-digit integer, month 13)."""
    import yaml
    from yaml.constructor import ConstructorError

    class UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        def construct_object(self, node, deep=False):
            try:
                return super().construct_object(node, deep=deep)
            except (ValueError, OverflowError) as exc:
                raise ConstructorError(None, None, f"cannot read the value ({exc})",
                                       node.start_mark) from None

        def construct_mapping(self, node, deep=False):
            if isinstance(node, yaml.MappingNode):
                _refuse_duplicates(self, node, ConstructorError)
            return super().construct_mapping(node, deep=deep)

    return UniqueKeyLoader


def _refuse_duplicates(loader, node, error) -> None:
    """Raise ``error`` at the second of two equal keys of the mapping ``node``, as written
    (a merge key's ``<<`` entries may be overridden: that is what they are for; two ``<<``
    in one mapping would drop the first merge, so they are refused too)."""
    first: dict = {}
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            key = ("<<",)
        else:
            key = loader.construct_object(key_node)
        try:
            mark = first.setdefault(key, key_node.start_mark)
        except TypeError:                       # (an unhashable key: the constructor's)
            continue
        if mark is not key_node.start_mark:
            text = getattr(key_node, "value", None)
            written = shown(text) if isinstance(text, str) else shown(key)
            hint = " (merge several with <<: [*a, *b])" if key == ("<<",) else ""
            raise error("while reading a mapping", node.start_mark,
                        f"duplicate key {written} (first given at line {mark.line + 1}): "
                        f"the second would silently replace the first; keep one{hint}",
                        key_node.start_mark)
