"""The accumulators of the replay analysis' one pass over a recording: each takes its
messages with ``add()`` (or the point-C clock's ``stamp``/``advance``) and gives its part of
the report; memory is fixed whatever the recording's length (bounded step windows,
fixed-size envelopes and histograms)."""

from __future__ import annotations

import math
from array import array
from dataclasses import replace

import numpy as np

from ..nodes import diag
from ..recording.timeline import LEARN_INTERVALS, Clock
from .accumulators import Envelope, Held, Quantiles, Stats
from .metrics import MIN_STEP, StepRow, step_metrics

__all__ = ["Steps", "Diagnostics", "PointC", "Setpoints", "Effort"]


class Steps:
    """Setpoint changes and the point-C samples of the current step (bounded)."""

    def __init__(self, window: float, band: float):
        self.window, self.band = window, band
        self.done: list = []
        self.current = None        # dict(time, from, to, t=[], y=[])
        self.setpoint = None       # value in force
        self.ignored = 0           # repeats of the same value
        self.initial = 0.0         # the controller's setpoint before the first message

    def change(self, t: float, value: float) -> None:
        if self.setpoint is not None and value == self.setpoint:
            self.ignored += 1
            return
        carry = self._carry(t, at=True)   # samples at or after the change belong to it
        self.close(t)
        start = self.setpoint if self.setpoint is not None else self.initial
        self._begin(t, start, value, carry)
        self.setpoint = value

    def _carry(self, t: float, at: bool) -> tuple:
        """(t, y) of the current step's samples after ``t`` (``at``: at it too), taken off
        it: they belong to the step that begins at ``t``."""
        out_t, out_y = array("d"), array("d")
        c = self.current
        while c is not None and c["t"] and (c["t"][-1] >= t if at else c["t"][-1] > t):
            out_t.insert(0, c["t"].pop())
            out_y.insert(0, c["y"].pop())
        return out_t, out_y

    def _begin(self, t: float, start: float, target: float, carry, reset: bool = False):
        self.current = {"time": t, "from": start, "to": target, "t": carry[0], "y": carry[1],
                        "cut": False, "reset": reset}

    def sample(self, t: float, y: float) -> None:
        c = self.current
        if c is None or c["reset"] and t <= c["time"]:
            return                  # (a sample from before the reset, filed after its report)
        if t - c["time"] <= self.window:
            c["t"].append(t)
            c["y"].append(y)
        else:
            c["cut"] = True

    def close(self, t_next: float | None) -> None:
        c, self.current = self.current, None
        if c is not None:
            self.done.append(self._row(c, t_next))

    def reset(self, t: float) -> None:
        """The device was reset after its sample at ``t``: the step in progress ends there,
        and the samples after it are a step of their own, from rest to the setpoint in
        force (a step that began after ``t`` is left as it is)."""
        if self.current is None or self.current["time"] > t:
            return
        carry = self._carry(t, at=False)
        self.close(t)
        row = self.done[-1]
        self.done[-1] = replace(row, note="; ".join(
            filter(None, (row.note, f"ended by a reset of the device at {t:.6g} s"))))
        self._begin(t, 0.0, self.setpoint, carry, reset=True)

    def _row(self, c: dict, t_next: float | None) -> StepRow:
        """The step ``c`` up to the next change at ``t_next`` (None: the end)."""
        end = (min(t_next, c["time"] + self.window) if t_next is not None
               else (c["t"][-1] if c["t"] else c["time"]))
        row = StepRow(c["time"], c["from"], c["to"], end - c["time"], len(c["t"]))
        t, y = np.asarray(c["t"]), np.asarray(c["y"])
        if c["from"] == c["to"]:
            return replace(row, note="no change")
        if t.size < 3:
            return replace(row, note="fewer than 3 point-C samples after the change")
        if abs(c["to"] - c["from"]) < MIN_STEP:
            return replace(row, note=f"too small to measure: a step of "
                                     f"{c['to'] - c['from']:.3g}, below {MIN_STEP:g} (m or "
                                     f"rad): its figures would be round-off")
        m = step_metrics(t, y, c["time"], c["to"], start=c["from"], band=self.band)
        note = None
        if (m.final - c["from"]) / (c["to"] - c["from"]) < 0.1:
            note = ("point C did not follow (refused by the controller, or no controller "
                    "running?)")
        elif c["cut"] and m.settling_time is None:
            note = f"not settled within the {self.window:g} s step window"
        if c["reset"]:
            note = "; ".join(filter(None, ("from rest after a reset of the device", note)))
        return replace(row, metrics=m, note=note)


class Diagnostics:
    def __init__(self):
        self.count = 0
        self.hinge_peak: dict[str, float] = {}
        self.peak_since_reset = math.nan
        self.yielded = False
        self.counters: dict[str, float] = {}
        self.rtf = Stats()
        self.max_period = math.nan
        self.cpu = Stats()
        self.levels: dict[str, int] = {}
        self.messages: dict[str, str] = {}
        self.stress_series: list = []           # (t, peak) at the diagnostics rate
        self.controller: dict[str, str] = {}
        self.step_mode: str | None = None
        self.reset_watch = diag.Resets()        # the device's resets seen, and the ones
        self.new_resets: list = []              # a report brought, until taken (their
        #                                         stamps [ns], None: unknown)

    def add(self, t: float, statuses) -> None:
        self.count += 1
        for name, kv, level in statuses:
            self.levels[name] = max(level, self.levels.get(name, 0))
            kind = diag.part(name)
            if kind == diag.STRESS:
                self._stress(t, kv)
            elif kind == diag.ACTUATOR:
                for key in (diag.REFUSED_COMMANDS, diag.SATURATION_EVENTS):
                    self._counter(f"device_{key}", kv.get(key))
            elif kind == diag.TIMING:
                self._timing(kv)
            elif kind == diag.LOOP:
                self.controller = dict(kv)
                for key in (diag.REFUSED_SETPOINTS, diag.SATURATION_EVENTS):
                    self._counter(f"controller_{key}", kv.get(key))

    def _stress(self, t: float, kv: dict) -> None:
        peak_now = -math.inf
        for k, v in kv.items():
            if k.endswith(diag.STRESS_RATIO):
                h = k[:-len(diag.STRESS_RATIO)]
                x = diag.as_number(v)
                if math.isfinite(x):
                    self.hinge_peak[h] = max(self.hinge_peak.get(h, 0.0), x)
                    peak_now = max(peak_now, x)
        p = diag.number(kv, diag.PEAK_SINCE_RESET)
        if math.isfinite(p):
            self.peak_since_reset = (p if not math.isfinite(self.peak_since_reset)
                                     else max(self.peak_since_reset, p))
        self.yielded |= kv.get(diag.YIELDED) == diag.flag(True)
        new, stamp = self.reset_watch.new(kv)
        if new:
            self.new_resets.append(stamp)
        if math.isfinite(peak_now):
            self.stress_series.append((t, peak_now))

    def _timing(self, kv: dict) -> None:
        r = diag.number(kv, diag.REAL_TIME_FACTOR)
        steps = diag.number(kv, diag.STEPS)
        if math.isfinite(r) and not steps <= 0:
            self.rtf.add(r)          # (a report over no step says nothing)
        self._counter(diag.OVERRUNS, kv.get(diag.OVERRUNS))
        self._counter(diag.LATE_COMMANDS, kv.get(diag.LATE_COMMANDS))
        if diag.STEP_MODE in kv:
            self.step_mode = kv[diag.STEP_MODE]
        mp = diag.number(kv, diag.MAX_PERIOD)
        if math.isfinite(mp):
            self.max_period = mp if not math.isfinite(self.max_period) else max(
                self.max_period, mp)
        c = diag.number(kv, diag.CPU_PER_STEP)
        if math.isfinite(c):
            self.cpu.add(c)

    def _counter(self, key: str, value) -> None:
        x = diag.as_number(value)
        if math.isfinite(x):
            self.counters[key] = max(self.counters.get(key, 0.0), x)

    def device_report(self) -> dict:
        return {"diagnostics_messages": self.count,
                "peak_stress_ratio": (self.peak_since_reset
                                      if math.isfinite(self.peak_since_reset) else
                                      (max(self.hinge_peak.values()) if self.hinge_peak
                                       else None)),
                "hinge_peak_stress_ratio": self.hinge_peak,
                "yielded": self.yielded,
                "resets": self.reset_watch.count,
                "saturation_events": self.counters.get("device_saturation_events"),
                "refused_commands": self.counters.get("device_refused_commands"),
                "worst_level": {k: ("OK", "WARN", "ERROR", "STALE")[min(v, 3)]
                                for k, v in self.levels.items()}}

    def controller_report(self) -> dict:
        return {"refused_setpoints": self.counters.get("controller_refused_setpoints"),
                "saturation_events": self.counters.get("controller_saturation_events"),
                "last_report": self.controller or None}

    def timing_report(self) -> dict:
        """What the device itself reports of its timing."""
        return {
            "real_time_factor_reported": ({"mean": self.rtf.mean, "min": self.rtf.lo,
                                           "reports": self.rtf.n} if self.rtf.n else None),
            "overruns": self.counters.get("overruns"),
            "step_mode": self.step_mode,
            "late_commands": self.counters.get("late_commands"),
            "max_step_period": self.max_period if math.isfinite(self.max_period) else None,
            "cpu_per_step": self.cpu.mean if self.cpu.n else None,
        }


class PointC:
    """The timing of point C's samples, which make the run's clock (the timeline's
    :class:`~flexgripper.recording.timeline.Clock`: header stamps while they advance,
    restarts joined on one time line): the sample period, its jitter and gaps; the
    transport's arrival jitter."""

    def __init__(self, clock: Clock):
        self.clock = clock
        self.periods, self.arrivals, self.quantiles = Stats(), Stats(), Quantiles()
        self.gaps = 0
        self.learned = False           # the first intervals are in the statistics
        self.stamps_problem = None     # why the header stamps cannot time the samples

    def sample(self, stamp_ns: int, log_ns: int, pub_ns: int) -> float:
        """A sample on the clock (the events before it delivered first); its time [s from
        the first sample]."""
        t = self.clock.sample(stamp_ns, log_ns, pub_ns)
        if self.clock.interval is not None:
            if self.stamps_problem is None:
                self.stamps_problem = self._problem(stamp_ns)
            self._interval(self.clock.interval)
            self.arrivals.add(self.clock.arrival)
        return t

    def _problem(self, stamp_ns: int) -> str | None:
        """Why the latest sample's stamp cannot be on the device's clock, or None: it runs
        back (short of a restart) or stands still, or it jumps ahead by more than a minute
        and 10^4 times the recorder's interval (beyond any real-time factor)."""
        c, k = self.clock, self.clock.n - 1
        ds, arrival = c.interval, c.arrival or 0.0
        if not c.stamps_ok:
            if ds == 0:
                return (f"they do not advance: sample {k} has the stamp of the one "
                        f"before, {stamp_ns} ns")
            return (f"the clock runs back {-ds * 1e3:.4g} ms at sample {k}, stamp "
                    f"{stamp_ns} ns")
        if ds > 60.0 and ds > 1e4 * arrival:
            return (f"the clock jumps {_span(ds)} ahead at sample {k}, stamp {stamp_ns} ns, "
                    f"while the recorder's moves {arrival * 1e3:.4g} ms")
        return None

    def _interval(self, ds: float) -> None:
        c = self.clock
        if not self.learned:
            if c.period is not None:       # the period is learned: its intervals count
                self._learn()
            return
        self.periods.add(ds)
        self.quantiles.add(ds)
        if ds > 1.5 * c.period:
            self.gaps += 1

    def _learn(self) -> None:
        for d in self.clock.intervals:
            self.periods.add(d)
            self.quantiles.add(d)
        self.learned = True

    def report(self) -> dict:
        c = self.clock
        if not self.learned and c.intervals:
            self._learn()
        if self.stamps_problem is not None:
            return self._unusable()
        p, n = self.periods, c.n
        span_stamp = ((c.last_stamp - c.first_stamp) * 1e-9 if n > 1 and c.stamps_ok
                      else None)
        span_log = (c.last_log - c.first_log) * 1e-9 if n > 1 else None
        return {
            "time_origin": ("the first point-C sample (stamp "
                            f"{c.first_stamp} ns, log time {c.first_log} ns)" if n
                            else None),
            "point_c_samples": n,
            "clock_restarts": c.restarts,
            "sample_clock": ("header stamps" if c.stamps_ok else
                             "log times (stamps do not advance)"),
            "period_nominal": (float(np.median(c.intervals[:LEARN_INTERVALS]))
                               if c.intervals else None),
            "period_mean": p.mean if p.n else None,
            "period_jitter_std": p.std if p.n > 1 else None,
            "period_min": p.lo if p.n else None,
            "period_max": p.hi if p.n else None,
            "period_quantiles": {f"p{q * 100:g}": self.quantiles.quantile(q)
                                 for q in (0.01, 0.5, 0.99, 0.999)} if p.n else None,
            "gaps": self.gaps,
            "arrival_jitter_std": self.arrivals.std if self.arrivals.n > 1 else None,
            "arrival_max": self.arrivals.hi if self.arrivals.n else None,
            "stamp_span_over_log_span": (span_stamp / span_log if span_stamp and span_log
                                         else None),
        }

    def _unusable(self) -> dict:
        """The report when the stamps cannot time the samples: what is wrong with them, the
        transport's figures, and no period, jitter or gaps."""
        c = self.clock
        none = dict.fromkeys(("period_nominal", "period_mean", "period_jitter_std",
                              "period_min", "period_max", "period_quantiles", "gaps",
                              "stamp_span_over_log_span"))
        return {**none, "time_origin": (f"the first point-C sample (stamp {c.first_stamp} "
                                        f"ns, log time {c.first_log} ns)"),
                "point_c_samples": c.n, "clock_restarts": c.restarts,
                "sample_clock": ("log times (the header stamps are not usable)" if not
                                 c.stamps_ok else "header stamps, with the jump: the times "
                                 "after it are off by it"),
                "stamps_problem": self.stamps_problem,
                "arrival_jitter_std": self.arrivals.std if self.arrivals.n > 1 else None,
                "arrival_max": self.arrivals.hi if self.arrivals.n else None}


def _span(s: float) -> str:
    """A long time [s] in the unit that reads best."""
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600)):
        if s >= size:
            return f"{s / size:.4g} {unit}"
    return f"{s:.4g} s"


class Setpoints:
    """Setpoint changes, dated on point C's clock by the timeline's rule: by their publish
    time between the samples published just before and after (by their log time without
    one)."""

    def __init__(self, steps: Steps, clock: Clock):
        self.steps, self.clock = steps, clock
        self.series: list = []             # (t, value), thinned to at most 20000

    def add(self, log_ns: int, pub_ns: int, value: float) -> None:
        self.clock.at_publish(pub_ns, log_ns, self._set, value)

    def close(self) -> None:
        """The last step (after the clock has delivered every setpoint)."""
        self.steps.close(None)

    def _set(self, t: float, value: float) -> None:
        self.steps.change(t, value)
        self.series.append((t, value))
        if len(self.series) > 20000:
            self.series = self.series[::2]


class Effort:
    """The force commands: per actuator RMS over time of the force held between commands,
    peak, range and total variation; non-finite commands counted, not used."""

    def __init__(self):
        self.forces: list[Held] = []
        self.nonfinite = 0
        self.first = self.last = None      # [s] log times of the first and last command
        self.envelope = Envelope()

    def add(self, log_s: float, t: float, vals) -> None:
        if not all(math.isfinite(x) for x in vals):
            self.nonfinite += 1
            return
        while len(self.forces) < len(vals):
            self.forces.append(Held())
        since = log_s - self.last if self.last is not None else 0.0
        for held, x in zip(self.forces, vals):
            held.add(x, since)
        if self.first is None:
            self.first = log_s
        self.last = log_s
        if vals:
            self.envelope.add(t, vals[0])

    def report(self, end_s: float, names: list) -> dict:
        duration = (end_s - self.first) if self.first is not None else None
        for held in self.forces:                     # the last command, held to the end
            if held.last is not None:
                held.sq_time += held.last * held.last * (end_s - self.last)
        return {"commands": self.forces[0].stats.n if self.forces else 0,
                "non_finite_commands": self.nonfinite,
                "actuators": [{"name": names[i] if i < len(names) else f"actuator_{i}",
                               "rms": (math.sqrt(h.sq_time / duration) if duration
                                       else h.stats.rms),
                               "rms_of_commands": h.stats.rms, "peak": h.stats.peak,
                               "min": h.stats.lo, "max": h.stats.hi,
                               "total_variation": h.variation,
                               "variation_per_second": (h.variation / duration if duration
                                                        else None)}
                              for i, h in enumerate(self.forces)]}
