"""The mutable state of one simulated device (MuJoCo's data to the :class:`~.engine.Engine`'s
model): set the force, step or run, read the outputs [SI].

Stepping is exact for any step length (zero-order hold, :mod:`.zoh`); the peak stress ratio
is checked at the instants inside each step (:meth:`Engine.stress_maps`), and a small model
steps in Python floats with the instants evaluated only where the stress bound
(:meth:`Engine.stress_bound`) could pass the peak so far.
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..validate import time_step
from .scalar_step import held_force, scalar_stepper
from .zoh import oscillator_zoh, zoh_states

if TYPE_CHECKING:
    from .engine import Engine

__all__ = ["Simulator", "Outputs", "CommandStatus", "CommandError", "Trajectory",
           "SCALAR_MODES"]


_LISTED = (list, tuple, array.array)         # what the nodes' path hands over


class CommandError(InputError):
    """A force command that was refused (the previous command stays in force)."""


@dataclass
class CommandStatus:
    requested: np.ndarray            # (a list on the nodes' path)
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


#: models of up to this many integrated modes step in Python floats (Simulator.step)
SCALAR_MODES = 8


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
    inside: np.ndarray | None = None  # (N, n) with envelope=True: the controlled output at
    #                                   step k's checked instants j dt / n, j = 1..n


class Simulator:
    """Mutable state of one simulated device: reset, set the force, advance, read outputs."""

    __slots__ = ("engine", "z", "time", "command", "saturated", "refused", "peak_stress_ratio",
                 "yielded", "_dt", "_Ad", "_m", "_m2", "_limits", "_S", "_Ssub",
                 "_last_dt", "_scalar", "_held", "_scalar_model", "_limit_pairs", "_zview",
                 "_unsaturated")

    def __init__(self, engine: Engine):
        self.engine = engine
        self._m = engine.kept.size
        self._m2 = 2 * self._m
        self._limits = engine.model.force_limits
        self._limit_pairs = [tuple(x) for x in self._limits.tolist()]
        # the usual command's saturation, none: one read-only array shared by every status
        self._unsaturated = np.zeros(len(self._limit_pairs), dtype=bool)
        self._unsaturated.setflags(write=False)
        self._S = engine.stress_matrix
        self._dt = None
        self._last_dt = None
        self._scalar = self._held = self._scalar_model = self._zview = None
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

    def __getstate__(self) -> dict:
        """A copy (copy.deepcopy) holds every slot but the step's view of z, which the copy
        makes of its own z at its first step (a memoryview cannot be copied)."""
        return {k: getattr(self, k) for k in self.__slots__ if k != "_zview"}

    def __setstate__(self, state: dict) -> None:
        for k, v in state.items():
            setattr(self, k, v)
        self._zview = None

    # -- input ------------------------------------------------------------------------
    def set_force(self, force) -> CommandStatus:
        """Hold ``force`` [N] (one per actuator) from now on.

        NaN/inf or a wrong number of values raises :class:`CommandError` and keeps the last
        valid command; values beyond the actuator's limits are saturated and reported.
        """
        if type(force) in _LISTED:                     # the nodes' path, no array work
            status = self._set_listed(force)
            if status is not None:
                return status
        status = self.check_force(force)
        self.hold(status.applied, status.saturated)
        return CommandStatus(status.requested, status.applied.copy(), status.saturated.copy())

    def check_force(self, force) -> CommandStatus:
        """What :meth:`set_force` would hold, without holding it (a refusal counts)."""
        listed = self.checked_list(force)
        if listed is not None:
            return CommandStatus(*listed)
        names = self.engine.model.actuator_names
        try:
            f = np.asarray(force, dtype=float).reshape(-1)
        except OverflowError:                   # an int past a float's range
            self.refused += 1
            raise CommandError([f"force: must be finite, got a number past a float's "
                                f"range; keeping {self.command.tolist()} N"]) from None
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
        return CommandStatus(f, applied, applied != f)

    def hold(self, applied, saturated) -> None:
        """Hold forces already within the limits (a checked command, or what a driver made
        of it) [N], with the saturation the command had."""
        self.command = np.array(applied, dtype=float)
        self.saturated = (self._unsaturated if type(saturated) is list and True not in saturated
                          else np.array(saturated, dtype=bool))
        z, m2 = self.z, self._m2
        for i, a in enumerate(applied if type(applied) is list else self.command.tolist()):
            z[m2 + i] = a                   # (a list's: a slice set costs twice as much)

    def checked_list(self, force):
        """(requested, applied, saturated) lists of a list of finite numbers of the right
        length, the applied within the limits, and None for anything else (the general path
        then refuses it with its message): no array work, one pass."""
        if type(force) not in _LISTED or len(force) != len(self._limit_pairs):
            return None
        try:
            f = list(map(float, force))
        except (TypeError, ValueError, OverflowError):
            return None
        applied, saturated = [], []
        for x, (lo, hi) in zip(f, self._limit_pairs):
            if not math.isfinite(x):
                return None
            a = hi if x > hi else lo if x < lo else x
            applied.append(a)
            saturated.append(a != x)
        return f, applied, saturated

    def _set_listed(self, force) -> CommandStatus | None:
        """set_force of a list of finite numbers of the right length (:meth:`checked_list`);
        None for anything else."""
        listed = self.checked_list(force)
        if listed is None:
            return None
        f, applied, saturated = listed
        # new arrays each call, never changed in place: the status may share them; the
        # usual command, within the limits, is all False (a read-only array)
        self.saturated = (self._unsaturated if applied == f else
                          np.array(saturated, dtype=bool))
        self.command = np.array(applied)
        z, m2 = self.z, self._m2
        for i, a in enumerate(applied):     # (a slice set from a list costs more)
            z[m2 + i] = a
        return CommandStatus(f, self.command, self.saturated)

    # -- time -------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance by dt [s] with the force held (exact for any dt).

        The peak stress ratio is checked at the end of the step and, when the step is long
        against the fastest integrated mode, at instants inside it. A step length seen twice
        in a row gets its transition and its intra-step stress maps cached (one product
        each per step); a new length — a jittering real-time timer — is stepped mode by
        mode from the closed-form 2 x 2 transitions, exact too, and costs the same for a
        microsecond as for an hour. A model of up to ``SCALAR_MODES`` integrated modes takes
        the cached step in Python floats and evaluates the instants only where the stress
        bound could pass the peak so far (:mod:`.scalar_step`): the same peak, a quarter
        of the cost.
        """
        if dt == self._dt:
            if self._scalar is not None:
                peak = self._scalar(self)
            else:
                z = self.z
                # the stress at every checked instant of the step, its end included, from
                # the state at its start: one product, then the state update: another
                peak = float(np.abs(self._Ssub @ z).max())
                z[:self._m2] = self._Ad @ z
        elif dt == self._last_dt:
            self.prepare(dt)
            self.step(dt)
            return
        else:
            time_step(dt)
            self._last_dt = dt
            peak = self._step_new_length(dt)
        self.time += dt
        if peak > self.peak_stress_ratio:
            self._note_peak(peak)

    def prepare(self, dt: float) -> None:
        """Cache the transition and intra-step stress maps of a step of dt [s] (what a
        length seen twice in a row gets), so that a run of steps of dt starts at their
        cost: a device does this for its period before its first sample."""
        if not (isinstance(dt, float) and math.isfinite(dt) and dt > 0):
            raise InputError([f"dt: must be a finite time > 0 [s], got {dt!r}"])
        A, Bd = self.engine.discretize(dt)
        self._Ad = np.hstack([A, Bd])          # [q; v] <- [A | Bd] [q; v; f]: one product
        self._Ssub = np.vstack(self.engine.stress_maps(dt))
        self._dt = self._last_dt = dt
        self._scalar = None
        if self._m <= SCALAR_MODES:
            eng = self.engine
            E, G = oscillator_zoh(eng.omega, eng.zeta, dt)
            S = eng.stress_static
            self._scalar_model = (eng.modal_input.tolist(), (eng.omega ** 2).tolist(),
                                  float(np.abs(S[:, 0]).max()) if S.shape[1] == 1 else 0.0)
            bm, w2, per_newton = self._scalar_model
            self._scalar = scalar_stepper(
                E, G, 1.0 / eng.omega, eng.stress_weight, self._Ssub,
                ([b[0] for b in bm], w2, per_newton) if S.shape[1] == 1 else None)
            self._held = None

    def take(self, qv, dt: float, peak: float) -> None:
        """Continue from modal state ``qv`` = [q; v] reached over a step of dt [s] by a
        stepper of its own (the contact's, with loads this simulator does not hold), with
        that step's peak stress ratio."""
        self.z[:self._m2] = qv
        self.time += dt
        self._note_peak(peak)

    def note_stress(self, ratio: float) -> None:
        """A peak stress ratio reached by what this simulator does not hold itself (a
        driver's lag, added by superposition)."""
        self._note_peak(float(ratio))

    def _note_peak(self, peak: float) -> None:
        if peak > self.peak_stress_ratio:
            self.peak_stress_ratio = peak
            if peak > 1.0:
                self.yielded = True

    def _held_force(self, f: list) -> tuple:
        """What the scalar step (:mod:`.scalar_step`) needs of the held force f [N]."""
        if self._scalar.held is not None:
            return self._scalar.held(f)
        bm, w2, per_newton = self._scalar_model
        return held_force(f, self._scalar.gains, bm, w2, self.engine.stress_static,
                          per_newton)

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
        eng = self.engine
        na = self.command.size
        try:
            F = np.asarray(forces, dtype=float).reshape(-1, na)
        except OverflowError:                   # an int past a float's range
            raise CommandError(["forces: must be finite, got a number past a float's range; "
                                "nothing was simulated"]) from None
        except (TypeError, ValueError):
            raise CommandError([f"forces: need an array of N x {na} forces [N]"]) from None
        if not np.all(np.isfinite(F)):
            k = int(np.argmax(~np.all(np.isfinite(F), axis=1)))
            raise CommandError([f"forces[{k}]: must be finite, got {F[k].tolist()}; nothing "
                                f"was simulated"])
        if record not in ("controlled", "all"):
            raise InputError([f"record: must be 'controlled' or 'all', got {record!r}"])
        time_step(dt)
        applied = np.clip(F, self._limits[:, 0], self._limits[:, 1])
        sat = applied != F
        N, m = applied.shape[0], self._m
        u = applied @ eng.modal_input.T                       # (N, m) modal forces
        u = np.vstack([u, np.zeros((1, m))])
        Z = np.empty((2 * m + na, N + 1))
        Z[:m], Z[m:2 * m] = zoh_states(eng.omega, eng.zeta, dt, u, self.z[:m].copy(),
                                       self.z[m:2 * m].copy())
        # sample k >= 1 is the end of step k-1, with the force that was held over it (what
        # step() leaves behind); sample 0 is the state before the batch
        Z[2 * m:, 0] = self.command
        Z[2 * m:, 1:] = applied.T
        stress = self._stress_at_samples(Z, peak_only)
        Zs = Z[:, :N].copy()                   # the start of each step ...
        Zs[2 * m:] = applied.T                 # ... with the force held over it
        self._stress_inside(stress[1:], Zs, dt, instants, peak_only)
        Y = eng.output_matrix if record == "all" else eng.controlled_row[None, :]
        out = Y @ Z
        low = high = inside = None
        if envelope:
            inside = (eng.instant_rows(dt, instants) @ Zs).T
            inside[:, -1] = eng.controlled_row @ Z[:, 1:]    # the end: the sample itself
            low, high = inside.min(axis=1), inside.max(axis=1)
        # the simulator continues from the last sample, with the last force held
        self.z[:] = Z[:, N]
        if N:
            self.command = applied[-1].copy()
            self.saturated = sat[-1].copy()
        t0 = self.time
        self.time = t0 + N * dt
        self._note_peak(float(stress.max()))
        return Trajectory(t0 + dt * np.arange(N + 1), applied, out, stress, sat, low, high,
                          inside)

    def _stress_at_samples(self, Z, peak_only: bool) -> np.ndarray:
        """The peak stress ratio at each sample (columns of Z); ``peak_only``: exact where
        the bound (Engine.stress_bound) passes the peak found on every 64th sample and
        before, the bound's static part elsewhere (below that peak either way)."""
        if not peak_only:
            return np.abs(self._S @ Z).max(axis=0)
        bound = self.engine.stress_bound(Z)
        level = max(self.peak_stress_ratio, float(np.abs(self._S @ Z[:, ::64]).max()))
        cols = np.flatnonzero(bound > level)
        stress = np.minimum(bound, level)
        if cols.size:
            stress[cols] = np.abs(self._S @ Z[:, cols]).max(axis=0)
        return stress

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

    def outputs(self, y: np.ndarray | None = None) -> Outputs:
        """Every output now; ``y``: the output matrix's rows already evaluated (with the
        contact loads' static part, :mod:`flexgripper.contact`)."""
        eng = self.engine
        if y is None:
            y = eng.output_matrix @ self.z
        ix = eng.output_index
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
