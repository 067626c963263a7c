"""Re-simulation of recorded force commands against a model [SI].

The device holds each force command until the next (zero-order hold), so a record of
(arrival time, force) fully determines what the actuator did; fed to the exact engine on a
fine grid it gives the motion between the published samples, or what the model says the
device should have done (``flexgripper analyze --resimulate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import Engine
from ..errors import InputError

__all__ = ["resimulate", "between_samples", "Between"]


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


@dataclass
class Between:
    """What :func:`between_samples` gives: per window its fine samples (t, y), the peak
    stress ratio over the whole run (the instants inside each step included), and a
    min/max/mean picture of y with at most ``bins`` bins, for plots."""

    windows: list            # [(t (n,), y (n,))] per window
    peak_stress_ratio: float
    picture: dict            # {"t", "lo", "hi", "mean"} arrays


def between_samples(engine: Engine, cmd_t, cmd, duration: float, dt: float, windows,
                    max_window: float = 10.0, bins: int = 4000,
                    chunk: int = 1 << 15, progress=None) -> Between:
    """The motion between the published samples, in one streaming pass: the commands held
    from their arrival times, fed to the engine every ``dt`` over ``duration``, in chunks
    of ``chunk`` steps (a 1 h run at 10 us is 3.6e8 steps: nothing of that size is ever
    held). Kept: the samples of each window ``(start, end)`` [s], at most ``max_window``
    seconds of it; the peak stress; a fixed-size picture. ``progress(done, total)``."""
    ct = np.asarray(cmd_t, dtype=float)
    cv = np.asarray(cmd, dtype=float).reshape(ct.size, -1)
    steps = int(round(duration / dt))
    if steps < 1:
        raise InputError([f"duration: {duration} s is shorter than dt = {dt} s"])
    na = engine.modal_input.shape[1]
    width = max(1, -(-steps // bins))                 # samples per picture bin
    chunk = max(width, chunk // width * width)
    sim = engine.new()
    wins = [(float(a), float(min(b, a + max_window))) for a, b in windows]
    kept = [([], []) for _ in wins]
    pic = {k: [] for k in ("t", "lo", "hi", "mean")}
    peak = 0.0
    for k0 in range(0, steps, chunk):
        n = min(chunk, steps - k0)
        starts = dt * (k0 + np.arange(n))
        idx = np.searchsorted(ct, starts + 1e-12 * dt, side="right") - 1
        F = np.zeros((n, na))
        F[idx >= 0] = cv[idx[idx >= 0]]
        tr = sim.run(F, dt)
        t, y = dt * (k0 + np.arange(n + 1)), tr.outputs[0]
        t, y, stress = (t, y, tr.stress) if k0 == 0 else (t[1:], y[1:], tr.stress[1:])
        peak = max(peak, float(stress.max()))
        for (a, b), (kt, ky) in zip(wins, kept):
            w = (t >= a) & (t <= b)
            if w.any():
                kt.append(t[w])
                ky.append(y[w])
        _picture(pic, t, y, width)
        if progress is not None:
            progress(k0 + n, steps)
    windows_out = [(np.concatenate(kt) if kt else np.empty(0),
                    np.concatenate(ky) if ky else np.empty(0)) for kt, ky in kept]
    return Between(windows_out, peak, {k: np.concatenate(v) for k, v in pic.items()})


def _picture(pic: dict, t, y, width: int) -> None:
    """Append bins of ``width`` consecutive samples (the last one may be shorter)."""
    edges = np.arange(0, t.size, width)
    pic["t"].append(t[edges])
    pic["lo"].append(np.minimum.reduceat(y, edges))
    pic["hi"].append(np.maximum.reduceat(y, edges))
    pic["mean"].append(np.add.reduceat(y, edges) / np.diff(np.r_[edges, t.size]))
