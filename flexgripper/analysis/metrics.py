"""Step-response and tracking metrics of sampled signals [SI].

Definitions (stated because tools differ):

- rise time: from 10 % to 90 % of the step (first crossings after the step);
- overshoot: the largest excursion beyond the target, in % of the step size;
- settling time (2 %): from the step to the last moment the response is outside
  +-2 % of the step size around the target; None if it has not settled by the end;
- steady-state error: target minus the mean of the last 10 % of the window (at least 5
  samples), in % of the step size and absolute.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError

__all__ = ["StepMetrics", "StepRow", "step_metrics", "tracking_metrics", "MIN_STEP"]

#: the smallest step [m, or rad] whose figures mean something: below it they are the
#: round-off of point C's coordinate and of the model's solution
MIN_STEP = 1e-12


@dataclass(frozen=True)
class StepMetrics:
    step_time: float           # [s]
    start: float               # value before the step
    target: float              # value the step asks for
    rise_time: float | None    # [s]
    overshoot: float           # [% of the step]
    settling_time: float | None  # [s] after the step, 2 % band
    steady_state_error: float  # [% of the step]
    steady_state_error_abs: float
    peak: float
    final: float

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class StepRow(Mapping):
    """One setpoint change of a recording and point C's response to it (None: fewer than 3
    samples, or no change), with why it is not a clean step (``note``). Reads as its row
    of ``flexgripper analyze --json`` (a mapping: ``row["overshoot"]``)."""

    time: float                # [s] of the change, on point C's clock
    start: float               # setpoint before ("from")
    target: float              # setpoint after ("to")
    window: float              # [s] of the step analysed
    samples: int
    metrics: StepMetrics | None = None
    note: str | None = None

    def as_dict(self) -> dict:
        row = {"time": self.time, "from": self.start, "to": self.target,
               "window": self.window, "samples": self.samples}
        m = self.metrics
        if m is not None:
            row.update({"rise_time": m.rise_time, "overshoot": m.overshoot,
                        "settling_time": m.settling_time,
                        "steady_state_error": m.steady_state_error,
                        "steady_state_error_abs": m.steady_state_error_abs,
                        "peak": m.peak, "final": m.final})
        if self.note is not None:
            row["note"] = self.note
        return row

    def __getitem__(self, key: str):
        return self.as_dict()[key]

    def __iter__(self):
        return iter(self.as_dict())

    def __len__(self) -> int:
        return len(self.as_dict())


def step_metrics(t, y, step_time: float, target: float, start: float | None = None,
                 end_time: float | None = None, band: float = 0.02) -> StepMetrics:
    """Metrics of the response y(t) to a step at ``step_time`` towards ``target``.

    The window runs to ``end_time`` (default: the last sample). ``start`` defaults to the
    last sample before the step.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 3:
        raise InputError([f"step metrics: t and y must be 1-D of the same length >= 3, got "
                          f"{t.shape} and {y.shape}"])
    end = t[-1] if end_time is None else end_time
    before = t < step_time
    if start is None:
        start = float(y[before][-1]) if before.any() else float(y[0])
    w = (t >= step_time) & (t <= end)
    tw, yw = t[w], y[w]
    size = target - start
    if tw.size < 3 or size == 0:
        raise InputError([f"step metrics: need samples after the step at {step_time:g} s and "
                          f"a step of nonzero size (start {start:g}, target {target:g})"])
    s = np.sign(size)
    frac = (yw - start) / size                 # 0 -> 1
    rise = None
    i10 = np.flatnonzero(frac >= 0.1)
    i90 = np.flatnonzero(frac >= 0.9)
    if i10.size and i90.size:
        rise = float(_cross(tw, frac, 0.9, i90[0]) - _cross(tw, frac, 0.1, i10[0]))
    over = float(max(0.0, np.max((yw - target) * s) / abs(size) * 100.0))
    outside = np.flatnonzero(np.abs(yw - target) > band * abs(size))
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == tw.size - 1:
        settle = None
    else:
        settle = float(tw[outside[-1] + 1] - step_time)
    n_tail = max(5, int(0.1 * tw.size))
    final = float(np.mean(yw[-n_tail:]))
    err_abs = target - final
    peak = float(yw[np.argmax((yw - start) * s)])
    return StepMetrics(float(step_time), float(start), float(target), rise, over, settle,
                       float(err_abs / abs(size) * 100.0 * s), float(err_abs), peak, final)


def _cross(t, frac, level, i):
    """Time where frac crosses ``level`` between samples i-1 and i (linear)."""
    if i == 0:
        return t[0]
    f0, f1 = frac[i - 1], frac[i]
    return t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1]) if f1 != f0 else t[i]


def tracking_metrics(t, y, r) -> dict:
    """RMS and peak of the error r - y over the samples [units of y]."""
    e = np.asarray(r, float) - np.asarray(y, float)
    return {"rms_error": float(math.sqrt(np.mean(e * e))) if e.size else math.nan,
            "max_error": float(np.max(np.abs(e))) if e.size else math.nan}
