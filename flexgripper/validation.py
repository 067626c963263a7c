"""The assembled models against the whole-plate FEM: one table of figures, as data.

The assembled model idealises the device twice: rigid faces where a hinge meets its body,
and (with ``body_model: rigid``) rigid bodies. The whole-plate FEM (``fem2d.whole``) has
neither, so comparing the rigid model, the elastic model and the FEM's finest level measures
what each idealisation costs, and the FEM's change over its last level says how much of the
difference is the FEM's own discretisation error.

Figures, per unit force [N] of each actuator (keys as ``WholeResult.figures``): every
output point's ux, uy; the input displacement (the actuator's generalised compliance
b^T K^-1 b); the input stiffness; the amplification (controlled output / input); each
hinge's first-yield force (yield strength / peak stress per newton); each body's peak von
Mises stress; and, under actuator 0, the first modes' frequencies and shares of the static
gain. A body's peak stress sits at a sharp re-entrant corner of its outline, where the
elastic stress is unbounded: neither model converges there, and the number says where the
body is loaded, not how strong it is.

The acceptance bounds (``BOUNDS``) are on the elastic model: it is the one meant to stand in
for the FEM in simulation. Nothing here prints; ``flexgripper validate`` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Row", "Bound", "Validation", "model_figures", "fem_figures", "compare",
           "BOUNDS", "SMALL", "bound_keys"]

#: (figure kind, largest |elastic - FEM| / |FEM|): C_x, C_y, input displacement,
#: amplification, f1, f2 at 0.5 %; f3 at 3 %; each hinge's first-yield force at 2 %
BOUNDS = (("controlled.ux", 0.005), ("controlled.uy", 0.005), ("input", 0.005),
          ("amplification", 0.005), ("f1", 0.005), ("f2", 0.005), ("f3", 0.03),
          ("yield_force", 0.02))
#: a displacement component below this fraction of its point's whole motion, or a modal
#: share below this fraction of the gain, is round-off (zero by symmetry): its relative
#: difference means nothing, and a bound on it is measured against the whole motion
SMALL = 1e-3


def model_figures(model, modes: int) -> dict:
    """The assembled model's figures by the FEM's names, per unit force of each actuator."""
    from .mechanism import modal_table, static_response

    X = np.linalg.solve(model.K, model.input_matrix)
    name, axis = model.spec.controlled_output
    out = {}
    for a, act in enumerate(model.actuator_names):
        b = model.input_matrix[:, a]
        for o, S in model.outputs.items():
            out[f"{o}.ux/{act}"], out[f"{o}.uy/{act}"] = S[0] @ X[:, a], S[1] @ X[:, a]
        out[f"input/{act}"] = b @ X[:, a]
        out[f"stiffness/{act}"] = 1.0 / out[f"input/{act}"]
        out[f"amplification/{act}"] = model.outputs[name][axis] @ X[:, a] / out[f"input/{act}"]
        f = np.zeros(len(model.actuator_names))
        f[a] = 1.0
        r = static_response(model, f)
        for h, ratio in r.stress_ratio.items():
            out[f"yield_force.{h}/{act}"] = 1.0 / ratio if ratio > 0 else math.inf
        for body in model.spec.bodies:
            ratios = r.body_stress_ratio or {}
            out[f"stress.{body.name}/{act}"] = (ratios[body.name] * model.spec.material.
                                                yield_strength if body.name in ratios
                                                else math.nan)
    for row in modal_table(model, min(modes, model.ndof)):
        out[f"f{row.number}"] = row.frequency
        out[f"share{row.number}"] = row.participation
    return {k: float(v) for k, v in out.items()}


def fem_figures(result) -> dict:
    """One FEM level's figures by the same names: ``figures()`` without the hinges' peak
    stresses and the gain (the yield forces and the controlled output carry them), with
    the modes' shares of the gain of actuator 0."""
    hinges = set(result.hinges)
    out = {k: v for k, v in result.figures().items()
           if not k.startswith("gain/")
           and not (k.startswith("stress.") and k[7:].split("/")[0] in hinges)}
    for i, s in enumerate(result.modal_share):
        out[f"share{i + 1}"] = float(s)
    return out


@dataclass(frozen=True)
class Row:
    """One figure in the three columns. change: the FEM's relative change over its last
    level (``WholeConvergence.change``; for a share, the absolute change), nan with one
    level; small: the FEM value is round-off next to its scale (see ``SMALL``)."""

    key: str
    unit: str
    rigid: float
    elastic: float
    fem: float
    change: float
    extrapolated: float
    small: bool

    def _vs(self, value: float) -> float:
        """(value - FEM) / FEM [%], nan where the FEM value is exactly 0."""
        return 100.0 * (value - self.fem) / self.fem if self.fem != 0 else math.nan

    @property
    def rigid_vs_fem(self) -> float:
        """(rigid - FEM) / FEM [%]."""
        return self._vs(self.rigid)

    @property
    def elastic_vs_fem(self) -> float:
        """(elastic - FEM) / FEM [%]."""
        return self._vs(self.elastic)


@dataclass(frozen=True)
class Bound:
    """An acceptance bound on the elastic model: |elastic - FEM| / scale <= limit, scale
    |FEM| (or the point's whole motion for a component that is round-off)."""

    key: str
    limit: float
    error: float

    @property
    def passed(self) -> bool:
        """Whether the elastic model is within the limit."""
        return bool(self.error <= self.limit)


@dataclass(frozen=True)
class Validation:
    """The comparison: rows in table order, the bounds, and the FEM's refinement sequence
    (``convergence.history``: one ``WholeResult`` per level, coarse to fine)."""

    mechanism: str
    actuators: tuple
    controlled: tuple            # (output name, axis 0 x | 1 y)
    modes: int
    rows: tuple
    bounds: tuple
    convergence: object          # fem2d.whole.WholeConvergence

    @property
    def passed(self) -> bool:
        """Whether every bound holds."""
        return all(b.passed for b in self.bounds)

    def row(self, key: str) -> Row:
        """The row of one figure by its key ('C.ux/piezo', 'f1', ...)."""
        return next(r for r in self.rows if r.key == key)

    def history(self) -> list:
        """Per level: level, elements, dofs, seconds, cached and every figure."""
        return [dict(level=h.level, elements=h.elements, dofs=h.dofs, seconds=h.seconds,
                     cached=h.cached, figures=fem_figures(h))
                for h in self.convergence.history]


def unit(key: str) -> str:
    """The SI unit of a figure, per newton of actuator force where it is a response."""
    head = key.split("/")[0]
    if head.startswith("f") and head[1:].isdigit():
        return "Hz"
    if head.startswith("share"):
        return "1"
    return {"input": "m/N", "stiffness": "N/m", "amplification": "m/m",
            "yield_force": "N", "stress": "Pa/N"}.get(head.split(".")[0], "m/N")


def _scale(key: str, figures: dict) -> float:
    """What a figure is round-off against: its point's whole motion for a displacement
    component, 1 (the whole gain) for a modal share, else nan (never small)."""
    head, _, act = key.partition("/")
    if head.endswith((".ux", ".uy")):
        base = head.rsplit(".", 1)[0]
        return math.hypot(figures[f"{base}.ux/{act}"], figures[f"{base}.uy/{act}"])
    return 1.0 if head.startswith("share") else math.nan


def _keys(spec, actuators, modes: int) -> list:
    """Table order: per actuator the outputs (the controlled one first), the input figures,
    the hinges' yield forces and the bodies' stresses; then the modes."""
    ctrl = spec.controlled_output[0]
    outputs = [ctrl] + [o.name for o in spec.outputs if o.name != ctrl]
    keys = []
    for act in actuators:
        keys += [f"{o}.{c}/{act}" for o in outputs for c in ("ux", "uy")]
        keys += [f"{k}/{act}" for k in ("input", "stiffness", "amplification")]
        keys += [f"yield_force.{h.name}/{act}" for h in spec.hinges]
        keys += [f"stress.{b.name}/{act}" for b in spec.bodies]
    for i in range(1, modes + 1):
        keys += [f"f{i}", f"share{i}"]
    return keys


def bound_keys(spec, actuators) -> list:
    """(figure key, limit) of every bound, for each actuator."""
    ctrl = spec.controlled_output[0]
    out = []
    for kind, limit in BOUNDS:
        if kind.startswith("controlled."):
            out += [(f"{ctrl}.{kind[11:]}/{a}", limit) for a in actuators]
        elif kind in ("input", "amplification"):
            out += [(f"{kind}/{a}", limit) for a in actuators]
        elif kind == "yield_force":
            out += [(f"yield_force.{h.name}/{a}", limit) for a in actuators for h in spec.hinges]
        else:
            out.append((kind, limit))
    return out


def _change(conv, key: str) -> float:
    """The FEM's change over its last level: whole.py's, or for a share the absolute one."""
    if key in conv.change:
        return float(conv.change[key])
    if len(conv.history) < 2:
        return math.nan
    i = int(key[5:]) - 1
    return abs(float(conv.history[-1].modal_share[i] - conv.history[-2].modal_share[i]))


def compare(rigid, elastic, conv, modes: int) -> Validation:
    """The table of ``modes`` modes and the bounds from the rigid and the elastic model of
    one mechanism and the FEM's refinement sequence ``conv`` (``whole.converged``)."""
    spec = elastic.spec
    fem = fem_figures(conv.finest)
    mr, me = model_figures(rigid, max(modes, 3)), model_figures(elastic, max(modes, 3))
    acts = tuple(elastic.actuator_names)
    modes = min(modes, len(conv.finest.frequencies), rigid.ndof, elastic.ndof)
    rows = []
    for key in _keys(spec, acts, modes):
        scale = _scale(key, fem)
        rows.append(Row(key, unit(key), mr[key], me[key], fem[key], _change(conv, key),
                        float(conv.extrapolated.get(key, math.nan)),
                        bool(abs(fem[key]) < SMALL * scale)))
    bounds = []
    for key, limit in bound_keys(spec, acts):
        if key not in fem or key not in me:
            continue                  # fewer modes than the bound needs
        scale = _scale(key, fem)
        ref = scale if abs(fem[key]) < SMALL * scale else abs(fem[key])
        bounds.append(Bound(key, limit, abs(me[key] - fem[key]) / ref))
    return Validation(spec.name, acts, tuple(spec.controlled_output), modes, tuple(rows),
                      tuple(bounds), conv)
