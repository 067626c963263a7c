"""Linear-elastic materials (SI units: Pa, kg/m^3).

A material is four numbers; the named ones are typical handbook values for the alloys
that flexure mechanisms are cut from (wire EDM). ``aluminium`` is the paper's material
(E = 70 GPa, rho = 2700 kg/m^3, nu = 0.35) with the yield strength of 6061-T6.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .errors import InputError
from .validate import shown

__all__ = ["Material", "MATERIALS", "material", "effective_modulus"]


_UNITS = {"youngs_modulus": "Pa", "density": "kg/m^3", "yield_strength": "Pa",
           "poisson_ratio": "-"}


@dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material.

    youngs_modulus [Pa], poisson_ratio [-], density [kg/m^3], yield_strength [Pa];
    thermal_expansion [1/K] (None: not known; a thermal drift then needs it).
    """

    name: str
    youngs_modulus: float
    poisson_ratio: float
    density: float
    yield_strength: float
    thermal_expansion: float | None = None

    def __post_init__(self):
        problems = []
        # ranges of real solids in SI (aerogels to osmium, elastomers to diamond): a value
        # outside is a unit slip (MPa for Pa, g/cm^3 for kg/m^3) that would give inf/nan
        for field, low, high in (("youngs_modulus", 1e3, 1e13),
                                 ("density", 1.0, 1e5),
                                 ("yield_strength", 1e3, 1e11),
                                 ("poisson_ratio", -1.0, 0.5)):
            value = getattr(self, field)
            try:
                value = float(value)
            except (TypeError, ValueError, OverflowError):
                problems.append(f"{field}: must be a number, got {shown(value)}")
                continue
            if not math.isfinite(value):
                problems.append(f"{field}: must be finite, got {shown(value)}")
            elif not low < value < high:
                problems.append(f"{field}: must be in ({low:g}, {high:g}) "
                                f"[{_UNITS[field]}], got {value:g}")
            else:
                object.__setattr__(self, field, value)
        alpha = self.thermal_expansion
        if alpha is not None:                   # (a string such as 23e-6: YAML 1.1's)
            try:
                value = None if isinstance(alpha, bool) else float(alpha)
            except (TypeError, ValueError, OverflowError):
                value = None
            if value is None or not 0.0 <= value < 1e-3:
                problems.append(f"thermal_expansion: must be a number in [0, 1e-3) [1/K], got "
                                f"{shown(alpha)}")
            else:
                object.__setattr__(self, "thermal_expansion", value)
        if problems:
            raise InputError(problems, where=f"material {shown(self.name)}")

    @property
    def shear_modulus(self) -> float:
        """G = E / (2 (1 + nu)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


MATERIALS = {
    m.name: m
    for m in (
        # The paper's aluminium; yield strength of 6061-T6 (ASM handbook: 276 MPa);
        # thermal expansion (20-100 C) from the same handbooks, for each below.
        Material("aluminium", 70e9, 0.35, 2700.0, 276e6, 23.6e-6),
        # High-strength aluminium often chosen for flexures (ASM: 7075-T6).
        Material("aluminium_7075", 71.7e9, 0.33, 2810.0, 503e6, 23.4e-6),
        # Ti-6Al-4V, annealed (ASM).
        Material("titanium", 113.8e9, 0.342, 4430.0, 880e6, 8.6e-6),
        # Hardened and tempered spring steel (e.g. 50CrV4 / AISI 6150).
        Material("spring_steel", 206e9, 0.29, 7850.0, 1180e6, 11.5e-6),
    )
}


def material(name: str = "aluminium", **overrides) -> Material:
    """A named material, optionally with some of its values replaced.

    ``material("aluminium", yield_strength=250e6)``; ``material("custom", youngs_modulus=...,
    poisson_ratio=..., density=..., yield_strength=...)`` builds a new one (all four needed).
    """
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if isinstance(name, (int, float)) and not isinstance(name, bool):
        name = str(name)                        # (name: 7075)
    if not isinstance(name, str) or not name.strip():
        raise InputError([f"name: must be a non-empty string, got "
                          f"{repr(name) if isinstance(name, str) else type(name).__name__}"])
    if name in MATERIALS:
        return replace(MATERIALS[name], **overrides) if overrides else MATERIALS[name]
    missing = [f for f in ("youngs_modulus", "poisson_ratio", "density", "yield_strength")
               if f not in overrides]
    if missing:
        known = ", ".join(sorted(MATERIALS))
        raise InputError([f"material: unknown name {shown(name)} (known: {known}); a custom "
                          f"material needs {', '.join(missing)}"])
    return Material(name, **overrides)


def effective_modulus(mat: Material, plane: str = "stress") -> tuple[float, float]:
    """(E', nu') of the 2-D problem: plane stress (E, nu) or plane strain (E/(1-nu^2), nu/(1-nu)).

    Plane strain with (E, nu) is exactly plane stress with (E', nu'); the shear modulus is
    the same in both.
    """
    if plane == "stress":
        return mat.youngs_modulus, mat.poisson_ratio
    if plane == "strain":
        nu = mat.poisson_ratio
        return mat.youngs_modulus / (1.0 - nu * nu), nu / (1.0 - nu)
    raise InputError([f"plane: must be 'stress' or 'strain', got {shown(plane)}"])
