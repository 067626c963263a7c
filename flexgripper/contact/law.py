"""Normal contact laws as piecewise-linear pieces, and the contact's stresses [SI].

A linear law (a box's flat face, a cylinder's line contact) is one piece, F = k delta.

Hertz's sphere on a flat, F = 4/3 E* sqrt(R) delta^1.5, is replaced by its interpolant on a
geometric grid of penetrations delta_j = delta_1 r^(j-1) (r = ``HERTZ_RATIO``), linear from 0
to delta_1. Between grid points the system is then linear, so each piece is stepped exactly
and the grid crossings are located like any contact event; the law's error is the
interpolant's, at most 0.023 % of the force at r = 1.05 (the secant of delta^1.5 on
[a, r a]: (3/32)(r - 1)^2), and exact at the grid points.

Contact pressures (Johnson, Contact Mechanics, 1985, ch. 4 and 6): a sphere's peak Hertz
pressure p0 = (6 F E*^2 / (pi^3 R^2))^(1/3), a cylinder's p0 = sqrt(F E* / (pi R L)); the
aluminium under it starts to yield where p0 = 1.6 Y (sphere, nu 0.3; 1.67 Y for a cylinder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .objects import ObjectSpec, effective_modulus

__all__ = ["NormalLaw", "normal_law", "HERTZ_RATIO", "YIELD_ONSET"]

#: ratio of consecutive grid penetrations of the Hertz interpolant
HERTZ_RATIO = 1.05
#: p0 / yield strength where a flat under a sphere starts to yield (Johnson, sec. 6.2)
YIELD_ONSET = 1.6


@dataclass(frozen=True)
class NormalLaw:
    """F(delta) >= 0 of one jaw's contact: bins [edges[b], edges[b+1]) with
    F = slope[b] delta + offset[b]; the last bin is open-ended."""

    edges: np.ndarray            # (nb,) penetrations [m], edges[0] = 0
    slope: np.ndarray            # (nb,) [N/m]
    offset: np.ndarray           # (nb,) [N]
    kind: str                    # hertz | linear
    modulus: float               # E* [Pa] (hertz); 0 for a linear law
    radius: float                # [m]
    length: float | None         # cylinder [m]

    def bin_of(self, delta: float) -> int:
        return int(max(0, np.searchsorted(self.edges, delta, side="right") - 1))

    def force(self, delta: float) -> float:
        """The law itself (Hertz's closed form, not its interpolant) [N]."""
        if delta <= 0.0:
            return 0.0
        if self.kind == "hertz":
            return 4.0 / 3.0 * self.modulus * math.sqrt(self.radius) * delta ** 1.5
        return float(self.slope[0]) * delta

    def penetration(self, force: float) -> float:
        """The law's inverse [m]."""
        if force <= 0.0:
            return 0.0
        if self.kind == "hertz":
            return (0.75 * force / (self.modulus * math.sqrt(self.radius))) ** (2.0 / 3.0)
        return force / float(self.slope[0])

    def pressure(self, force: float) -> float:
        """Peak contact pressure p0 [Pa] (Hertz sphere or cylinder); nan for a flat."""
        if force <= 0.0:
            return 0.0
        if self.kind == "hertz":
            return (6.0 * force * self.modulus ** 2 / (math.pi ** 3 * self.radius ** 2)) \
                ** (1.0 / 3.0)
        if self.length is not None and self.modulus > 0:
            return math.sqrt(force * self.modulus / (math.pi * self.radius * self.length))
        return math.nan


def characteristic_force(obj: ObjectSpec, Es: float, jaw_yield: float) -> float:
    """The force a Hertz contact is meant for [N]: the least of the object's crush force
    and the force where the jaw's surface starts to yield."""
    R = obj.radius

    def at_pressure(p):
        return math.pi ** 3 * R * R * p ** 3 / (6.0 * Es * Es)

    forces = [at_pressure(YIELD_ONSET * jaw_yield)]
    if obj.crush_pressure is not None:
        forces.append(at_pressure(obj.crush_pressure))
    if obj.crush_strain is not None:
        forces.append(4.0 / 3.0 * Es * math.sqrt(R) * (0.5 * obj.crush_strain * obj.diameter)
                      ** 1.5)
    return min(forces)


#: the Hertz grid spans these multiples of the characteristic force
FORCE_SPAN = (1e-4, 1e3)


def normal_law(obj: ObjectSpec, jaw_material, plate_thickness: float) -> NormalLaw:
    """The object's law against a jaw of ``jaw_material``; a Hertz grid covering
    ``FORCE_SPAN`` times the characteristic force (below: the first secant; above: the last
    one continued)."""
    if obj.law == "linear":
        z = np.zeros(1)
        return NormalLaw(z, np.array([obj.stiffness]), z, "linear", 0.0, obj.radius, None)
    Es = effective_modulus(obj.youngs_modulus, obj.poisson_ratio,
                           jaw_material.youngs_modulus, jaw_material.poisson_ratio)
    if obj.shape == "cylinder":
        L = obj.length or plate_thickness
        k = math.pi / 4.0 * Es * L        # the line contact's common linear form
        z = np.zeros(1)
        return NormalLaw(z, np.array([k]), z, "linear", Es, obj.radius, L)
    c = 4.0 / 3.0 * Es * math.sqrt(obj.radius)
    F0 = characteristic_force(obj, Es, jaw_material.yield_strength)
    d_lo, d_hi = ((s * F0 / c) ** (2.0 / 3.0) for s in FORCE_SPAN)
    n = int(math.ceil(math.log(d_hi / d_lo) / math.log(HERTZ_RATIO)))
    grid = d_lo * HERTZ_RATIO ** np.arange(n + 1)
    edges = np.concatenate([[0.0], grid])
    F = c * edges ** 1.5
    slope = np.diff(F) / np.diff(edges)
    slope = np.append(slope, slope[-1])
    offset = F - slope * edges
    return NormalLaw(edges, slope, offset, "hertz", Es, obj.radius, None)
