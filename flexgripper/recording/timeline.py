"""The timeline of a recording: when point C was sampled, when each force command and
setpoint happened, all on the device's clock [s from the first point-C sample].

One set of rules, used by identification (:func:`flexgripper.control.recorded.load_recording`)
and by the replay analysis (``flexgripper analyze``), so they cannot disagree about a bag:

- Sample instants: point C's header stamps while they advance with the samples; a stamp
  that goes back by more than max(0.1 s, 10 periods) is a restart of the device's clock (a
  reset in simulated time) and the samples go on one period after the last; once a stamp
  does not advance otherwise, the clock goes on from the last instant by the recorder's
  clock (log times) -- so stampless samples are dated by their log times.
- The clock mapping, recorder -> device: piecewise linear through the samples' (recorder
  time, instant) pairs, with slope 1 before the first and after the last sample. An event
  on the recorder's clock waits for the first sample after it (in file order) and is dated
  between that sample and the one before (clamped to them).
- Force commands and diagnostics are dated by their log time (the recorder's one clock,
  which decides what came before what); setpoints by their publish time (the publisher's
  clock, whatever order the recorder received things in) placed between the samples
  *published* before and after them, by their log time without one.
- A reset of the device is after the sample its report names (the newest before it), if
  that sample is within :data:`REPORT_LAG` samples of the report (the recorder's queues
  may reorder them); a reset the report does not place so is not followed (the step ends
  at the report).
- The grid (identification): slot k = round((t - t_0) / dt) of each sample, t_0 and dt
  fitted through all samples (:func:`fit_grid`); a command acts over the slots from the one
  of the latest sample logged before it (:func:`command_slots`): a command sent in reply
  to sample k acts over [t_k, t_k+1), zero-order hold, as the device applies it.

:class:`Clock` applies the rules one message at a time in fixed memory (the analysis);
:func:`build_timeline` runs it over a recording's messages into a :class:`Timeline` of
numpy arrays (identification, tests).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Clock", "Timeline", "Grid", "between", "build_timeline", "fit_grid",
           "command_slots", "held", "held_index", "stamped_slots", "REPORT_LAG"]

#: intervals that give the nominal period of the samples
LEARN_INTERVALS = 20
#: samples by which a reset's report (published at once after it) and the newest sample
#: before the reset may reach the recorder apart (another topic's queue); a stamp further
#: from its report is not that sample's: the analysis and identification do not place it
REPORT_LAG = 10
#: events that may wait for the next sample (100 s of 1 kHz commands); beyond, the oldest is
#: dated as after the last sample, so that a recording whose samples stop, or never come,
#: is read in fixed memory
MAX_WAITING = 100_000
_INT64 = np.iinfo(np.int64)     # the instants [ns] of a timeline


class Clock:
    """Point C's samples as the device clock, and events on the recorder's clocks dated on
    it, one message at a time. An event is delivered (``deliver(t, arg)``, t [s]) when the
    sample after it arrives, or by :meth:`close`; events keep their order per clock.

    ``origin_ns``: recorder time of t = 0 for events in a recording without point-C samples
    (the recording's start); ``samples=False`` says there will be none (events are then
    delivered at once).
    """

    def __init__(self, origin_ns: int = 0, samples: bool = True):
        self.origin_ns, self.samples = int(origin_ns), samples
        self.n = 0
        self.first_stamp = self.first_log = None     # [ns]
        self.last_stamp = self.last_log = self.last_pub = None
        self.last_t = None         # [ns] instant of the latest sample, from the first
        self.shift, self.restarts = 0, 0
        self.early = 0             # events dated before the sample after them came
        self.stamps_ok = True
        self.log_offset = None     # instant - log time, once the stamps fail
        self.intervals: list = []  # the first stamp intervals [s], to learn the period
        self.period = None         # [s]
        self.interval = self.arrival = None    # [s] of the latest sample (stamps, log)
        self._by_log: deque = deque()
        self._by_pub: deque = deque()

    # -- events -------------------------------------------------------------------------
    def at_log(self, log_ns: int, deliver: Callable, arg=None) -> None:
        """An event at recorder time ``log_ns`` (a force command, diagnostics)."""
        self._event(self._by_log, int(log_ns), deliver, arg)

    def at_publish(self, pub_ns: int, log_ns: int, deliver: Callable, arg=None) -> None:
        """An event published at ``pub_ns`` (a setpoint); its log time without one."""
        self._event(self._by_pub, int(pub_ns or log_ns), deliver, arg)

    def _event(self, queue: deque, x: int, deliver: Callable, arg) -> None:
        if not self.samples:
            deliver((x - self.origin_ns) * 1e-9, arg)
            return
        queue.append((x, deliver, arg))
        if len(queue) > MAX_WAITING:       # no sample for that long: memory stays bounded,
            self.early += 1                # the oldest dated as after the last sample
            self._deliver_after_last(queue, self.last_log if queue is self._by_log
                                     else self.last_pub)

    # -- samples ------------------------------------------------------------------------
    def sample(self, stamp_ns: int, log_ns: int, pub_ns: int = 0) -> float:
        """A point-C sample (in file order): the events before it are delivered, then its
        instant [s from the first sample] is returned."""
        st, log_ns = self._joined(int(stamp_ns)), int(log_ns)
        pub_ns = int(pub_ns or log_ns)
        t_ns = self._instant(st, log_ns)
        self._release(self._by_log, log_ns, t_ns, self.last_log)
        self._release(self._by_pub, pub_ns, t_ns, self.last_pub)
        self.last_stamp, self.last_log, self.last_pub, self.last_t = st, log_ns, pub_ns, t_ns
        return t_ns * 1e-9

    def instant_of_stamp(self, stamp_ns: int) -> float | None:
        """The instant [s] of a device stamp on the samples' time line (None before the
        first sample, or once the stamps no longer make the time line)."""
        if self.first_stamp is None or not self.stamps_ok:
            return None
        return (int(stamp_ns) + self.shift - self.first_stamp) * 1e-9

    def _joined(self, stamp_ns: int) -> int:
        """The stamp on one time line across restarts; counts the sample and its interval."""
        self.n += 1
        st = stamp_ns + self.shift
        if self.first_stamp is None:
            self.first_stamp = st
            self.interval = None
            return st
        ds = (st - self.last_stamp) * 1e-9
        if ds <= 0 and -ds > max(0.1, 10 * (self.period or 0.0)):
            self.restarts += 1             # go on one period after the last sample
            step = int((self.period or float(np.median(self.intervals or [1e-3]))) * 1e9)
            self.shift += self.last_stamp - st + step
            st, ds = self.last_stamp + step, step * 1e-9
        if ds <= 0:
            self.stamps_ok = False
        self.interval = ds
        if self.period is None:
            self.intervals.append(ds)
            if len(self.intervals) >= LEARN_INTERVALS:
                self.period = float(np.median(self.intervals))
        return st

    def _instant(self, st: int, log_ns: int) -> int:
        if self.first_log is None:
            self.first_log = log_ns
            self.arrival = None
            return 0
        self.arrival = (log_ns - self.last_log) * 1e-9
        if self.stamps_ok:
            return st - self.first_stamp
        if self.log_offset is None:        # the stamps failed: on by the recorder's clock
            self.log_offset = self.last_t - self.last_log
        return log_ns + self.log_offset

    def _release(self, queue: deque, x_now: int, t_now: int, x_last) -> None:
        while queue and queue[0][0] < x_now:
            x, deliver, arg = queue.popleft()
            deliver(between(x, x_last, x_now, self.last_t, t_now), arg)

    def close(self) -> None:
        """Delivers the events after the last sample (slope 1 from it)."""
        for queue, x_last in ((self._by_log, self.last_log), (self._by_pub, self.last_pub)):
            while queue:
                self._deliver_after_last(queue, x_last)

    def _deliver_after_last(self, queue: deque, x_last) -> None:
        """The oldest waiting event, dated at slope 1 from the last sample (from the
        origin before any)."""
        x, deliver, arg = queue.popleft()
        if x_last is None:
            deliver((x - self.origin_ns) * 1e-9, arg)
        else:
            deliver((self.last_t + x - x_last) * 1e-9, arg)


def between(x: int, x0, x1: int, t0, t1: int) -> float:
    """The instant [s] of recorder time ``x`` between two samples at recorder times x0, x1
    and instants t0, t1 [ns], linear and clamped to them; slope 1 back from the first
    sample (x0 None)."""
    if x0 is None:
        return (t1 - (x1 - x)) * 1e-9
    frac = 0.0
    if x1 > x0:
        frac = min(1.0, max(0.0, (x - x0) / (x1 - x0)))
    return (t0 + frac * (t1 - t0)) * 1e-9


# ------------------------------------------------------------------------------- batch

@dataclass(frozen=True)
class Timeline:
    """A recording's timeline [s on the device clock from the first point-C sample; ns for
    the recorder's own times]; samples, commands and setpoints in file order."""

    sample_ns: np.ndarray         # [ns] instant of each point-C sample, from the first
    sample_log_ns: np.ndarray     # (with sample_ns: the clock mapping recorder -> device)
    sample_stamp_ns: np.ndarray   # header stamps as recorded
    command_t: np.ndarray         # [s] instant of each force command
    command_log_ns: np.ndarray
    setpoint_t: np.ndarray        # [s] instant of each setpoint
    stamps: bool                  # the samples are dated by their header stamps
    restarts: int                 # times the device's clock went back

    @property
    def sample_t(self) -> np.ndarray:
        """[s] instant of each point-C sample, from the first."""
        return self.sample_ns * 1e-9


def build_timeline(messages: Iterable, origin_ns: int = 0, topic: str = "point C",
                   where: str | None = None) -> Timeline:
    """The timeline of ``messages`` in file order: (kind, stamp_ns, log_ns, pub_ns) with
    kind 'sample', 'command' or 'setpoint' (stamp_ns is read for samples only); ``topic``
    names the samples' in an error."""
    clock = Clock(origin_ns)
    out = {"sample": ([], [], []), "command": ([], []), "setpoint": ([], [])}

    def dated(t, cell):
        cell[0] = t

    for kind, stamp_ns, log_ns, pub_ns in messages:
        if kind == "sample":
            t, logs, stamps = out["sample"]
            clock.sample(stamp_ns, log_ns, pub_ns)
            t.append(clock.last_t)
            logs.append(int(log_ns))
            stamps.append(int(stamp_ns))
            continue
        if kind not in ("command", "setpoint"):
            raise InputError([f"timeline: message kind must be sample, command or setpoint, "
                              f"got {kind!r}"])
        cells, logs = out[kind]
        cells.append([math.nan])
        logs.append(int(log_ns))
        if kind == "command":
            clock.at_log(log_ns, dated, cells[-1])
        else:
            clock.at_publish(pub_ns, log_ns, dated, cells[-1])
    clock.close()
    st, sl, ss = out["sample"]
    if st and not _INT64.min <= min(st) <= max(st) <= _INT64.max:
        span = (max(sl) - min(sl)) * 1e-9
        raise InputError([f"{topic}: the header stamps make a time line of "
                          f"{max(map(abs, st)) * 1e-9:.3g} s over {span:.3g} s of recording "
                          f"(the device's clock went back {clock.restarts} time(s), and "
                          f"forward as far): the stamps are corrupt"], where=where)
    return Timeline(np.asarray(st, np.int64), np.asarray(sl, np.int64), np.asarray(ss, np.int64),
                    np.array([c[0] for c in out["command"][0]], float),
                    np.asarray(out["command"][1], np.int64),
                    np.array([c[0] for c in out["setpoint"][0]], float),
                    clock.stamps_ok, clock.restarts)


@dataclass(frozen=True)
class Grid:
    """The uniform grid t_k = t_0 + k dt over the samples (fitted in ns from the first
    sample given, where float64 is exact enough)."""

    t0_ns: float             # [ns] t_0 from the first sample given
    step_ns: float           # [ns] dt
    n: int                   # slots
    slot: np.ndarray         # slot of each sample given to fit_grid
    kept: np.ndarray         # bool: the first sample of its slot (a second is dropped)
    jitter: np.ndarray       # [s] instant - its slot's, per kept sample

    @property
    def dt(self) -> float:
        """[s] the sampling period."""
        return self.step_ns * 1e-9

    @property
    def t(self) -> np.ndarray:
        """[s] the slots' instants from the first slot."""
        ns = self.t0_ns + self.step_ns * np.arange(self.n)
        return (ns - ns[0]) * 1e-9


def fit_grid(t_ns, dt: float | None = None, topic: str = "point C",
             where: str | None = None) -> Grid:
    """The grid through sample instants ``t_ns`` [ns on the device clock], in log order.

    Each sample gets its slot from its interval to the previous one (timing jitter up to a
    quarter period absorbed), then t_0 and dt (unless ``dt`` [s] is given) are fitted
    through all of them: the mean sampling period, not thrown off by a drifting clock or by
    gaps. ``dt`` longer than the samples' period decimates them.
    """
    t_ns = np.asarray(t_ns, np.int64)
    rel = (t_ns - t_ns[0]).astype(float)
    med = float(np.median(np.diff(rel)))
    if not med > 0:
        raise InputError([f"{topic}: the samples do not advance in time (median interval 0)"],
                         where=where)
    if dt is not None and float(dt) * 1e9 < 0.9 * med:
        raise InputError([f"dt: {dt:g} s is shorter than point C's sampling period "
                          f"({med * 1e-9:g} s): the grid would repeat samples"])
    step = float(dt) * 1e9 if dt is not None else med
    k = np.concatenate([[0], np.cumsum(np.maximum(np.rint(np.diff(rel) / step), 0))])
    for _ in range(3):
        if dt is None and k[-1] > 0:
            step, t0 = np.polyfit(k, rel, 1)
        else:
            t0 = float(np.median(rel - k * step))
        k = np.rint((rel - t0) / step).astype(np.int64)
    k -= k.min()
    t0 = float(np.median(rel - k * step))
    kept = np.ones(k.size, dtype=bool)
    kept[1:] = k[1:] != k[:-1]
    grid_ns = t0 + step * np.arange(int(k.max()) + 1)
    return Grid(t0, float(step), grid_ns.size, k, kept, (rel[kept] - grid_ns[k[kept]]) * 1e-9)


def command_slots(grid: Grid, sample_log_ns, command_log_ns) -> np.ndarray:
    """The first slot each command acts over, from the log times (the recorder's one clock):
    the slot of the latest sample logged before it -- a command logged after sample k (and
    before sample k+1) acts from slot k, until a later command takes over. Slots without a
    sample take log times interpolated between their neighbours'; after the last sample
    the next is one median log interval on. ``grid.n``: after the grid; 0 before it.
    ``sample_log_ns`` are the log times of the samples given to :func:`fit_grid`."""
    sl = np.asarray(sample_log_ns, np.int64)
    k = grid.slot[grid.kept]
    logs = (sl[grid.kept] - sl[0]).astype(float)
    log_k = np.interp(np.arange(grid.n + 1), k, logs, right=np.nan)
    if np.isnan(log_k[-1]):                  # after the last sample: one period on
        log_k[-1] = log_k[-2] + float(np.median(np.diff(sl))) if sl.size > 1 else np.inf
    x = (np.asarray(command_log_ns, np.int64) - sl[0]).astype(float)
    return np.searchsorted(log_k[1:], x, side="right")


def held(slots, values, n: int, rest: float) -> np.ndarray:
    """Zero-order hold on the grid: over slot k the value of the last command (in order)
    whose slot is at most k; ``rest`` before the first."""
    idx = held_index(slots, n)
    return np.where(idx >= 0, np.asarray(values, float)[np.clip(idx, 0, None)], rest)


def held_index(slots, n: int) -> np.ndarray:
    """Per slot k of ``n``, the index of the last command (in order) whose slot is at most
    k; -1 before the first."""
    slots = np.asarray(slots)
    last = np.full(n + 1, -1, dtype=np.int64)
    ok = slots <= n
    np.maximum.at(last, slots[ok], np.flatnonzero(ok))     # the later of a slot's commands
    return np.maximum.accumulate(last)[:n]


def stamped_slots(grid: Grid, sample_stamp_ns, command_stamp_ns) -> np.ndarray:
    """For stamped commands (a JointState naming the sample it answers): per slot, the index
    of the newest command stamped with the slot's sample stamp or before (-1: none); a
    slot without a sample takes a stamp interpolated between its neighbours'."""
    ss = np.asarray(sample_stamp_ns, np.int64)
    rel = (ss - ss[0]).astype(float)
    stamp_k = np.interp(np.arange(grid.n), grid.slot[grid.kept], rel[grid.kept])
    sc = np.asarray(command_stamp_ns, np.int64)
    so = np.argsort(sc, kind="stable")
    x = (sc[so] - ss[0]).astype(float)
    idx = so[np.clip(np.searchsorted(x, stamp_k, side="right") - 1, 0, None)]
    return np.where(x[0] <= stamp_k, idx, -1)
