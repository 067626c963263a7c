"""The fields of one whole-plate FEM level: mesh, displacements, stresses and mode shapes.

:func:`flexgripper.fem2d.whole.solve_whole` keeps only the figures (a few numbers per
level, cached as JSON): the mesh and the fields of a level of 400 000 dofs would make the
cache hundreds of MB. A picture of the solution needs them, so this module solves one level
again with ``whole.solve_level``, as the figures are (the mesher is deterministic: the same
mesh, constraints and loads), and returns the fields at the mesh's vertices (the corner
nodes of the P2 triangles, enough to draw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import plane, whole

__all__ = ["WholeFields", "whole_fields"]


@dataclass(frozen=True)
class WholeFields:
    """One level's fields per unit force [N] of each actuator (``actuators`` order), SI.

    p (2, nv) vertices [m], t (3, ne) triangles; u (2, nv, nact) displacement [m/N];
    von_mises (nv, nact) [Pa/N], nodal averages; frequencies (k,) [Hz] and modes
    (2, nv, k) the mass-normalised mode shapes [m/sqrt(kg)]; outputs: name -> (3, nact)
    (ux, uy, theta) of each output point as ``WholeResult.outputs``, and mode_outputs:
    name -> (3, k) the same in each mode (to match a mode's sign with another model's).
    """

    level: float
    p: np.ndarray
    t: np.ndarray
    actuators: tuple
    u: np.ndarray
    von_mises: np.ndarray
    frequencies: np.ndarray
    modes: np.ndarray
    outputs: dict
    mode_outputs: dict


def _eigen(Kt, Mt, lu, count: int):
    """Frequencies [Hz] and mass-normalised vectors of the first ``count`` modes."""
    from .whole import eigen

    lam, V = eigen(Kt, Mt, lu, count)
    return np.sqrt(lam) / (2.0 * math.pi), V


def _at_vertices(field: np.ndarray, nv: int) -> np.ndarray:
    """(2 N, k) interleaved plate dofs -> (2, nv, k) at the mesh's vertices (the first nv
    P2 nodes are the vertices, in the mesh's order)."""
    return np.moveaxis(field.reshape(-1, 2, field.shape[1])[:nv], 1, 0)


def whole_fields(spec, level: float, modes: int = 3) -> WholeFields:
    """Solve the whole plate of a validated mechanism at ``level`` again and keep its
    fields: the displacement and von Mises stress per unit force of each actuator and the
    first ``modes`` mode shapes."""
    s = whole.solve_level(spec, level)
    fem = s.fem
    p, t = fem.basis.mesh.p, fem.basis.mesh.t
    U = s.P @ s.X
    freqs, V = _eigen(s.Kt, s.Mt, s.lu, modes)
    Phi = s.P @ V
    maps = whole._point_maps(spec, fem)
    nu_strain = spec.material.poisson_ratio if spec.plane == "strain" else None
    vm = plane.von_mises(plane.nodal_stress(fem, U), nu_strain)
    nv = p.shape[1]
    return WholeFields(float(level), np.asarray(p), np.asarray(t),
                       tuple(a.name for a in spec.actuators), _at_vertices(U, nv),
                       np.asarray(vm)[:nv], freqs, _at_vertices(Phi, nv),
                       {k: S @ U for k, S in maps.items()},
                       {k: S @ Phi for k, S in maps.items()})
