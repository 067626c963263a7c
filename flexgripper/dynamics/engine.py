"""Real-time dynamics of M u'' + B u' + K u = B_u f: exact, reduced, and safe with bad input.

Structure used (SPEC section 2, Dynamics):

- Modal coordinates. Damping is proportional (Rayleigh or modal), so u = Phi q decouples
  into independent oscillators q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i = phi_i^T B_u f.
- Exact zero-order hold for any step (``zoh.oscillator_zoh``): a step of 1 ms equals 100 of
  10 us to round-off, and the hinges' MHz modes, which would make explicit integration
  hopeless, are stable at any step.
- Model reduction with static correction: the modes kept are integrated, the others enter
  quasi-statically through the residual flexibility R = K^-1 B_u - sum_kept phi phi^T B_u /
  w^2, so that u = Phi_k q + R f and the steady state (DC gain) of every output stays exact.

:class:`Engine` is immutable and shared (MuJoCo's model); its :class:`~.simulator.Simulator`
is the mutable state (MuJoCo's data, in :mod:`.simulator`): many simulators of one engine
cost a few arrays each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..validate import time_step
from ..mechanism.assembly import Model
from .zoh import oscillator_zoh

if TYPE_CHECKING:
    from .simulator import Simulator

__all__ = ["Engine", "STRESS_MODES_UP_TO"]


def _support_points(S: np.ndarray) -> np.ndarray:
    """Rows of S that can be the peak of |S @ L| for some load L (convex-hull vertices).

    max_p |s_p . L| is the support function of the point set {+-s_p}; only the vertices of
    its convex hull can attain it, so the others can be dropped without changing any peak.
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = np.vstack([S, -S])
    scale = np.abs(S).max(axis=0)
    scale[scale == 0] = 1.0
    try:
        hull = ConvexHull(pts / scale)
    except (QhullError, ValueError):
        return S
    keep = np.unique(hull.vertices % S.shape[0])
    return S[keep]


@dataclass(frozen=True)
class Engine:
    """The dynamics of one model, reduced to ``kept`` modes with static correction."""

    model: Model
    kept: np.ndarray                 # indices of the integrated modes
    omega: np.ndarray                # [rad/s]
    zeta: np.ndarray
    modal_input: np.ndarray          # (m, nact): phi^T B_u
    residual: np.ndarray             # (ndof, nact): static correction R
    Phi: np.ndarray                  # (ndof, m)
    _out: dict = field(repr=False, default_factory=dict)

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, model: Model, modes: int | None = None, max_frequency: float | None = None,
              full: bool = False) -> "Engine":
        """Keep ``modes`` modes, or those below ``max_frequency`` [Hz], or all (``full``).

        Default: the modes below 20 kHz (at least one) — the gripper's useful modes are in
        the hundreds of Hz to kHz; the hinges' own modes start tens of kHz higher and enter
        through the static correction.
        """
        n = model.ndof
        if full:
            kept = np.arange(n)
        elif modes is not None:
            if isinstance(modes, bool) or not isinstance(modes, (int, np.integer)) or not (
                    1 <= modes <= n):
                raise InputError([f"modes: must be a whole number from 1 to {n}, got {modes!r}"])
            kept = np.arange(int(modes))
        else:
            fmax = 20e3 if max_frequency is None else float(max_frequency)
            if not fmax > 0:
                raise InputError([f"max_frequency: must be > 0 [Hz], got {max_frequency!r}"])
            kept = np.flatnonzero(model.frequencies <= fmax)
            if kept.size == 0:
                kept = np.arange(1)
        Phi = model.modes[:, kept]
        omega = 2.0 * math.pi * model.frequencies[kept]
        zeta = model.damping_ratios[kept]
        Bm = Phi.T @ model.input_matrix
        static = np.linalg.solve(model.K, model.input_matrix)
        # With every mode kept R is only the round-off of the modal sum (the modes span
        # nine decades of stiffness); keeping it makes the DC gain exact in that case too.
        R = static - Phi @ (Bm / (omega ** 2)[:, None])
        eng = cls(model, kept, omega, zeta, Bm, R, Phi)
        eng._build_outputs()
        return eng

    def _build_outputs(self):
        """One matrix maps the state z = [q; v; f] to every output the simulator reports."""
        model, m, na = self.model, self.kept.size, self.model.input_matrix.shape[1]
        Phi, R = self.Phi, self.residual

        def disp(rows):     # rows (k, ndof) -> (k, 2m + na) for u = Phi q + R f
            return np.hstack([rows @ Phi, np.zeros((rows.shape[0], m)), rows @ R])

        def rate(rows):     # u' = Phi v (the static part has no rate between steps)
            return np.hstack([np.zeros((rows.shape[0], m)), rows @ Phi, np.zeros((rows.shape[0], na))])

        blocks, index, physical = [], {}, []

        def add(key, mat, rows=None):
            """rows: the physical rows (k, ndof) of a displacement block (None: a rate)."""
            start = sum(b.shape[0] for b in blocks)
            blocks.append(mat)
            physical.append(np.zeros((mat.shape[0], model.ndof)) if rows is None else rows)
            index[key] = slice(start, start + mat.shape[0])

        for name, rows in model.outputs.items():
            add(("pos", name), disp(rows), rows)
            add(("vel", name), rate(rows))
        # each actuator's point along its direction: the work-conjugate of its force, b^T u
        # (b: a unit force's column; a stack's input column is b times its k d per volt)
        Bt = model.actuator_matrix.T
        add(("actuator", "pos"), disp(Bt), Bt)
        add(("actuator", "vel"), rate(Bt))
        for h in model.hinges:
            add(("defl", h.name), disp(h.deflection), h.deflection)
            add(("rate", h.name), rate(h.deflection))
            add(("load", h.name), disp(h.load), h.load)
            S = _support_points(h.model.stress_matrix) / h.model.material.yield_strength
            add(("stress", h.name), S @ disp(h.load), S @ h.load)
        Y = np.vstack(blocks)
        Y.setflags(write=False)
        self._out["Y"] = Y
        self._out["index"] = index
        self._out["physical"] = np.vstack(physical)
        S = np.vstack([Y[index[("stress", h.name)]] for h in model.hinges])
        S.setflags(write=False)
        self._out["stress_all"] = S
        # the bound of the stress inside a step (stress_bound): each mode's weight on the
        # stress rows, and the stress of the static state under a force
        m2 = 2 * m
        Sq = S[:, :m]
        self._out["stress_weight"] = np.abs(Sq).max(axis=0)
        self._out["stress_static"] = Sq @ (self.modal_input / (self.omega ** 2)[:, None]) + \
            S[:, m2:]
        for key in ("stress_weight", "stress_static"):
            self._out[key].setflags(write=False)
        ctrl, axis = model.spec.controlled_output
        self._out["controlled"] = index[("pos", ctrl)].start + axis
        self._out["dc"] = np.linalg.solve(model.K, model.input_matrix)

    # ------------------------------------------------------------------ discretisation
    def discretize(self, dt: float):
        """(A (2m, 2m), Bd (2m, nact)) of the exact ZOH step of length dt [s]:
        [q; v](t + dt) = A [q; v](t) + Bd f."""
        time_step(dt)
        E, G = oscillator_zoh(self.omega, self.zeta, dt)
        m = self.kept.size
        A = np.zeros((2 * m, 2 * m))
        i = np.arange(m)
        A[i, i], A[i, m + i] = E[0, 0], E[0, 1]
        A[m + i, i], A[m + i, m + i] = E[1, 0], E[1, 1]
        Bd = np.vstack([G[0][:, None] * self.modal_input, G[1][:, None] * self.modal_input])
        return A, Bd

    def stress_instants(self, dt: float) -> int:
        """How many instants of a step of dt [s] the stress is checked at:
        ``ceil(8 dt f_s)``, at least 1 (the end of the step), at most 64, where f_s is the
        highest integrated mode up to ``STRESS_MODES_UP_TO`` (20 kHz). Higher modes are the
        hinges' own (tens of kHz to MHz): their share of the stress is quasi-static (the
        reduced model takes them statically altogether), and resolving their periods
        would make every step of the full model 64 products dearer."""
        f = self.omega / (2.0 * math.pi)
        low = f[f <= STRESS_MODES_UP_TO]
        fs = float(low.max()) if low.size else float(f.min())
        return int(min(64, max(1, math.ceil(8.0 * dt * fs))))

    def instant_maps(self, dt: float, instants: int | None = None) -> list:
        """Transitions of the state z = [q; v; f] from the start of a step of dt [s] to its
        checked instants j dt / n, j = 1..n, n = ``instants`` or ``stress_instants(dt)``
        (the last one is the end of the step), with the force held."""
        n = self.stress_instants(dt) if instants is None else int(instants)
        key = ("instant_maps", dt, n)
        if key in self._out:
            return self._out[key]
        nz = self._out["Y"].shape[1]
        m2 = 2 * self.kept.size
        maps = []
        for j in range(1, n + 1):
            A, Bd = self.discretize(dt * j / n)
            T = np.zeros((nz, nz))
            T[:m2, :m2], T[:m2, m2:] = A, Bd
            T[m2:, m2:] = np.eye(nz - m2)
            maps.append(T)
        self._keep(key, maps)
        return maps

    def instant_rows(self, dt: float, instants: int | None = None) -> np.ndarray:
        """(n, nz): row j maps the state z at the start of a step of dt [s] to the
        controlled output at its instant (j + 1) dt / n, the force held (see instant_maps)."""
        n = self.stress_instants(dt) if instants is None else int(instants)
        key = ("instant_rows", dt, n)
        if key in self._out:
            return self._out[key]
        c = self.controlled_row
        rows = np.array([c @ T for T in self.instant_maps(dt, n)])
        self._keep(key, rows)
        return rows

    def stress_maps(self, dt: float, instants: int | None = None) -> list:
        """Matrices giving the stress rows at the checked instants of a step of dt [s].

        A step of the device may be longer than the period of the modes it integrates (1 ms
        against 1.1 ms at 1 kHz), and the stress peaks between samples. The peak is taken
        over n = ``instants`` or ``stress_instants(dt)`` equally spaced instants per step:
        matrix j (1..n) maps the state z = [q; v; f] at the start of the step to the stress
        rows at j dt / n; the last one is the end of the step.
        """
        n = self.stress_instants(dt) if instants is None else int(instants)
        key = ("stress_maps", dt, n)
        if key in self._out:
            return self._out[key]
        S = self._out["stress_all"]
        maps = [S @ T for T in self.instant_maps(dt, n)]
        self._keep(key, maps)
        return maps

    def _keep(self, key, value) -> None:
        if len(self._out) < 64:            # a handful of step lengths are worth keeping
            self._out[key] = value

    def stress_bound(self, Z: np.ndarray) -> np.ndarray:
        """An upper bound of the peak stress ratio at any time after each state (columns of
        Z, states z = [q; v; f]) while its force is held, steps of any length.

        With x = q - q_static, V = v^2 + w^2 x^2 never grows (dV/dt = -4 zeta w v^2), so
        |x(t)| <= sqrt(x^2 + (v / w)^2) for every mode and every t; the stress is the static
        state's plus each mode's x times its column of stress rows."""
        m = self.kept.size
        q, v, f = Z[:m], Z[m:2 * m], Z[2 * m:]
        w = self.omega[:, None]
        x = q - (self.modal_input @ f) / w ** 2
        r = np.sqrt(x * x + (v / w) ** 2)
        return np.abs(self.stress_static @ f).max(axis=0) + self.stress_weight @ r

    def extra_inputs(self, G: np.ndarray) -> tuple:
        """What generalised forces G (ndof, k) other than the actuators' (contact loads)
        add to this engine: (modal input phi^T G (m, k), output-matrix columns (rows, k) of
        their static correction K^-1 G - sum_kept phi phi^T G / w^2, and that correction
        itself (ndof, k)). With them every output and stress row of a state [q; v; f] plus
        loads g is ``output_matrix @ z + columns @ g``, the DC gain exact as for a force."""
        G = np.asarray(G, dtype=float)
        Bm = self.Phi.T @ G
        R = np.linalg.solve(self.model.K, G) - self.Phi @ (Bm / (self.omega ** 2)[:, None])
        return Bm, self._out["physical"] @ R, R

    @property
    def controlled_index(self) -> int:
        """The controlled output's row in the output matrix (point C's axis)."""
        return self._out["controlled"]

    @property
    def stress_matrix(self) -> np.ndarray:
        """Rows mapping the state z = [q; v; f] to stress ratios (stress / yield) at every
        hinge's candidate peak points; the peak stress ratio is max |rows @ z|."""
        return self._out["stress_all"]

    @property
    def stress_weight(self) -> np.ndarray:
        """(m,): each integrated mode's largest stress ratio per unit modal amplitude."""
        return self._out["stress_weight"]

    @property
    def stress_static(self) -> np.ndarray:
        """(rows, nact): the stress ratios of the static state under 1 N per actuator."""
        return self._out["stress_static"]

    @property
    def output_index(self):
        """Read-only: output key -> slice of the output matrix's rows (see output_rows)."""
        from types import MappingProxyType

        return MappingProxyType(self._out["index"])

    @property
    def controlled_row(self) -> np.ndarray:
        """The row of the output matrix that is the controlled output (point C's axis)."""
        return self._out["Y"][self._out["controlled"]]

    @property
    def output_matrix(self) -> np.ndarray:
        return self._out["Y"]

    def output_rows(self, *keys) -> np.ndarray:
        """Row indices of the output matrix for ``keys``, in order: ("pos" | "vel", output
        point), ("defl" | "rate" | "load", hinge), ("actuator", "pos" | "vel")."""
        ix = self._out["index"]
        return np.concatenate([np.arange(ix[k].start, ix[k].stop) for k in keys])

    @property
    def size(self) -> int:
        return int(self.kept.size)

    def static_outputs(self, force) -> np.ndarray:
        """Every output at rest under a constant force: what a step response settles on."""
        f = np.asarray(force, dtype=float)
        m = self.kept.size
        q = (self.modal_input @ f) / self.omega ** 2
        return self.output_matrix @ np.concatenate([q, np.zeros(m), f])

    def new(self) -> "Simulator":
        """A simulator of this engine at rest (see :mod:`.simulator`)."""
        from .simulator import Simulator

        return Simulator(self)


#: modes up to this frequency [Hz] are resolved when the stress is checked inside a step
STRESS_MODES_UP_TO = 20e3
