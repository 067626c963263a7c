"""Identification experiments on the simulated device (:func:`run_experiment`) and the data
type every identification works on (:class:`ExperimentData`; recordings are loaded into it by
:mod:`flexgripper.control.recorded`). Data are on a uniform grid t_k = t_0 + k dt: ``u[k]`` is
the force held over [t_k, t_k + dt) (zero-order hold) and ``y[k]`` the controlled output
(point C along its axis, from rest) sampled at t_k, just before ``u[k]`` acts -- the
convention of :meth:`flexgripper.dynamics.Simulator.run`. NaN in ``y`` marks a missing
sample; it is left out of fitting and scoring while the force, known throughout, keeps the
model's state right.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, Problems
from ..mechanism.description import AXES
from ..validate import is_time_step, shown
from . import excitation as ex

__all__ = ["ExperimentData", "run_experiment"]

_AXIS_UNIT = {"x": "m", "y": "m", "theta": "rad"}


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ============================================================================================
# data


@dataclass(frozen=True)
class ExperimentData:
    """One experiment on a uniform grid (see the module docstring for the convention).

    t (N,) [s]; u (N,) force held over [t_k, t_k + dt) [N]; y (N,) controlled output at
    t_k, before u[k] acts, from rest [m or rad]; NaN = missing. ``rest_force`` [N]: the
    force the device was at rest under before t_0 (0 for an experiment from rest); the
    identification works with u - rest_force. ``provenance``: where the data came from
    (mechanism and the SHA-256 of its file, experiment and its parameters, recording...).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    rest_force: float = 0.0
    input_name: str = "force"
    output_name: str = "C.x"
    output_unit: str = "m"
    provenance: dict = field(default_factory=dict)
    #: the sensor y was read through (a device's point_c_measured): its first-order
    #: bandwidth [Hz] and latency [samples]; None: y is the output itself
    sensor: tuple | None = None
    #: the rest position y is measured from is the mean of this many noisy samples (a
    #: recording); 0: it is exact (an experiment from rest)
    origin_samples: int = 0
    #: the input's unit: N (a force), or V (a piezo stack's voltage; u is then in V)
    input_unit: str = "N"
    #: the slots at which the device starts again from rest (a recording's resets): each
    #: begins a stretch of its own, from rest under no force
    rest_starts: tuple = ()
    #: a recording's: the header stamp [ns] of each slot's sample (-1: none), which places
    #: another topic's messages of the same samples on the grid
    stamps: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        p = Problems("data")
        t, u, y = (np.array(v, dtype=float).reshape(-1) for v in (self.t, self.u, self.y))
        if not (t.size == u.size == y.size):
            p.add("", f"t, u and y must have the same length, got {t.size}, {u.size}, {y.size}")
        if not is_time_step(self.dt):
            p.add("dt", f"must be a finite sampling period > 0 [s], got {self.dt!r}")
        if not np.all(np.isfinite(u)):
            p.add("u", f"must be finite (sample {int(np.argmax(~np.isfinite(u)))} is not)")
        if not np.all(np.isfinite(t)):
            p.add("t", "must be finite")
        if np.any(np.isinf(y)):
            p.add("y", "must be finite or NaN (missing)")
        if not math.isfinite(float(self.rest_force)):
            p.add("rest_force", "must be finite")
        if u.size < 2:
            p.add("u", f"needs at least 2 samples, got {u.size}")
        starts = _slots(self.rest_starts, u.size)
        if starts is None:
            p.add("rest_starts", f"must be increasing slots from 1 to {u.size - 1}, got "
                  f"{shown(self.rest_starts)}")
        stamps = None if self.stamps is None else np.asarray(self.stamps)
        if stamps is not None and (stamps.shape != u.shape or stamps.dtype.kind not in "iu"):
            p.add("stamps", f"must be {u.size} whole numbers [ns] (one per sample), got "
                  f"{stamps.dtype} of shape {stamps.shape}")
        p.raise_if_any()
        for name, v in (("t", t), ("u", u), ("y", y)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "rest_starts", starts)
        object.__setattr__(self, "stamps", None if stamps is None else stamps.astype(np.int64))
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "rest_force", float(self.rest_force))

    @property
    def n(self) -> int:
        return int(self.u.size)

    @property
    def missing(self) -> int:
        """How many samples of y are missing (NaN)."""
        return int(np.count_nonzero(np.isnan(self.y)))

    def stretches(self) -> list:
        """(first, end) slots of each stretch the device ran from rest: the whole record,
        or the pieces its resets cut it into."""
        b = [0, *self.rest_starts, self.n]
        return list(zip(b[:-1], b[1:]))

    def stretch(self, first: int, end: int) -> "ExperimentData":
        """The slots first..end-1 as an experiment of their own (time from its first)."""
        return replace(self, t=self.t[first:end] - self.t[first], u=self.u[first:end],
                       y=self.y[first:end], rest_starts=(),
                       stamps=None if self.stamps is None else self.stamps[first:end])

    def with_noise(self, std: float, seed: int = 0) -> "ExperimentData":
        """The same data with N(0, std^2) sensor noise [m] added to y (seeded)."""
        s = float(std)
        if not (math.isfinite(s) and s >= 0):
            raise InputError([f"noise: must be a finite standard deviation >= 0 [m], got {std!r}"])
        if s == 0:
            return self
        rng = np.random.default_rng(seed)
        prov = dict(self.provenance)
        prov["noise"] = {"std": s, "seed": int(seed), "distribution": "normal, white"}
        return replace(self, y=self.y + rng.normal(0.0, s, self.n), provenance=prov)


def _slots(value, n: int) -> tuple | None:
    """``value`` as increasing slots from 1 to n - 1 (None if it is not that)."""
    if not isinstance(value, (tuple, list, np.ndarray)):
        return None
    if not all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in value):
        return None
    slots = tuple(int(s) for s in value)
    ok = list(slots) == sorted(set(slots)) and (not slots or 0 < slots[0] and slots[-1] < n)
    return slots if ok else None


_KINDS = ("step", "chirp", "prbs")


def _default_duration(kind: str, dt: float) -> float:
    # 2 s (20 000 samples at 10 kHz), at least 20 000 samples; a step only needs its
    # ringing (time constant 1/(zeta w) = 18 ms for the gripper) to die out
    if kind == "step":
        return max(0.25, 2000 * dt)
    return max(2.0, 20000 * dt)


def run_experiment(model, kind: str = "prbs", *, dt: float = 1e-4, duration: float | None = None,
                   offset: float | None = None, amplitude: float | None = None,
                   fraction: float = 0.5, noise: float = 0.0, seed: int = 0, actuator: int = 0,
                   f0: float | None = None, f1: float | None = None, method: str = "log",
                   clock_period: float | None = None, t_step: float = 0.0,
                   engine=None) -> ExperimentData:
    """An identification experiment on the simulated device (exact ZOH at ``dt``).

    ``kind``: "step", "chirp" (``f0``..``f1`` [Hz], default 10 Hz to min(0.45/dt, 5 kHz),
    ``method`` "log" or "linear") or "prbs" (``clock_period`` [s], default dt). Offset and
    amplitude [N] default to :func:`~flexgripper.control.excitation.safe_levels` for this
    signal (peak force and peak simulated stress within ``fraction`` of yield, forces inside
    the actuator's limits); given ones are used as they are (the simulator saturates at the
    limits, and the provenance records the peak stress ratio). The device starts at rest;
    the other actuators hold 0 N. ``noise`` [m]: standard deviation of white Gaussian sensor
    noise added to y (seeded by ``seed``, which also picks the PRBS register state).
    """
    from ..dynamics import Engine

    _check_experiment(model, kind, dt, actuator, noise)
    dt = float(dt)
    dur = float(duration) if duration is not None else _default_duration(kind, dt)
    shape, params = _unit_signal(kind, dt, dur, f0=f0, f1=f1, method=method,
                                 clock_period=clock_period, t_step=t_step, seed=seed)
    eng = engine if engine is not None else Engine.build(model)
    c, a, params["levels_rule"] = _levels(model, shape, dt, _given_levels(offset, amplitude),
                                          fraction, actuator, eng)
    tr, applied = _simulate(model, eng, c + a * shape, actuator, dt)
    params.update(offset=c, amplitude=a, peak_force=float(np.abs(applied).max()),
                  peak_stress_ratio=ex.peak_stress(eng, tr.force, dt),   # between samples too
                  saturated_samples=int(np.count_nonzero(tr.saturated[:, actuator])))
    name, axis = model.spec.controlled_output
    axis_name = AXES[axis]
    data = ExperimentData(tr.time[:-1], applied, tr.outputs[0, :-1],   # k: before force k acts
                          dt, 0.0, model.actuator_names[actuator], f"{name}.{axis_name}",
                          _AXIS_UNIT[axis_name], _provenance(model, eng, params, dt),
                          input_unit=model.units[actuator])
    return data.with_noise(noise, seed) if noise else data


def _check_experiment(model, kind, dt, actuator, noise) -> None:
    """Raise every problem with the kind, sampling period, actuator and noise together."""
    p = Problems("experiment")
    if kind not in _KINDS:
        p.add("kind", f"must be one of {', '.join(_KINDS)}, got {kind!r}")
    if not is_time_step(dt):
        p.add("dt", f"must be a finite sampling period > 0 [s], got {dt!r}")
    ex.check_actuator(p, model, actuator)
    if not (isinstance(noise, (int, float, np.floating)) and math.isfinite(noise) and noise >= 0):
        p.add("noise", f"must be a finite standard deviation >= 0 [m], got {noise!r}")
    p.raise_if_any()


def _unit_signal(kind: str, dt: float, dur: float, *, f0, f1, method, clock_period, t_step,
                 seed):
    """(the experiment's signal of amplitude 1 from 0 N, its parameters for the provenance)."""
    params: dict = {"kind": kind, "duration": dur}
    if kind == "step":
        shape = ex.step(dur, dt, amplitude=1.0, t_step=t_step)
        params["t_step"] = float(t_step)
    elif kind == "chirp":
        lo = 10.0 if f0 is None else f0
        hi = min(0.45 / dt, 5000.0) if f1 is None else f1
        shape = ex.chirp(dur, dt, f0=lo, f1=hi, amplitude=1.0, method=method)
        params.update(f0=float(lo), f1=float(hi), method=method)
    else:
        cp = dt if clock_period is None else clock_period
        shape = ex.prbs(dur, dt, amplitude=1.0, clock_period=cp, seed=seed)
        params.update(clock_period=float(cp), seed=int(seed))
    return shape, params


def _given_levels(offset, amplitude) -> dict:
    """{"offset" and/or "amplitude": the finite force [N] given}; bad ones raised together."""
    p = Problems("experiment")
    given = {}
    for key, value in (("offset", offset), ("amplitude", amplitude)):
        if value is not None:
            try:
                given[key] = float(value)
            except (TypeError, ValueError, OverflowError):
                given[key] = math.nan
            if not math.isfinite(given[key]):
                p.add(key, f"must be a finite force [N], got {value!r}")
    p.raise_if_any()
    return given


def _levels(model, shape, dt: float, given: dict, fraction, actuator: int, eng):
    """(offset, amplitude, the rule that set them): the given ones, the missing ones from
    :func:`~flexgripper.control.excitation.safe_levels` for this signal."""
    if len(given) == 2:
        return given["offset"], given["amplitude"], "given"
    lv = ex.safe_levels(model, shape, dt, fraction=fraction, actuator=actuator, engine=eng)
    return (given.get("offset", lv.offset), given.get("amplitude", lv.amplitude),
            lv.rule + (" (offset or amplitude given)" if given else ""))


def _simulate(model, eng, u, actuator: int, dt: float):
    """(the trajectory, the force applied by the actuator) of u on ``actuator`` from rest,
    the other actuators at 0 N."""
    forces = np.zeros((u.size, len(model.actuator_names)))
    forces[:, actuator] = u
    tr = eng.new().run(forces, dt)
    return tr, tr.force[:, actuator]


def _provenance(model, eng, params: dict, dt: float) -> dict:
    """Where simulated data came from: the mechanism (name, file, SHA-256), the experiment's
    parameters, the sampling period and the simulator."""
    return {"source": "simulation", "mechanism": model.spec.name,
            "mechanism_file": Path(str(model.spec.source_path)).name,
            "mechanism_sha256": _sha256_text(model.spec.source_text),
            "experiment": params, "sampling_period": dt,
            "simulator": f"flexgripper.dynamics.Engine ({eng.size} of {model.ndof} modes "
                         "integrated, static correction for the rest)"}


def seen_input(data: ExperimentData, u: np.ndarray) -> np.ndarray:
    """The force deviation ``u`` as the sensor of ``data`` sees its effect: filtered by the
    sensor's response and delayed by its latency. Each regressor of the identification is a
    discrete linear filter of u, and so is the sensor of their sum: the two commute, and a
    model fitted to the filtered input is the plant's own (flexgripper.sensing.channel's
    first-order hold, from rest)."""
    if data.sensor is None:
        return u
    from scipy.signal import lfilter

    from ..sensing.channel import _hold_weights

    bandwidth, latency = data.sensor
    a, b, c = _hold_weights(2 * np.pi * bandwidth * data.dt)
    out = lfilter([c, b], [1.0, -a], u)
    if latency:
        out = np.concatenate([np.zeros(latency), out[:-latency]])
    return out
