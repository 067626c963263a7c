"""Force signals for identification experiments, and levels that keep the device elastic.

Every signal is sampled at t_k = k dt, k = 0 .. N-1 with N = round(duration / dt), and is
``offset + amplitude * shape(t_k)`` [N]: sample k is the force held over [t_k, t_k + dt)
(zero-order hold), which is what :meth:`flexgripper.dynamics.Simulator.run` applies. The
device is at rest under zero force before t_0, so a nonzero first sample is itself a step.

- :func:`step`: shape 0 before ``t_step``, 1 from then on;
- :func:`chirp`: shape sin(phase), a logarithmic or linear sweep from f0 to f1 (scipy's
  ``chirp``), phase 0 at t = 0;
- :func:`prbs`: shape +-1, a maximum-length binary sequence (scipy's ``max_len_seq``) that
  changes only every ``clock_period`` (a whole number of samples); its spectrum is flat
  to about 0.44 / clock_period.

:func:`safe_levels` chooses offset and amplitude from the model (the rule is in its
docstring): every force inside the actuator's limits and within ``fraction`` of the yield
force, and, given the signal's shape, the peak stress of the simulated response within
``fraction`` of the yield strength too -- a sweep through a mode with damping ratio 0.01
moves the jaw up to 1/(2 zeta) = 50 times more than the same force held still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, Problems
from ..validate import number

__all__ = ["sample_times", "step", "chirp", "prbs", "Levels", "safe_levels", "peak_stress"]

_PER_PERIOD = 32      # substeps per period of the fastest excited mode, for peak stresses


def _grid(p: Problems, duration, dt) -> int | None:
    d = number(p, "duration", duration, positive=True)
    h = number(p, "dt", dt, positive=True)
    if d is None or h is None:
        return None
    n = int(round(d / h))
    if n < 2:
        p.add("duration", f"{d:g} s holds fewer than 2 samples of dt = {h:g} s")
        return None
    if n > 50_000_000:
        p.add("dt", f"{n} samples is too many for a duration of {d:g} s; use a larger dt")
        return None
    return n


def sample_times(duration: float, dt: float) -> np.ndarray:
    """t_k = k dt for k = 0 .. round(duration / dt) - 1 [s]."""
    p = Problems()
    n = _grid(p, duration, dt)
    p.raise_if_any()
    return float(dt) * np.arange(n)


def _levels(p: Problems, offset, amplitude):
    return (number(p, "offset", offset), number(p, "amplitude", amplitude))


def step(duration: float, dt: float, *, amplitude: float, offset: float = 0.0,
         t_step: float = 0.0) -> np.ndarray:
    """Force [N]: ``offset`` before ``t_step`` [s], ``offset + amplitude`` from the first
    sample at or after it (t_step = 0: from the first sample, a step from rest)."""
    p = Problems()
    n = _grid(p, duration, dt)
    c, a = _levels(p, offset, amplitude)
    ts = number(p, "t_step", t_step, nonneg=True)
    if n is not None and ts is not None and ts >= n * float(dt):
        p.add("t_step", f"{ts:g} s is not inside the record (duration {n * float(dt):g} s)")
    p.raise_if_any()
    t = float(dt) * np.arange(n)
    return c + a * (t >= ts - 1e-9 * float(dt)).astype(float)


def chirp(duration: float, dt: float, *, f0: float, f1: float, amplitude: float,
          offset: float = 0.0, method: str = "log") -> np.ndarray:
    """Force [N]: ``offset + amplitude sin(phi(t))``, the frequency sweeping from f0 [Hz] at
    t = 0 to f1 [Hz] at the last sample, ``method`` "log" (equal time per octave: scipy's
    logarithmic chirp) or "linear". f1 must not exceed the Nyquist frequency 1/(2 dt): a
    sampled sine above it is the alias of a slower one."""
    p = Problems()
    n = _grid(p, duration, dt)
    c, a = _levels(p, offset, amplitude)
    lo = number(p, "f0", f0, positive=True)
    hi = number(p, "f1", f1, positive=True)
    if method not in ("log", "linear"):
        p.add("method", f"must be 'log' or 'linear', got {method!r}")
    if lo is not None and hi is not None and n is not None:
        nyq = 0.5 / float(dt)
        if hi > nyq * (1 + 1e-12):
            p.add("f1", f"{hi:g} Hz is above the Nyquist frequency {nyq:g} Hz of dt = "
                        f"{float(dt):g} s")
        if lo >= hi:
            p.add("f0", f"must be below f1 ({hi:g} Hz), got {lo:g} Hz")
    p.raise_if_any()
    from scipy.signal import chirp as _chirp

    t = float(dt) * np.arange(n)
    shape = _chirp(t, lo, t[-1], hi, method="logarithmic" if method == "log" else "linear",
                   phi=-90.0)
    return c + a * shape


def prbs(duration: float, dt: float, *, amplitude: float, offset: float = 0.0,
         clock_period: float | None = None, nbits: int | None = None,
         seed: int = 1) -> np.ndarray:
    """Force [N]: ``offset +- amplitude``, a maximum-length sequence of ``nbits`` bits
    (period 2**nbits - 1 clock periods; default: the shortest whose period covers the
    record, at least 5 bits) held for ``clock_period`` [s] (a whole number of samples;
    default dt). ``seed`` picks the register's initial state (a different seed is the same
    sequence shifted by a pseudo-random number of clocks: a fresh record for validation)."""
    p = Problems()
    n = _grid(p, duration, dt)
    c, a = _levels(p, offset, amplitude)
    h = float(dt) if isinstance(dt, (int, float, np.floating)) else None
    per = 1
    if clock_period is not None and h is not None:
        cp = number(p, "clock_period", clock_period, positive=True)
        if cp is not None:
            per = int(round(cp / h))
            if per < 1 or abs(per * h - cp) > 1e-6 * cp:
                p.add("clock_period", f"must be a whole number of samples of dt = {h:g} s, "
                                      f"got {cp:g} s")
                per = 1
    if nbits is not None and (isinstance(nbits, bool) or not isinstance(nbits, (int, np.integer))
                              or not 2 <= nbits <= 32):
        p.add("nbits", f"must be a whole number from 2 to 32, got {nbits!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        p.add("seed", f"must be a whole number >= 0, got {seed!r}")
    p.raise_if_any()
    from scipy.signal import max_len_seq

    clocks = -(-n // per)
    bits = int(nbits) if nbits is not None else max(5, min(32, int(math.ceil(
        math.log2(clocks + 1)))))
    period = 2 ** bits - 1
    # the initial register state, a nonzero one drawn from the seed (every state is on the
    # sequence's cycle, so a state is a shift; drawn, neighbouring seeds are far apart)
    k = int(np.random.default_rng(int(seed)).integers(1, period + 1))
    state = np.array([(k >> i) & 1 for i in range(bits)], dtype=np.int8)
    seq = max_len_seq(bits, state=state, length=min(clocks, period))[0].astype(float)
    if clocks > period:
        seq = np.resize(seq, clocks)
    shape = np.repeat(2.0 * seq - 1.0, per)[:n]
    return c + a * shape


@dataclass(frozen=True)
class Levels:
    """Offset and amplitude [N] for ``offset + amplitude * shape``, and why.

    ``force_range`` [N]: the smallest and largest force of the signal; ``stress_ratio``:
    the predicted peak stress / yield strength over all hinges (the simulated response to
    the actual signal when a shape was given, else the static value at the largest force);
    ``rule``: the constraint that set the amplitude.
    """

    offset: float
    amplitude: float
    force_range: tuple
    stress_ratio: float
    yield_force: float
    window: tuple              # the force window allowed: actuator limits and yield fraction
    rule: str


def safe_levels(model, shape=None, dt: float | None = None, *, fraction: float = 0.5,
                actuator: int = 0, engine=None) -> Levels:
    """Offset and amplitude [N] for an experiment ``offset + amplitude * shape`` on ``model``.

    The rule, for actuator ``actuator`` with force limits [fmin, fmax] and static yield force
    F_y (the force that first brings a hinge to its yield strength, ``yield_forces``):

    1. every force stays in the window [lo, hi] = [max(fmin, -r F_y), min(fmax, r F_y)],
       r = ``fraction`` (default 0.5: peak force at most half the yield force);
    2. for an amplitude a the offset is the value nearest to zero that keeps
       offset + a * shape (and the offset itself) inside the window: the least static
       preload (a push-only piezo, [0, 0.5] N, gets a signal that just touches 0 N);
    3. with ``shape`` (the unit signal, e.g. ``prbs(..., amplitude=1.0)``) and ``dt`` [s],
       the experiment is simulated from rest (exact ZOH, the model's engine, other
       actuators at 0 N; between the samples too, :func:`peak_stress`) and its peak stress
       ratio over every hinge must be <= r as well.
       This is what limits a sweep through a lightly damped resonance.

    The amplitude is the largest that satisfies all three (3 aims 0.5 % below r: what the
    substeps of :func:`peak_stress` may miss of a peak). The peak stress is proportional
    to the amplitude while the offset is too (a signal from 0 N, or centred on it), so the
    search scales the amplitude by r / (simulated peak) and checks by simulation; otherwise
    it bisects. Without ``shape`` only 1 and 2 apply (static stress).
    """
    r, s = _check_levels_request(model, shape, dt, fraction, actuator)
    fy, lo, hi = _force_window(model, actuator, r)
    win = _Window.of(lo, hi, s)
    window = f"force window [{lo:g}, {hi:g}] N (actuator limits, {r:g} x yield force {fy:.4g} N)"
    if s is None:
        c = win.offset(win.a_max)
        ratio = max(abs(c + win.a_max * win.smin), abs(c + win.a_max * win.smax)) / fy
        return win.levels(win.a_max, float(ratio), fy, window)
    peak = _peak_of_amplitude(model, engine, win, s, actuator, float(dt))
    # the substeps see a peak to within 1 - cos(pi / 32) = 0.5 %: aim that much lower
    target = r * math.cos(math.pi / _PER_PERIOD) * (1.0 - 1e-9)
    rho = peak(win.a_max)
    if rho <= target:
        return win.levels(win.a_max, rho, fy, window)
    a, rho = _largest_within(peak, win.a_max, target, rho)
    return win.levels(a, rho, fy, f"peak stress of the simulated response <= {r:g} x yield "
                                  "strength")


def check_actuator(p: Problems, model, actuator) -> None:
    """Check that ``actuator`` indexes one of ``model``'s actuators."""
    nact = len(model.actuator_names)
    if isinstance(actuator, bool) or not isinstance(actuator, (int, np.integer)) or not (
            0 <= actuator < nact):
        p.add("actuator", f"must be an actuator index from 0 to {nact - 1}, got {actuator!r}")


def _check_levels_request(model, shape, dt, fraction, actuator):
    """(the yield fraction r, the unit signal as a flat array or None) of a request to
    :func:`safe_levels`; every problem with it raised together."""
    p = Problems()
    r = number(p, "fraction", fraction, positive=True)
    if r is not None and r > 1:
        p.add("fraction", f"must be <= 1 (a share of the yield), got {fraction!r}")
    check_actuator(p, model, actuator)
    s = None
    if shape is not None:
        try:
            s = np.asarray(shape, dtype=float).reshape(-1)
        except (TypeError, ValueError, OverflowError):
            s = np.empty(0)
        if s.size < 1 or not np.all(np.isfinite(s)):
            p.add("shape", "must be a non-empty array of finite numbers")
            s = None
        elif dt is None:
            p.add("dt", "is needed with shape (the sampling period of the shape) [s]")
        else:
            number(p, "dt", dt, positive=True)
    p.raise_if_any()
    return r, s


def _force_window(model, actuator: int, r: float):
    """(static yield force F_y [N], lo, hi): the forces [lo, hi] = [max(fmin, -r F_y),
    min(fmax, r F_y)] the actuator may apply within r of the yield force."""
    from ..mechanism import yield_forces

    fy = float(yield_forces(model)[actuator][0])
    fmin, fmax = (float(v) for v in model.force_limits[actuator])
    lo, hi = max(fmin, -r * fy), min(fmax, r * fy)
    if not hi > lo:
        raise InputError([f"actuator {model.actuator_names[actuator]!r}: its force limits "
                          f"[{fmin:g}, {fmax:g}] N leave no room within {r:g} of the yield "
                          f"force {fy:g} N"])
    return fy, lo, hi


@dataclass(frozen=True)
class _Window:
    """The force window [lo, hi] [N] and the range [smin, smax] of the unit signal (0
    included: the offset alone, a step's level before it, is a level of the signal too)."""

    lo: float
    hi: float
    smin: float
    smax: float

    @classmethod
    def of(cls, lo: float, hi: float, s) -> "_Window":
        """The window for unit signal s (None: any shape within [-1, 1])."""
        smin, smax = (min(float(s.min()), 0.0), max(float(s.max()), 0.0)) if s is not None \
            else (-1.0, 1.0)
        if smax - smin <= 0:
            raise InputError(["shape: is zero everywhere; nothing to scale"])
        return cls(lo, hi, smin, smax)

    @property
    def a_max(self) -> float:
        """The largest amplitude [N] whose signal fits the window."""
        return (self.hi - self.lo) / (self.smax - self.smin)

    def offset(self, a: float) -> float:
        """The offset [N] nearest to zero that keeps offset + a * shape inside the window."""
        return float(min(max(0.0, self.lo - a * self.smin), self.hi - a * self.smax))

    def levels(self, a: float, ratio: float, fy: float, rule: str) -> Levels:
        """The :class:`Levels` of amplitude a [N] with peak stress ratio ``ratio``."""
        c = self.offset(a)
        return Levels(c, a, (c + a * self.smin, c + a * self.smax), ratio, fy,
                      (self.lo, self.hi), rule)


def _peak_of_amplitude(model, engine, win: _Window, s, actuator: int, dt: float):
    """The function a -> peak stress ratio (:func:`peak_stress`) of the experiment
    offset(a) + a * s on actuator ``actuator`` (the others at 0 N), from rest."""
    from ..dynamics import Engine

    eng = engine if engine is not None else Engine.build(model)
    forces = np.zeros((s.size, len(model.actuator_names)))

    def peak(a):
        forces[:, actuator] = win.offset(a) + a * s
        return peak_stress(eng, forces, dt)

    return peak


def _largest_within(peak, a_max: float, target: float, rho: float):
    """(a, peak(a)): the largest amplitude in [0, a_max] with peak(a) <= target, given
    rho = peak(a_max) > target. Scales by target / peak, exact in one step when the peak is
    proportional to the amplitude (then stops within 1e-6 of the target); otherwise, after
    six such steps, bisects to 1e-9 a_max."""
    a, good, bad = a_max, 0.0, a_max
    for _ in range(6):
        a = min(a * target / rho, bad) * (1.0 - 1e-9)
        rho = peak(a)
        if rho <= target:
            good = a
            if rho >= target * (1.0 - 1e-6):
                break
        else:
            bad = a
    else:
        while bad - good > 1e-9 * a_max:
            mid = 0.5 * (good + bad)
            good, bad = (mid, bad) if peak(mid) <= target else (good, mid)
    return good, (peak(good) if good > 0 else 0.0)


#: substeps simulated at once by peak_stress (a substep of Simulator.run holds about 160
#: values of the reduced model: near 80 MB a pass), fewer for a large state
_SUBSTEPS_PER_PASS, _VALUES_PER_PASS = 1 << 16, 4_000_000
#: substeps peak_stress refuses to go beyond (about a minute)
_MAX_SUBSTEPS = 200_000_000


def peak_stress(engine, forces, dt: float) -> float:
    """Peak stress / yield strength over every hinge of the response from rest to
    ``forces`` (N, nact) [N], each held for ``dt`` [s] -- between the samples too.

    A mode faster than the sampling (the gripper's 903 Hz at 1 kHz) peaks between samples,
    where a sampled trajectory does not look; the held force is piecewise constant, so
    simulating it in substeps is exact. Substeps: at least 32 per period of the fastest
    integrated mode whose static share of the stress is above 1e-3 of the largest mode's.
    A full model's MHz modes (hinge axial modes, stiff body faces) carry 1e-5 of it: they
    are still simulated, only not resolved between substeps, where they would ask for
    hundreds of millions of substeps (a memory bomb).
    """
    drive = np.abs(engine.modal_input).max(axis=1)
    share = drive * np.asarray(engine.stress_weight) / np.maximum(engine.omega, 1e-300) ** 2
    excited = share > 1e-3 * max(float(share.max()), 1e-300)
    f = float(engine.omega[excited].max()) / (2 * math.pi) if excited.any() else 0.0
    q = max(1, int(math.ceil(_PER_PERIOD * f * dt)))
    F = np.asarray(forces, dtype=float)
    if len(F) * q > _MAX_SUBSTEPS:
        raise InputError([f"duration: {len(F) * dt:g} s sampled every {dt:g} s needs "
                          f"{len(F) * q:.3g} substeps to follow the {f:.4g} Hz mode's stress "
                          f"between the samples (at most {_MAX_SUBSTEPS:.3g}): an experiment "
                          f"of at most {_MAX_SUBSTEPS / (_PER_PERIOD * f):.3g} s"])
    sim, peak = engine.new(), 0.0
    budget = max(1, min(_SUBSTEPS_PER_PASS, _VALUES_PER_PASS // sim.z.size))
    if q <= budget:                           # whole samples a pass
        per = budget // q
        for k in range(0, len(F), per):
            fine = np.repeat(F[k:k + per], q, axis=0)
            peak = max(peak, float(sim.run(fine, dt / q).stress.max()))
        return peak
    for row in F:                             # a sample's substeps over several passes
        for n in [budget] * (q // budget) + ([q % budget] if q % budget else []):
            peak = max(peak, float(sim.run(np.repeat(row[None], n, axis=0), dt / q)
                                   .stress.max()))
    return peak
