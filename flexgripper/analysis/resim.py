"""Re-simulation of recorded force commands against a model [SI].

The device holds each force command until the next (zero-order hold), so a record of
(arrival time, force) fully determines what the actuator did; fed to the exact engine on a
fine grid it gives the motion between the published samples, or what the model says the
device should have done (``flexgripper analyze --resimulate``).
"""

from __future__ import annotations

import contextlib
import math
import time as _time
from array import array
from dataclasses import dataclass

import numpy as np

from ..dynamics import Engine
from ..errors import InputError

__all__ = ["resimulate", "between_samples", "between_engine", "BetweenSamples", "Between",
           "floats", "one_blas_thread", "blas_on_one_thread"]

_BATCH_MIN = 16     # intervals of one length worth their own instant maps


def resimulate(engine: Engine, cmd_t, cmd, duration: float, dt: float,
               record: str = "controlled", t0: float = 0.0):
    """Trajectory of the engine under the commands held from their arrival times.

    cmd_t (n,) [s], cmd (n, nact) [N]; before the first command the force is 0. Returns the
    engine's Trajectory sampled every dt from t0 to t0 + duration.
    """
    ct = np.asarray(cmd_t, dtype=float)
    cv = np.asarray(cmd, dtype=float).reshape(ct.size, -1)
    if ct.size and np.any(np.diff(ct) < 0):
        raise InputError(["commands: arrival times must not go back"])
    steps = int(round(duration / dt))
    if steps < 1:
        raise InputError([f"duration: {duration} s is shorter than dt = {dt} s"])
    na = engine.modal_input.shape[1]
    if ct.size and cv.shape[1] != na:
        raise InputError([f"commands: {cv.shape[1]} values each, the model has {na} "
                          f"actuator(s)"])
    # force held over [t0 + k dt, t0 + (k+1) dt): the last command at or before its start
    starts = t0 + dt * np.arange(steps)
    idx = np.searchsorted(ct, starts + 1e-12 * dt, side="right") - 1
    F = np.zeros((steps, na))
    ok = idx >= 0
    F[ok] = cv[idx[ok]]
    return engine.new().run(F, dt, record=record)


def between_engine(model, fine_dt: float) -> Engine:
    """The engine that re-simulates the motion on a grid ``fine_dt`` apart: the modes up to
    10 / fine_dt (1 MHz for 10 us), the others through the static correction. A mode
    above swings through ten periods and more between two grid points, which cannot follow
    it; its static share is exact. On the gripper and the piezo gripper that is 19 of
    their 70 modes, with the fine samples within 1e-11 of every mode's (test_analysis)."""
    return Engine.build(model, max_frequency=10.0 / fine_dt)


@dataclass
class Between:
    """What :class:`BetweenSamples` gives: per window its fine samples (t, y), the peak
    stress ratio over the whole run (the instants inside each step included), and a
    min/max/mean picture of y in at most ``bins`` bins of equal time, for plots."""

    windows: list            # [(t (n,), y (n,))] per window
    peak_stress_ratio: float
    picture: dict            # {"t", "lo", "hi", "mean"} arrays


class BetweenSamples:
    """The motion between the published samples, streamed: commands go in as they arrive
    (``add``), and memory stays fixed however long the run.

    The force is held from each command's arrival to the next (as the device holds it).
    Inside the ``windows`` (start, end) [s], at most ``max_window`` seconds each, the
    engine steps every ``fine_dt`` and the samples are kept; elsewhere one exact step spans
    each command interval, with the controlled output's extremes and the stress checked at
    instants ``fine_dt`` apart inside it (the stress only where its bound could pass the
    peak: :meth:`Engine.stress_bound`). The peak stress and the picture are therefore those
    of a ``fine_dt`` grid over the whole run, at a hundredth of its cost at 1 kHz.
    """

    def __init__(self, engine: Engine, duration: float, windows, fine_dt: float = 1e-5,
                 max_window: float = 10.0, bins: int = 4000, chunk: int = 4096):
        if not (math.isfinite(duration) and duration > 0):
            raise InputError([f"duration: must be a finite time > 0 [s], got {duration}"])
        if not (math.isfinite(fine_dt) and 0 < fine_dt <= duration):
            raise InputError([f"fine_dt: must be in (0, duration] [s], got {fine_dt}"])
        self.engine, self.duration, self.fine_dt = engine, float(duration), float(fine_dt)
        self._end_ns = _ns(duration)
        self.windows = [(float(a), float(min(b, a + max_window))) for a, b in windows]
        self._kept = [([], []) for _ in self.windows]
        self._sim = engine.new()
        self._na = engine.modal_input.shape[1]
        self._t_ns, self._f = 0, np.zeros(self._na)      # held from _t_ns
        self._queue_t, self._queue_f = [], []
        self.chunk = int(chunk)
        self._bins = _TimeBins(self.duration, bins)
        self.wall_time = 0.0
        self._progress = None
        self._sample(np.zeros(1), np.zeros(1))            # the rest state at t = 0

    @property
    def done(self) -> float:
        """Simulated time re-simulated so far [s]."""
        return self._t_ns * 1e-9

    def add(self, t: float, force) -> None:
        """A command that arrived at t [s]; one that the device refuses (NaN/inf, a wrong
        number of values) or that arrives after the end is ignored, as the device ignores
        it."""
        f = floats(force)
        if f is None:
            return
        k = _ns(t)
        if len(f) != self._na or not all(map(math.isfinite, f)) or k >= self._end_ns:
            return
        queue = self._queue_t
        last = queue[-1] if queue else self._t_ns
        queue.append(k if k > last else last)  # never back
        self._queue_f.append(f)
        if len(queue) >= self.chunk:
            self._advance(final=False)

    def add_many(self, t, forces) -> None:
        """Commands that arrived at t (n,) [s], forces (n, actuators) [N], taken as
        :meth:`add` takes them one by one: the same ones ignored, and the same batches
        (the batches' edges change the last bits), so the same result to the bit."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if not t.size:
            return
        F = np.asarray(forces, dtype=float).reshape(t.size, -1)
        if F.shape[1] != self._na:
            return
        if not np.isfinite(t).all():
            raise ValueError(f"t: must be finite times [s], got {t[~np.isfinite(t)][0]}")
        k = np.rint(t * 1e9).astype(np.int64)           # (_ns: round() is to even too)
        ok = np.isfinite(F).all(axis=1) & (k < self._end_ns)
        last = self._queue_t[-1] if self._queue_t else self._t_ns
        k = np.maximum.accumulate(np.maximum(k[ok], last)).tolist()     # never back
        F = F[ok].tolist()
        at = 0
        while at < len(k):
            room = self.chunk - len(self._queue_t)
            self._queue_t.extend(k[at:at + room])
            self._queue_f.extend(F[at:at + room])
            at += room
            if len(self._queue_t) >= self.chunk:
                self._advance(final=False)

    def finish(self, end: float | None = None, progress=None, into=None) -> Between:
        """Re-simulate the rest of the run (to ``end`` [s] if it was cut short); the
        result. ``progress(done, total)``: simulated seconds of that rest. ``into(sizes)``:
        the float arrays of those sizes (t and y of each window in turn) the fine samples
        are joined into (default: new ones; flexgripper.standalone_offload: shared)."""
        if end is not None:
            self._end_ns = max(self._t_ns, min(self._end_ns, _ns(end)))
        self._progress = progress
        self._advance(final=True)
        self._progress = None
        pieces = [p for pair in self._kept for p in pair]
        sizes = [sum(a.size for a in p) for p in pieces]
        out = into(sizes) if into is not None else [np.empty(n) for n in sizes]
        for p, joined in zip(pieces, out):
            if p:
                np.concatenate(p, out=joined)
        return Between(list(zip(out[0::2], out[1::2])), float(self._sim.peak_stress_ratio),
                       self._bins.picture())

    def fine_samples(self) -> int:
        """How many fine samples the windows will hold, about (a grid fine_dt apart over
        each, within the run)."""
        return sum(int((min(b, self.duration) - a) / self.fine_dt) + 2
                   for a, b in self.windows if b > a)

    # -- the work ---------------------------------------------------------------------
    def _advance(self, final: bool) -> None:
        """The queued command intervals, up to the last command (or the end, ``final``)."""
        t0 = _time.perf_counter()
        edges = [self._t_ns] + self._queue_t + ([self._end_ns] if final else [])
        forces = [self._f] + self._queue_f
        self._queue_t, self._queue_f = [], []
        edges = np.asarray(edges, dtype=np.int64)
        F = np.asarray(forces[:edges.size - 1]).reshape(-1, self._na)
        keep = np.diff(edges) > 0                          # a later command at one instant wins
        starts, stops, F = edges[:-1][keep], edges[1:][keep], F[keep]
        if not final:
            self._f = np.asarray(forces[-1], dtype=float)
        with one_blas_thread():
            for a, b, fine in _runs(starts, stops, self._fine_mask(starts, stops)):
                (self._fine if fine else self._coarse)(starts[a:b], stops[a:b], F[a:b])
        self._t_ns = int(edges[-1])
        self.wall_time += _time.perf_counter() - t0

    def _fine_mask(self, starts, stops) -> np.ndarray:
        fine = np.zeros(starts.size, dtype=bool)
        for a, b in self.windows:
            fine |= (stops > _ns(a)) & (starts <= _ns(b))
        return fine

    def _coarse(self, starts, stops, F) -> None:
        """One exact step per interval; runs of equal length go in one batch."""
        for a, b, dt, n in self._equal_lengths(starts, stops):
            tr = self._sim.run(F[a:b], dt, envelope=True, instants=n, peak_only=True)
            t, y = stops[a:b] * 1e-9, tr.outputs[0, 1:]
            self._bins.add(t, tr.low, tr.high, y)
            self._keep(t, y)                  # a window may start at its end

    def _fine(self, starts, stops, F) -> None:
        """Samples fine_dt apart (or a little closer, to fit) inside every interval.

        A run of intervals of one length (the device's period, standalone) is one batch of
        exact steps with the output at the instants inside each (a matrix product); a short
        run (a jittered recording) is stepped on a uniform fine grid instead, each step
        with the force of the interval it starts in, as the maps of every new length would
        cost more than the steps."""
        for a, b, dt, n in self._equal_lengths(starts, stops):
            if b - a < _BATCH_MIN:
                self._grid(starts[a:b], stops[a:b], F[a:b])
                continue
            tr = self._sim.run(F[a:b], dt, envelope=True, instants=n, peak_only=True)
            t = (starts[a:b, None] + np.rint(np.arange(1, n + 1) * (dt * 1e9 / n))) * 1e-9
            self._sample(t.ravel(), tr.inside.ravel())
            self._report(t[-1, -1])

    def _equal_lengths(self, starts, stops):
        """(first, past-last, dt [s], instants) of the stretches of equal interval length."""
        lengths = stops - starts
        for a, b, length in _runs(starts, stops, lengths):
            dt = int(length) * 1e-9
            yield a, b, dt, max(1, int(math.ceil(dt / self.fine_dt - 1e-9)))

    def _grid(self, starts, stops, F) -> None:
        """Steps of fine_dt (or a little shorter, to fit) from the first start to the last
        stop, the force of the interval each step starts in; in pieces of bounded size."""
        t0, t1 = int(starts[0]), int(stops[-1])
        n = max(1, int(math.ceil((t1 - t0) * 1e-9 / self.fine_dt - 1e-9)))
        dt = (t1 - t0) * 1e-9 / n
        piece = 1 << 13
        for k0 in range(0, n, piece):
            k = np.arange(k0, min(n, k0 + piece))
            at = t0 + np.rint(k * dt * 1e9).astype(np.int64)
            idx = np.searchsorted(starts, at, side="right") - 1
            tr = self._sim.run(F[idx], dt, peak_only=True)
            t = (t0 + np.rint((k + 1) * dt * 1e9)) * 1e-9
            self._sample(t, tr.outputs[0, 1:])
            self._report(t[-1])

    def _report(self, t: float) -> None:
        if self._progress is not None:
            self._progress(t - self._t_ns * 1e-9, (self._end_ns - self._t_ns) * 1e-9)

    def _sample(self, t, y) -> None:
        self._bins.add(t, y, y, y)
        self._keep(t, y)

    def _keep(self, t, y) -> None:
        """Keep what of the samples (t increasing, y: arrays of their own) lies in each
        window."""
        for (a, b), (kt, ky) in zip(self.windows, self._kept):
            if not t.size or t[-1] < a - 1e-12 or t[0] > b + 1e-12:
                continue                        # (t increases: none of them)
            if t[0] >= a - 1e-12 and t[-1] <= b + 1e-12:
                kt.append(t)                    # all of them: no copy
                ky.append(y)
                continue
            w = (t >= a - 1e-12) & (t <= b + 1e-12)
            if w.any():
                kt.append(t[w])
                ky.append(y[w])


def between_samples(engine: Engine, cmd_t, cmd, duration: float, dt: float, windows,
                    max_window: float = 10.0, bins: int = 4000, chunk: int = 4096,
                    progress=None) -> Between:
    """:class:`BetweenSamples` over commands already recorded (arrival times cmd_t [s],
    forces cmd (n, nact) [N]). ``progress(done, total)`` in simulated seconds."""
    ct = np.asarray(cmd_t, dtype=float)
    cv = np.asarray(cmd, dtype=float).reshape(ct.size, -1)
    if ct.size and np.any(np.diff(ct) < 0):
        raise InputError(["commands: arrival times must not go back"])
    acc = BetweenSamples(engine, duration, windows, dt, max_window, bins, chunk)
    for t, f in zip(ct, cv):
        acc.add(t, f)
        if progress is not None and not len(acc._queue_t):
            progress(acc.done, duration)
    out = acc.finish()
    if progress is not None:
        progress(duration, duration)
    return out


_BLAS: list = []            # the threadpoolctl controller (made once: it reads the libraries)


def one_blas_thread():
    """A context in which BLAS runs on one thread: the re-simulation's products are then
    the same to the bit on any machine (OpenBLAS as numpy 1.26 bundles it splits them
    otherwise with two threads than with one). Nothing to do where BLAS is on one thread
    already (the run's second process: there a limit's end would start OpenBLAS's threads,
    each spinning some 40 ms on either core). Without threadpoolctl, BLAS as it is."""
    blas = _blas()
    if blas is None or all(lib.num_threads == 1 for lib in blas.lib_controllers
                           if lib.user_api == "blas"):
        return contextlib.nullcontext()
    return blas.limit(limits=1, user_api="blas")


def blas_on_one_thread():
    """BLAS on one thread until the result's ``restore_original_limits()`` (None without
    threadpoolctl): what a process forked meanwhile inherits, and keeps, with no thread
    started (flexgripper.standalone_offload)."""
    blas = _blas()
    return None if blas is None else blas.limit(limits=1, user_api="blas")


def _blas():
    """The threadpoolctl controller, made once (it reads the libraries); None without."""
    if not _BLAS:
        try:
            from threadpoolctl import ThreadpoolController
            _BLAS.append(ThreadpoolController())
        except ImportError:
            _BLAS.append(None)
    return _BLAS[0]


def floats(force) -> list | None:
    """A command's values as a list of floats (None: not numbers)."""
    if type(force) is array and force.typecode == "d":
        return force.tolist()                  # floats already (what the run's log passes)
    try:
        return [float(x) for x in (force if isinstance(force, (list, tuple, array))
                                   else np.ravel(force))]
    except (TypeError, ValueError, OverflowError):
        return None


def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def _runs(starts, stops, key):
    """(first, past-last, value) of the stretches of equal ``key``."""
    key = np.asarray(key)
    if not key.size:
        return []
    cut = np.flatnonzero(key[1:] != key[:-1]) + 1
    first = np.r_[0, cut]
    last = np.r_[cut, key.size]
    return [(int(a), int(b), key[a]) for a, b in zip(first, last)]


class _TimeBins:
    """min/max/mean of a signal in ``bins`` equal bins of time over [0, duration], filled
    in time order: the picture of a run of any length in fixed memory."""

    def __init__(self, duration: float, bins: int):
        self.width = duration / bins
        self.bins = bins
        self.lo = np.full(bins, np.inf)
        self.hi = np.full(bins, -np.inf)
        self.sum = np.zeros(bins)
        self.n = np.zeros(bins, dtype=np.int64)

    def add(self, t, lo, hi, y) -> None:
        if not np.size(t):
            return
        i = np.minimum((np.asarray(t) / self.width).astype(np.int64), self.bins - 1)
        first = np.r_[0, np.flatnonzero(np.diff(i)) + 1]
        b = i[first]
        self.lo[b] = np.minimum(self.lo[b], np.minimum.reduceat(lo, first))
        self.hi[b] = np.maximum(self.hi[b], np.maximum.reduceat(hi, first))
        self.sum[b] += np.add.reduceat(y, first)
        self.n[b] += np.diff(np.r_[first, i.size])

    def picture(self) -> dict:
        ok = self.n > 0
        lo, hi = self.lo[ok], self.hi[ok]
        mean = np.clip(self.sum[ok] / self.n[ok], lo, hi)     # a sum's rounding, no more
        return {"t": np.flatnonzero(ok) * self.width, "lo": lo, "hi": hi, "mean": mean}
