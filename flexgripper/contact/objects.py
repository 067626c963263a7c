"""Objects between the jaws: shape, mass, contact law, friction, holder and crush limit [SI].

An object is given in the mechanism file (``object:``), in the sim node's parameters or at
run time, as a mapping; ``{preset: bead}`` starts from a preset and overrides its fields::

    object:
      preset: bead                 # bead | cell (the defaults below), or give every field
      shape: sphere                # sphere | cylinder (axis out of the plate) | box
      diameter: 0.2e-3             # sphere, cylinder [m]; box: size: [width, height] [m]
      position: [0.0, 9.305e-3]    # centre [m], gripper_base frame; default: the jaws' gap
      density: 2500.0              # [kg/m^3] (or mass: [kg])
      law: hertz                   # hertz (youngs_modulus, poisson_ratio) | linear (stiffness)
      damping: 1.3e-3              # viscous damping of the normal contact [N s/m]
      friction: 0.4                # Coulomb coefficient at the jaw faces [-]
      holder: {stiffness: 1.0, damping_ratio: 0.7}   # to ground until released; or null
      crush_pressure: 2.0e9        # the object is crushed past this contact pressure [Pa]
      crush_strain: null           # ... or past this compression / diameter [-]

Presets (representative values; the object's own datasheet wins):

- ``bead``: a 0.2 mm soda-lime glass microsphere: E 72 GPa, nu 0.22, rho 2500 kg/m^3
  (handbook values of soda-lime glass); friction 0.4 against dry aluminium (glass on metal,
  0.3-0.6 in friction tables); crushed past a Hertz contact pressure of 2 GPa (onset of
  ring cracks in soda-lime glass under a sphere, 1.5-3 GPa); contact damping 1.3 mN s/m,
  3 % of critical for the bead's 0.7 MHz mode between the jaws at 1 mN (glass bounces).
- ``cell``: a soft 0.2 mm biological cell (a large oocyte or embryo): E 20 kPa (micro-
  indentation of cells and oocytes gives 1-100 kPa), nu 0.49 (nearly incompressible),
  rho 1050 kg/m^3 (cytoplasm); crushed past 30 % compression of its diameter (a round
  membrane-rupture figure); friction 0.1 (wet); contact damping 0.1 mN s/m, half of
  critical for the cell on its 2 N/m contact stiffness at 20 uN (a Kelvin-Voigt damper much
  stronger than that pushes a 4 ng cell away from the jaws faster than they close).

The object translates in the plane (its rotation is not modelled): it touches each jaw at
the face point opposite its centre, where it was placed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError, Problems
from ..validate import LENGTH_RANGE, length, number, parse_yaml, shown

__all__ = ["ObjectSpec", "PRESETS", "RANGES", "parse_object", "parse_object_text",
           "parse_position_text", "placed", "effective_modulus"]

_FIELDS = {"preset", "name", "shape", "diameter", "size", "length", "position", "density",
           "mass", "law", "youngs_modulus", "poisson_ratio", "stiffness", "damping",
           "friction", "tangential_ratio", "holder", "crush_pressure", "crush_strain"}


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    shape: str                   # sphere | cylinder | box
    diameter: float              # sphere, cylinder [m] (box: its width)
    size: tuple                  # box (width, height) [m]; sphere/cylinder (d, d)
    length: float | None         # cylinder: along z [m] (None: the plate thickness)
    position: np.ndarray | None  # centre [m]; None: in the jaws' gap
    density: float               # [kg/m^3]
    mass: float | None           # [kg]; None: density x volume
    law: str                     # hertz | linear
    youngs_modulus: float | None  # hertz [Pa]
    poisson_ratio: float | None
    stiffness: float | None      # linear [N/m]
    damping: float               # viscous, normal [N s/m]
    friction: float              # [-]
    tangential_ratio: float      # stick stiffness / normal stiffness [-]
    holder: tuple | None         # (stiffness [N/m], damping ratio [-])
    crush_pressure: float | None  # [Pa]
    crush_strain: float | None   # [-]

    @property
    def radius(self) -> float:
        return 0.5 * self.diameter

    def half_extent(self, normal) -> float:
        """Distance from the centre to the surface along a unit ``normal`` [m]."""
        if self.shape != "box":
            return self.radius
        return 0.5 * (abs(normal[0]) * self.size[0] + abs(normal[1]) * self.size[1])

    def volume(self, plate_thickness: float) -> float:
        r = self.radius
        if self.shape == "sphere":
            return 4.0 / 3.0 * math.pi * r ** 3
        if self.shape == "cylinder":
            return math.pi * r * r * (self.length or plate_thickness)
        return self.size[0] * self.size[1] * plate_thickness

    def object_mass(self, plate_thickness: float) -> float:
        return self.mass if self.mass is not None else self.density * self.volume(
            plate_thickness)


PRESETS = {
    "bead": dict(name="glass_bead", shape="sphere", diameter=0.2e-3, density=2500.0,
                 law="hertz", youngs_modulus=72e9, poisson_ratio=0.22, damping=1.3e-3,
                 friction=0.4, tangential_ratio=0.8,
                 holder={"stiffness": 1.0, "damping_ratio": 0.7}, crush_pressure=2e9),
    "cell": dict(name="cell", shape="sphere", diameter=0.2e-3, density=1050.0, law="hertz",
                 youngs_modulus=20e3, poisson_ratio=0.49, damping=1e-4, friction=0.1,
                 tangential_ratio=0.7, holder={"stiffness": 0.01, "damping_ratio": 0.7},
                 crush_strain=0.3),
}


def effective_modulus(E1: float, nu1: float, E2: float, nu2: float) -> float:
    """Hertz's E* = 1 / ((1 - nu1^2) / E1 + (1 - nu2^2) / E2) [Pa]."""
    return 1.0 / ((1.0 - nu1 * nu1) / E1 + (1.0 - nu2 * nu2) / E2)


#: what each number of an object may be: field -> (low, high, unit, note); past them a
#: value is a slip of units, and the contact law's grid or the object's dynamics would
#: overflow or divide by zero
RANGES = {
    "density": (1.0, 1e5, "kg/m^3", "aerogel to osmium"),
    "mass": (1e-24, 1e3, "kg", "a 1 nm bead to a 1 t load"),
    "youngs_modulus": (1.0, 1e13, "Pa", "a soft gel to diamond"),
    "stiffness": (1e-6, 1e12, "N/m", ""),
    "damping": (0.0, 1e3, "N s/m", "the bead's is 1.3e-3"),
    "friction": (0.0, 10.0, "", "a Coulomb coefficient: 0.1-1 for most pairs"),
    "tangential_ratio": (1e-3, 10.0, "", "stick over normal stiffness: about 0.8"),
    "holder.stiffness": (1e-9, 1e6, "N/m", ""),
    "holder.damping_ratio": (0.0, 10.0, "", "1 is critical damping"),
    "crush_pressure": (1.0, 1e12, "Pa", ""),
    "crush_strain": (1e-6, 0.999, "", "a fraction of the diameter, below 1"),
}


def _ranged(p: Problems, path: str, value, default=None, required: bool = True):
    """``value`` (``default`` when absent) as a number within ``RANGES[path]``, or None
    with the problem added under ``path``."""
    lo, hi, unit, note = RANGES[path]
    if value is None:
        value = default
    if value is None and not required:
        return None
    v = number(p, path, value)
    if v is not None and not lo <= v <= hi:
        p.add(path, f"must be from {lo:g} to {hi:g}{' ' + unit if unit else ''}, got {v:g}"
                    + (f" ({note})" if note else ""))
        return None
    return v


def _holder(p: Problems, path: str, value):
    if value is None:
        return None
    if not isinstance(value, dict) or set(map(str, value)) - {"stiffness", "damping_ratio"}:
        p.add(path, f"must be {{stiffness: N/m, damping_ratio: -}} or null, got "
                    f"{shown(value)}")
        return None
    k = _ranged(p, f"{path}.stiffness", value.get("stiffness"))
    z = _ranged(p, f"{path}.damping_ratio", value.get("damping_ratio"), 0.7)
    return None if k is None or z is None else (k, z)


def _fields(p: Problems, value) -> dict:
    """The object's fields: its preset's, overridden by those given."""
    if isinstance(value, str):
        value = {"preset": value}
    if not isinstance(value, dict):
        p.add("", f"must be a preset name ({', '.join(PRESETS)}) or a mapping of fields, "
                  f"got {shown(value)}")
        p.raise_if_any()
    for k in sorted(set(map(str, value)) - _FIELDS):
        p.add(k, f"is not an object field (fields: {', '.join(sorted(_FIELDS))})")
    data = {}
    if "preset" in value:
        preset = value["preset"]
        if not (isinstance(preset, str) and preset in PRESETS):
            p.add("preset", f"must be one of {', '.join(PRESETS)}, got {shown(preset)}")
            p.raise_if_any()
        data.update(PRESETS[preset])
    data.update({k: v for k, v in value.items() if k != "preset"})
    name = data.get("name", value.get("preset", "object"))
    if isinstance(name, (int, float)) and not isinstance(name, bool):
        data["name"] = str(name)
    elif not (isinstance(name, str) and name.strip()):
        p.add("name", f"must be a non-empty string, got {shown(name)}")
    else:
        data["name"] = name
    return data


def _shape(p: Problems, data: dict, given: dict):
    """(shape, diameter, size, length) [m], each length within LENGTH_RANGE."""
    shape = data.get("shape", "sphere")
    if not (isinstance(shape, str) and shape in ("sphere", "cylinder", "box")):
        p.add("shape", f"must be sphere, cylinder or box, got {shown(shape)}")
    size, diameter = (None, None), None
    if shape == "box":
        s = data.get("size")
        if not (isinstance(s, (list, tuple)) and len(s) == 2):
            p.add("size", f"a box needs size: [width, height] [m], got {shown(s)}")
        else:
            w, h = (length(p, f"size[{i}]", s[i]) for i in range(2))
            size, diameter = (w, h), w
    else:
        if given.get("size") is not None:            # (it would be ignored)
            p.add("size", f"a {shape} takes diameter: [m]; size: [width, height] is a box's")
        diameter = length(p, "diameter", data.get("diameter"))
        size = (diameter, diameter)
    return shape, diameter, size, length(p, "length", data.get("length"), required=False)


def _position(p: Problems, value):
    """The centre [m] (None: in the jaws' gap), finite and within 1 m of the origin."""
    if value is None:
        return None
    try:
        position = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        position = None
    if position is None or position.shape != (2,) or not np.all(np.isfinite(position)):
        p.add("position", f"must be [x, y] [m], got {shown(value)}")
        return None
    if np.abs(position).max() > LENGTH_RANGE[1]:
        p.add("position", f"must lie within {LENGTH_RANGE[1]:g} m of the origin (SI: metres), "
                          f"got {shown(value)}")
        return None
    return position


def _law(p: Problems, data: dict, given: dict, shape: str):
    """(law, youngs_modulus, poisson_ratio, stiffness) of the normal contact."""
    law = data.get("law", "hertz")
    E = nu = k = None
    for key, wrong in (("stiffness", "hertz"), ("youngs_modulus", "linear"),
                       ("poisson_ratio", "linear")):
        if key in given and law == wrong:
            p.add(key, f"is not used by law: {law} (a Hertz law takes youngs_modulus and "
                       f"poisson_ratio, a linear one stiffness)")
    if law == "hertz":
        if shape == "box":
            p.add("law", "a box's flat faces have no Hertz law: use law: linear with stiffness")
        E = _ranged(p, "youngs_modulus", data.get("youngs_modulus"))
        nu = number(p, "poisson_ratio", data.get("poisson_ratio", 0.3))
        if nu is not None and not -1.0 < nu <= 0.5:
            p.add("poisson_ratio", f"must be in (-1, 0.5], got {nu:g}")
    elif law == "linear":
        k = _ranged(p, "stiffness", data.get("stiffness"))
    else:
        p.add("law", f"must be hertz or linear, got {shown(law)}")
    return law, E, nu, k


def parse_object(value, where: str = "object") -> ObjectSpec:
    """An :class:`ObjectSpec` from a mapping (or a preset's name); every problem is
    reported at once, each with its field: types, finiteness and physical ranges
    (:data:`RANGES`; lengths within :data:`~flexgripper.validate.LENGTH_RANGE`)."""
    p = Problems(where)
    data = _fields(p, value)
    given = value if isinstance(value, dict) else {}
    shape, diameter, size, length_z = _shape(p, data, given)
    position = _position(p, data.get("position"))
    density = _ranged(p, "density", data.get("density"), 1000.0)
    mass = _ranged(p, "mass", data.get("mass"), required=False)
    law, E, nu, k = _law(p, data, given, shape)
    tau = _ranged(p, "damping", data.get("damping"), 0.0)
    mu = _ranged(p, "friction", data.get("friction"), 0.0)
    ratio = _ranged(p, "tangential_ratio", data.get("tangential_ratio"), 0.8)
    holder = _holder(p, "holder", data.get("holder"))
    crush_p = _ranged(p, "crush_pressure", data.get("crush_pressure"), required=False)
    crush_s = _ranged(p, "crush_strain", data.get("crush_strain"), required=False)
    p.raise_if_any()
    return ObjectSpec(data["name"], shape, diameter, size, length_z, position, density, mass,
                      law, E, nu, k, tau, mu, ratio, holder, crush_p, crush_s)


def parse_object_text(text, where: str = "object") -> ObjectSpec:
    """The ``object`` parameter: a preset's name or the object's fields as a YAML mapping."""
    text = str(text or "").strip()
    if not text:
        raise InputError(["empty; give a preset (bead, cell) or the object's fields as a YAML "
                          "mapping"], where=where)
    return parse_object(parse_yaml(text, where), where)


def parse_position_text(text, where: str = "object_position"):
    """The ``object_position`` parameter: '[x, y]' [m] (None when empty: the jaws' gap)."""
    text = str(text or "").strip()
    if not text:
        return None
    p = Problems()
    try:
        pos = _position(p, parse_yaml(text, where))
    except InputError:
        pos = None
    if pos is None:
        raise InputError([f"'[x, y]' in m within {LENGTH_RANGE[1]:g} m of the origin, or "
                          f"empty, got {shown(text)}"], where=where)
    return pos


def placed(obj: ObjectSpec, position) -> ObjectSpec:
    """The same object at another centre [m]."""
    pos = np.asarray(position, dtype=float)
    if pos.shape != (2,) or not np.all(np.isfinite(pos)):
        raise InputError([f"position: must be [x, y] [m], got {shown(position)}"])
    return replace(obj, position=pos)
