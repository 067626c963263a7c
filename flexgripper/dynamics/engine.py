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

:class:`Engine` is immutable and shared (MuJoCo's model); :class:`Simulator` is the mutable
state (MuJoCo's data): many simulators of one engine cost a few arrays each.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..mechanism.assembly import Model
from .zoh import oscillator_zoh

__all__ = ["Engine", "Simulator", "Outputs", "CommandStatus", "CommandError", "Trajectory"]


class CommandError(InputError):
    """A force command that was refused (the previous command stays in force)."""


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

        blocks, index = [], {}

        def add(key, mat):
            start = sum(b.shape[0] for b in blocks)
            blocks.append(mat)
            index[key] = slice(start, start + mat.shape[0])

        for name, rows in model.outputs.items():
            add(("pos", name), disp(rows))
            add(("vel", name), rate(rows))
        # each actuator's point along its direction: the work-conjugate of its force, B_u^T u
        add(("actuator", "pos"), disp(model.input_matrix.T))
        add(("actuator", "vel"), rate(model.input_matrix.T))
        for h in model.hinges:
            add(("defl", h.name), disp(h.deflection))
            add(("rate", h.name), rate(h.deflection))
            add(("load", h.name), disp(h.load))
            S = _support_points(h.model.stress_matrix) / h.model.material.yield_strength
            add(("stress", h.name), S @ disp(h.load))
        Y = np.vstack(blocks)
        Y.setflags(write=False)
        self._out["Y"] = Y
        self._out["index"] = index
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
        ctrl, axis = model.spec.controlled_output
        self._out["controlled"] = index[("pos", ctrl)].start + axis
        self._out["dc"] = np.linalg.solve(model.K, model.input_matrix)

    # ------------------------------------------------------------------ discretisation
    def discretize(self, dt: float):
        """(A (2m, 2m), Bd (2m, nact)) of the exact ZOH step of length dt [s]:
        [q; v](t + dt) = A [q; v](t) + Bd f."""
        if not (isinstance(dt, (float, int, np.floating)) and math.isfinite(dt) and dt > 0):
            raise InputError([f"dt: must be a finite time step > 0 [s], got {dt!r}"])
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
        return np.abs(self._out["stress_static"] @ f).max(axis=0) + \
            self._out["stress_weight"] @ r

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
        return Simulator(self)


@dataclass
class CommandStatus:
    requested: np.ndarray
    applied: np.ndarray
    saturated: np.ndarray            # per actuator


@dataclass(frozen=True)
class Outputs:
    """What the device reports at one instant (SI; displacements from the rest pose)."""

    time: float
    force: np.ndarray
    points: dict                     # name -> (ux, uy, theta)
    velocities: dict                 # name -> (vx, vy, omega)
    hinge_deflection: dict           # name -> (ux, uy, theta), hinge frame
    hinge_rate: dict
    hinge_load: dict                 # name -> (Fx, Fy, Mz), hinge frame
    stress_ratio: dict               # name -> peak stress / yield strength
    saturated: np.ndarray
    yielded: bool                    # a hinge is (or was, since the last reset) past yield
    actuator_position: np.ndarray    # per actuator: its point's displacement along its
    actuator_rate: np.ndarray        # direction [m], and its rate [m/s]

    @property
    def max_stress_ratio(self) -> float:
        return max(self.stress_ratio.values()) if self.stress_ratio else 0.0


#: modes up to this frequency [Hz] are resolved when the stress is checked inside a step
STRESS_MODES_UP_TO = 20e3


@dataclass(frozen=True)
class Trajectory:
    """A batch of steps: samples at t_0 .. t_N (N steps of dt) [SI].

    Sample k >= 1 is the end of step k-1 seen with the force held over that step; sample 0
    is the state before the batch. force (N, nact): the force applied over each step (after
    saturation); stress[k] (k >= 1) is the peak over step k-1, instants inside it included;
    outputs
    (k, N+1): rows of the engine's output matrix (all, or the controlled output only);
    stress (N+1,): the peak stress ratio over all hinges at each sample.
    """

    time: np.ndarray
    force: np.ndarray
    outputs: np.ndarray
    stress: np.ndarray
    saturated: np.ndarray      # (N, nact)
    low: np.ndarray | None = None    # (N,) with envelope=True: the controlled output's
    high: np.ndarray | None = None   # min and max over step k's checked instants (its end too)


class Simulator:
    """Mutable state of one simulated device: reset, set the force, advance, read outputs."""

    __slots__ = ("engine", "z", "time", "command", "saturated", "refused", "peak_stress_ratio",
                 "yielded", "_dt", "_Ad", "_m", "_m2", "_limits", "_S", "_Ssub",
                 "_last_dt")

    def __init__(self, engine: Engine):
        self.engine = engine
        self._m = engine.kept.size
        self._m2 = 2 * self._m
        self._limits = engine.model.force_limits
        self._S = engine._out["stress_all"]
        self._dt = None
        self._last_dt = None
        self.reset()

    def reset(self) -> None:
        """Back to the undeformed state at rest, time 0, no force."""
        na = self.engine.modal_input.shape[1]
        self.z = np.zeros(2 * self._m + na)
        self.time = 0.0
        self.command = np.zeros(na)
        self.saturated = np.zeros(na, dtype=bool)
        self.refused = 0
        self.peak_stress_ratio = 0.0
        self.yielded = False

    # -- input ------------------------------------------------------------------------
    def set_force(self, force) -> CommandStatus:
        """Hold ``force`` [N] (one per actuator) from now on.

        NaN/inf or a wrong number of values raises :class:`CommandError` and keeps the last
        valid command; values beyond the actuator's limits are saturated and reported.
        """
        names = self.engine.model.actuator_names
        try:
            f = np.asarray(force, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            self.refused += 1
            raise CommandError([f"force: not numbers: {force!r}"]) from None
        if f.size != len(names):
            self.refused += 1
            raise CommandError([f"force: need {len(names)} value(s) ({', '.join(names)}), got "
                                f"{f.size}; keeping {self.command.tolist()} N"])
        if not np.all(np.isfinite(f)):
            self.refused += 1
            raise CommandError([f"force: must be finite, got {f.tolist()}; keeping "
                                f"{self.command.tolist()} N"])
        applied = np.clip(f, self._limits[:, 0], self._limits[:, 1])
        self.saturated = applied != f
        self.command = applied
        self.z[2 * self._m:] = applied
        return CommandStatus(f, applied.copy(), self.saturated.copy())

    # -- time -------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance by dt [s] with the force held (exact for any dt).

        The peak stress ratio is checked at the end of the step and, when the step is long
        against the fastest integrated mode, at instants inside it. A step length seen twice
        in a row gets its transition and its intra-step stress maps cached (one product
        each per step); a new length — a jittering real-time timer — is stepped mode by
        mode from the closed-form 2 x 2 transitions, exact too, and costs the same for a
        microsecond as for an hour.
        """
        if dt == self._dt:
            z = self.z
            # the stress at every checked instant of the step, its end included, from the
            # state at its start: one product, then the state update: another
            peak = float(np.abs(self._Ssub @ z).max())
            z[:self._m2] = self._Ad @ z
        elif dt == self._last_dt:
            A, Bd = self.engine.discretize(dt)
            self._Ad = np.hstack([A, Bd])      # [q; v] <- [A | Bd] [q; v; f]: one product
            self._Ssub = np.vstack(self.engine.stress_maps(dt))
            self._dt = dt
            self.step(dt)
            return
        else:
            if not (isinstance(dt, (float, int, np.floating)) and math.isfinite(dt) and dt > 0):
                raise InputError([f"dt: must be a finite time step > 0 [s], got {dt!r}"])
            self._last_dt = dt
            peak = self._step_new_length(dt)
        self.time += dt
        if peak > self.peak_stress_ratio:
            self.peak_stress_ratio = peak
            if peak > 1.0:
                self.yielded = True

    def _step_new_length(self, dt: float) -> float:
        """One exact step of a length not seen just before, mode by mode, with no matrix
        built: each kept mode's 2 x 2 transition is evaluated at ``n`` instants of the step
        (n as for the stress maps), the last of which is the end of the step; returns the
        peak stress ratio over those instants."""
        eng, m, z = self.engine, self._m, self.z
        n = eng.stress_instants(dt)
        E, G = oscillator_zoh(eng.omega, eng.zeta, dt * np.arange(1, n + 1) / n)
        q, v, f = z[:m], z[m:self._m2], z[self._m2:]
        u = eng.modal_input @ f
        Z = np.empty((n, z.size))
        Z[:, :m] = E[0, 0] * q + E[0, 1] * v + G[0] * u
        Z[:, m:self._m2] = E[1, 0] * q + E[1, 1] * v + G[1] * u
        Z[:, self._m2:] = f
        z[:self._m2] = Z[-1, :self._m2]
        return float(np.abs(self._S @ Z.T).max())

    def advance(self, duration: float, dt: float, progress=None) -> None:
        """Advance by ``duration`` in steps of ``dt`` (the last step shortened to fit)."""
        if not (math.isfinite(duration) and duration >= 0):
            raise InputError([f"duration: must be a finite time >= 0 [s], got {duration!r}"])
        end = self.time + duration
        n = 0
        while end - self.time > 1e-12 * max(1.0, end):
            self.step(min(dt, end - self.time))
            n += 1
            if progress is not None and n % 1000 == 0:
                progress(duration - (end - self.time), duration)

    def run(self, forces, dt: float, record: str = "controlled", envelope: bool = False,
            instants: int | None = None, peak_only: bool = False) -> Trajectory:
        """N steps of dt with the force forces[k] held over step k, in one vectorised pass.

        Exactly what N calls of ``set_force``/``step`` give, but each mode's recursion runs
        as a second-order IIR filter in C (scipy.signal.lfilter), which makes long offline
        runs (identification experiments, re-simulation of recordings) orders of magnitude
        faster than real time. A non-finite force anywhere refuses the whole batch before
        anything changes. ``record``: "controlled", "all" (every row of the output matrix).
        ``envelope``: also the controlled output's extremes over the instants the stress is
        checked at inside each step (the motion between the samples of a long step).
        ``instants``: check that many instants per step (default ``stress_instants(dt)``).
        ``peak_only``: only the batch's peak stress must be right; the instants of a step
        are then evaluated only when :meth:`Engine.stress_bound` says that it could exceed
        the peak at the samples (``stress[k]`` of the others is the sample's own).
        """
        from scipy.signal import lfilter

        eng = self.engine
        na = self.command.size
        try:
            F = np.asarray(forces, dtype=float).reshape(-1, na)
        except (TypeError, ValueError):
            raise CommandError([f"forces: need an array of N x {na} forces [N]"]) from None
        if not np.all(np.isfinite(F)):
            k = int(np.argmax(~np.all(np.isfinite(F), axis=1)))
            raise CommandError([f"forces[{k}]: must be finite, got {F[k].tolist()}; nothing "
                                f"was simulated"])
        if record not in ("controlled", "all"):
            raise InputError([f"record: must be 'controlled' or 'all', got {record!r}"])
        if not (math.isfinite(dt) and dt > 0):
            raise InputError([f"dt: must be a finite time step > 0 [s], got {dt!r}"])
        applied = np.clip(F, self._limits[:, 0], self._limits[:, 1])
        sat = applied != F
        N, m = applied.shape[0], self._m
        E, G = oscillator_zoh(eng.omega, eng.zeta, dt)
        u = applied @ eng.modal_input.T                       # (N, m) modal forces
        u = np.vstack([u, np.zeros((1, m))])
        impulse = np.zeros(N + 1)
        impulse[0] = 1.0
        Z = np.empty((2 * m + na, N + 1))
        q0, v0 = self.z[:m].copy(), self.z[m:2 * m].copy()
        for i in range(m):
            e00, e01, e10, e11 = E[0, 0, i], E[0, 1, i], E[1, 0, i], E[1, 1, i]
            g0, g1 = G[0, i], G[1, i]
            a = [1.0, -(e00 + e11), e00 * e11 - e01 * e10]
            # forced response from rest, and free response from the current state
            Z[i] = (lfilter([0.0, g0, e01 * g1 - e11 * g0], a, u[:, i])
                    + lfilter([q0[i], e01 * v0[i] - e11 * q0[i]], a, impulse))
            Z[m + i] = (lfilter([0.0, g1, e10 * g0 - e00 * g1], a, u[:, i])
                        + lfilter([v0[i], e10 * q0[i] - e00 * v0[i]], a, impulse))
        # sample k >= 1 is the end of step k-1, with the force that was held over it (what
        # step() leaves behind); sample 0 is the state before the batch
        Z[2 * m:, 0] = self.command
        Z[2 * m:, 1:] = applied.T
        stress = np.abs(self._S @ Z).max(axis=0)
        Zs = Z[:, :N].copy()                   # the start of each step ...
        Zs[2 * m:] = applied.T                 # ... with the force held over it
        self._stress_inside(stress[1:], Zs, dt, instants, peak_only)
        Y = eng.output_matrix if record == "all" else eng.controlled_row[None, :]
        out = Y @ Z
        low = high = None
        if envelope:
            c = eng.controlled_row
            end = c @ Z[:, 1:]                  # each step's end, then its inside
            low, high = end, end.copy()
            for T in eng.instant_maps(dt, instants)[:-1]:
                yj = (c @ T) @ Zs
                np.minimum(low, yj, out=low)
                np.maximum(high, yj, out=high)
        # the simulator continues from the last sample, with the last force held
        self.z[:] = Z[:, N]
        if N:
            self.command = applied[-1].copy()
            self.saturated = sat[-1].copy()
        t0 = self.time
        self.time = t0 + N * dt
        peak = float(stress.max())
        if peak > self.peak_stress_ratio:
            self.peak_stress_ratio = peak
            if peak > 1.0:
                self.yielded = True
        return Trajectory(t0 + dt * np.arange(N + 1), applied, out, stress, sat, low, high)

    def _stress_inside(self, stress, Zs, dt, instants, peak_only) -> None:
        """Raise each step's stress (in place) to its peak over the instants inside it
        (see Engine.stress_maps), for every step or, ``peak_only``, for those whose bound
        passes the peak found so far."""
        maps = self.engine.stress_maps(dt, instants)[:-1]
        if not maps or not stress.size:
            return
        if peak_only:
            level = max(self.peak_stress_ratio, float(stress.max()))
            cols = np.flatnonzero(self.engine.stress_bound(Zs) > level)
            if not cols.size:
                return
            Zs = Zs[:, cols]
        else:
            cols = slice(None)
        for M in maps:
            stress[cols] = np.maximum(stress[cols], np.abs(M @ Zs).max(axis=0))

    # -- output -----------------------------------------------------------------------
    def controlled(self) -> float:
        """The controlled output now (point C along its axis) [m or rad]."""
        return float(self.engine.controlled_row @ self.z)

    def outputs(self) -> Outputs:
        eng = self.engine
        y = eng.output_matrix @ self.z
        ix = eng._out["index"]
        model = eng.model
        pts = {n: y[ix[("pos", n)]] for n in model.outputs}
        vel = {n: y[ix[("vel", n)]] for n in model.outputs}
        defl = {h.name: y[ix[("defl", h.name)]] for h in model.hinges}
        rate = {h.name: y[ix[("rate", h.name)]] for h in model.hinges}
        load = {h.name: y[ix[("load", h.name)]] for h in model.hinges}
        stress = {h.name: float(np.abs(y[ix[("stress", h.name)]]).max()) for h in model.hinges}
        return Outputs(self.time, self.command.copy(), pts, vel, defl, rate, load, stress,
                       self.saturated.copy(), self.yielded, y[ix[("actuator", "pos")]],
                       y[ix[("actuator", "vel")]])

    def state(self) -> np.ndarray:
        """Physical displacements and velocities u, u' (ndof each) from the modal state."""
        eng = self.engine
        q, v, f = self.z[:self._m], self.z[self._m:2 * self._m], self.z[2 * self._m:]
        return np.concatenate([eng.Phi @ q + eng.residual @ f, eng.Phi @ v])
