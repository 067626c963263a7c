"""What a designer asks before any simulation: statics, stress, yield force, modes [SI]."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .assembly import Model

__all__ = ["StaticResult", "static_response", "unit_gains", "yield_forces", "modal_table",
           "ModeRow", "check_forces"]


@dataclass(frozen=True)
class StaticResult:
    """Static equilibrium K u = B_u f under actuator forces f [N]."""

    force: np.ndarray
    u: np.ndarray
    outputs: dict            # name -> (ux, uy, theta)
    hinge_deflection: dict   # name -> (ux, uy, theta) in the hinge frame
    hinge_load: dict         # name -> (Fx, Fy, Mz) in the hinge frame
    stress_ratio: dict       # name -> peak stress / yield strength
    body_stress_ratio: dict = None   # elastic bodies: name -> peak von Mises / yield

    @property
    def max_stress_ratio(self) -> float:
        return max(self.stress_ratio.values()) if self.stress_ratio else 0.0

    @property
    def critical_hinge(self) -> str:
        return max(self.stress_ratio, key=self.stress_ratio.get)


def check_forces(model: Model, force) -> np.ndarray:
    f = np.atleast_1d(np.asarray(force, dtype=float))
    if f.shape != (len(model.actuator_names),):
        raise InputError([f"force: need {len(model.actuator_names)} value(s), one per actuator "
                          f"({', '.join(model.actuator_names)}), got {f.size}"])
    if not np.all(np.isfinite(f)):
        raise InputError([f"force: must be finite, got {f.tolist()}"])
    return f


def static_response(model: Model, force) -> StaticResult:
    """Displacements, hinge deflections and loads, and stress ratios under ``force``."""
    f = check_forces(model, force)
    u = np.linalg.solve(model.K, model.input_matrix @ f)
    outs = {k: v @ u for k, v in model.outputs.items()}
    defl, load, ratio = {}, {}, {}
    for h in model.hinges:
        defl[h.name] = h.deflection @ u
        load[h.name] = h.load @ u
        ratio[h.name] = float(h.model.stress_ratio(load[h.name]))
    return StaticResult(f, u, outs, defl, load, ratio, body_stress_ratios(model, u))


def body_stress_ratios(model: Model, u: np.ndarray) -> dict:
    """Peak von Mises stress / yield strength inside each elastic body, at the mesh's nodes.
    At a sharp re-entrant corner of an outline this peak grows as the mesh is refined (the
    elastic corner stress is unbounded; a cut part has a radius there): read it as where the
    body is loaded, and round the corner when it matters."""
    from ..fem2d.plane import von_mises

    spec = model.spec
    nu = spec.material.poisson_ratio if spec.plane == "strain" else None
    out = {}
    for name, (eb, slots) in model.elastic.items():
        s = np.tensordot(eb.stress, u[slots], axes=([2], [0]))
        out[name] = float(von_mises(s, nu).max()) / spec.material.yield_strength
    return out


def unit_gains(model: Model) -> dict:
    """Static (ux, uy, theta) of every output per unit force of each actuator: (3, nact)."""
    X = np.linalg.solve(model.K, model.input_matrix)
    return {k: v @ X for k, v in model.outputs.items()}


def yield_forces(model: Model) -> list:
    """Per actuator: (force in its positive and negative direction that first brings a hinge
    to its yield strength [N], which hinge, in each direction)."""
    out = []
    for a in range(len(model.actuator_names)):
        f = np.zeros(len(model.actuator_names))
        f[a] = 1.0
        r = static_response(model, f)
        # stress ratio is |linear|: the same in both directions for a single actuator
        crit = r.critical_hinge
        out.append((1.0 / r.stress_ratio[crit], crit))
    return out


@dataclass(frozen=True)
class ModeRow:
    number: int
    frequency: float         # [Hz]
    damping_ratio: float
    participation: float     # share of the controlled output's static gain (sum over all = 1)
    effective_mass: float    # mass of the equivalent oscillator driven by the actuator [kg]
    shape_at_output: np.ndarray   # (ux, uy, theta) of the controlled output point, per unit q


def modal_table(model: Model, count: int = 10, actuator: int = 0) -> list:
    """The first ``count`` modes with their participation in point C's response.

    Participation of mode i: (c phi_i)(phi_i^T b) / omega_i^2 over c K^-1 b, the share of the
    static gain from actuator force to the controlled output that mode i carries (the shares
    of all modes add up to 1; negative shares are modes that move C against the force).
    """
    if count < 1:
        raise InputError([f"count: must be >= 1, got {count}"])
    c = model.controlled
    b = model.actuator_matrix[:, actuator]      # (a stack's force: its effective mass too)
    static = c @ np.linalg.solve(model.K, b)
    name, _ = model.spec.controlled_output
    drives = (model.modes.T @ b) ** 2
    out = []
    for i in range(min(count, model.ndof)):
        phi = model.modes[:, i]
        w = 2.0 * math.pi * model.frequencies[i]
        share = (c @ phi) * (phi @ b) / (w * w) / static if static != 0 else math.nan
        drive = float((phi @ b) ** 2)          # 1/kg for a mass-normalised mode
        meff = 1.0 / drive if drive > 1e-12 * drives.max() else math.inf
        out.append(ModeRow(i + 1, float(model.frequencies[i]), float(model.damping_ratios[i]),
                           float(share), meff, model.outputs[name] @ phi))
    return out
