"""Analysis of a recorded run (``flexgripper analyze``): any ROS 2 MCAP holding our topics.

One streaming pass over the recording (one chunk in memory at a time, fixed-size buffers):

- every setpoint change (``setpoint``): rise time, overshoot, 2 % settling time and
  steady-state error of point C (``point_c``, along the mechanism's controlled axis, as a
  displacement from its rest position), by :func:`flexgripper.analysis.step_metrics`; the
  window of a step runs to the next change, at most ``step_window`` seconds;
- over the run: tracking error (setpoint - point C) RMS and peak after the first setpoint;
  control effort (``force_command``: RMS over time of the force held between commands,
  peak, total variation per second, count, non-finite commands); from ``diagnostics``: peak stress ratio (per hinge, and the
  device's peak since reset, which includes the instants between samples), saturations,
  refused commands and setpoints, the real-time factor and timer overruns the device
  reports; timing of the device from point C's header stamps (period, jitter, gaps) and of
  the transport from the log times (arrival jitter);
- plot series: min/max/mean envelopes of fixed size (:class:`Envelope`).

The clock: point C's header stamp (its sample instant) when the stamps advance with the
samples, else its log time; a setpoint (a Float64, no header) takes effect at its publish
time, placed on point C's clock between the point-C samples published just before and
just after it (the recorder may take messages from its queues out of order, so log times
can date it several samples early); without publish times, at its log time through the
latest point-C sample logged before it.

``identify`` and ``resimulate`` work on point C and the force on a uniform grid
(:func:`flexgripper.control.identification.load_recording`: 24 bytes per sample, 86 MB for an
hour at 1 kHz -- the only part that grows with the file). Re-simulation feeds the recorded
force, held as the device holds it, to the model stored in the recording's run metadata
(or a given one), with the engine settings the device ran with, and compares.
"""

from __future__ import annotations

import json
import math
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..mechanism.description import AXES
from ..nodes import diag as _diag
from ..nodes.pose import ControlledAxis, axis_value
from ..nodes.topics import TOPICS
from .accumulators import Envelope, Held, Quantiles, Stats
from .fastcdr import FAST_TYPES, Pose
from .metrics import step_metrics

__all__ = ["ROLES", "Analysis", "Envelope", "analyze", "find_topics", "recorded_model",
           "recorded_engine"]

#: role -> the ROS type our nodes publish it with (joint_command: stamped force commands)
ROLES = {name: TOPICS[name][0] for name in ("point_c", "force_command", "joint_command",
                                            "setpoint", "diagnostics", "joint_states")}


# ------------------------------------------------------------------------------- helpers

def find_topics(summary, namespace: str | None = None) -> tuple[dict, list]:
    """(role -> topic name, notes) for our roles among the recording's topics.

    A topic plays a role when its last name component is the role (``/gripper/point_c``,
    ``/other/point_c``) and its type is ours; ``namespace`` picks one namespace when a
    recording holds several devices.
    """
    roles, notes = {}, []
    for role, rtype in ROLES.items():
        named = [t for t in summary.topics.values() if t.name.rsplit("/", 1)[-1] == role
                 and (namespace is None
                      or t.name == f"/{namespace.strip('/')}/{role}".replace("//", "/"))]
        typed = [t for t in named if t.type == rtype]
        for t in named:
            if t.type != rtype:
                notes.append(f"{t.name}: type {t.type or 'unknown'}, expected {rtype}; "
                             "not analysed")
        if len(typed) > 1:
            pick = [t for t in typed if t.name == f"/gripper/{role}"]
            if not pick:
                raise InputError([f"{role}: {len(typed)} topics "
                                  f"({', '.join(t.name for t in typed)}); choose one with "
                                  "--namespace"], where=str(summary.path))
            typed = pick
        if typed:
            roles[role] = typed[0].name
    stamped = roles.pop("joint_command", None)
    if stamped is not None and summary.topics[stamped].count and not (
            "force_command" in roles and summary.topics[roles["force_command"]].count):
        roles["force_command"] = stamped      # the force commands came stamped
    return roles, notes


def recorded_model(meta: dict | None, where: str = "recording"):
    """(Model or None, note): the mechanism stored in a recording's run metadata."""
    from ..control.recorded import recorded_spec
    from ..mechanism import assemble

    spec, note = recorded_spec(meta, where)
    if spec is None:
        return None, note
    try:
        model = assemble(spec)
    except InputError as exc:
        return None, f"the mechanism in the run metadata does not assemble: {exc}"
    return model, f"{model.spec.name}, from the recording's run metadata"


def recorded_engine(model, meta: dict | None):
    """The engine the recording's device ran (its ``full_model`` and ``max_frequency``
    parameters from the run metadata; the node's defaults otherwise), and a note."""
    from ..dynamics import Engine
    from ..nodes.params import SIM_PARAMS

    defaults = {p.name: p.default for p in SIM_PARAMS}
    params = {}
    try:
        params = json.loads((meta or {}).get("parameters") or "{}")
    except (TypeError, ValueError):
        pass
    full = bool(params.get("full_model", defaults["full_model"]))
    fmax = float(params.get("max_frequency", defaults["max_frequency"]))
    eng = Engine.build(model, full=True) if full else Engine.build(model, max_frequency=fmax)
    src = "the recording's parameters" if "full_model" in params else "the node's defaults"
    return eng, (f"{'full' if full else f'reduced (modes <= {fmax:g} Hz)'} model, as "
                 f"{src} say")


def _controlled(model) -> tuple[str, str]:
    if model is not None:
        name, axis = model.spec.controlled_output
        return name, AXES[axis]
    return "C", "x"


def _axis_value(p: Pose, axis: str) -> float:
    return axis_value(p.x, p.y, p.qz, p.qw, AXES.index(axis))


def _pose(msg) -> Pose:
    if isinstance(msg, Pose):
        return msg
    st, q, o = msg.header.stamp, msg.pose.position, msg.pose.orientation
    return Pose(int(st.sec) * 1_000_000_000 + int(st.nanosec), str(msg.header.frame_id),
                float(q.x), float(q.y), float(q.z), float(o.x), float(o.y), float(o.z),
                float(o.w))


def _values(msg):
    """The forces of a command: Float64MultiArray's data, or JointState's effort (a fast
    decoded JointState is (stamp, names, position, velocity, effort))."""
    if isinstance(msg, tuple):
        return msg[4] if len(msg) == 5 and isinstance(msg[1], tuple) else msg
    return tuple(getattr(msg, "data", None) or getattr(msg, "effort", ()))


def _number(msg) -> float:
    return float(msg) if isinstance(msg, float) else float(getattr(msg, "data", math.nan))


# ------------------------------------------------------------------------------- result

@dataclass
class Analysis:
    """Everything ``flexgripper analyze`` reports; ``to_dict()`` is its JSON."""

    path: str
    summary: dict
    topics: dict
    axis: str
    origin: dict
    steps: list
    tracking: dict
    effort: dict
    device: dict
    controller: dict
    timing: dict
    truncated: bool
    problems: list
    notes: list
    identification: dict | None = None
    resimulation: dict | None = None
    lost_messages: dict = field(default_factory=dict)   # topic -> messages lost to damage
    damaged: bool = False          # chunks were corrupt: the figures miss what they held
    series: dict = field(default_factory=dict, repr=False)      # for the plots
    extras: dict = field(default_factory=dict, repr=False)      # TF, arrays of resim

    def to_dict(self) -> dict:
        keys = ("path", "summary", "topics", "axis", "origin", "steps", "tracking", "effort",
                "device", "controller", "timing", "truncated", "damaged", "lost_messages",
                "problems", "notes", "identification", "resimulation")
        from ..control.identified import plain

        return plain({k: getattr(self, k) for k in keys}, finite=True)


# ------------------------------------------------------------------------------- the pass

class _Steps:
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
        carry_t, carry_y = [], []        # samples at or after the change belong to it
        c = self.current
        while c is not None and c["t"] and c["t"][-1] >= t:
            carry_t.insert(0, c["t"].pop())
            carry_y.insert(0, c["y"].pop())
        self.close(t)
        start = self.setpoint if self.setpoint is not None else self.initial
        self.current = {"time": t, "from": start, "to": value, "t": array("d", carry_t),
                        "y": array("d", carry_y), "cut": False}
        self.setpoint = value

    def sample(self, t: float, y: float) -> None:
        c = self.current
        if c is None:
            return
        if t - c["time"] <= self.window:
            c["t"].append(t)
            c["y"].append(y)
        else:
            c["cut"] = True

    def close(self, t_next: float | None) -> None:
        c, self.current = self.current, None
        if c is None:
            return
        row = {"time": c["time"], "from": c["from"], "to": c["to"],
               "window": ((min(t_next, c["time"] + self.window) if t_next is not None
                           else (c["t"][-1] if c["t"] else c["time"])) - c["time"]),
               "samples": len(c["t"])}
        t, y = np.asarray(c["t"]), np.asarray(c["y"])
        if c["from"] == c["to"]:
            row["note"] = "no change"
        elif t.size < 3:
            row["note"] = "fewer than 3 point-C samples after the change"
        else:
            m = step_metrics(t, y, c["time"], c["to"], start=c["from"], band=self.band)
            row.update({"rise_time": m.rise_time, "overshoot": m.overshoot,
                        "settling_time": m.settling_time,
                        "steady_state_error": m.steady_state_error,
                        "steady_state_error_abs": m.steady_state_error_abs,
                        "peak": m.peak, "final": m.final})
            moved = (m.final - c["from"]) / (c["to"] - c["from"])
            if moved < 0.1:
                row["note"] = ("point C did not follow (refused by the controller, or no "
                               "controller running?)")
            elif c["cut"] and m.settling_time is None:
                row["note"] = f"not settled within the {self.window:g} s step window"
        self.done.append(row)


def _f(s: str) -> float:
    try:
        return float(s)
    except (TypeError, ValueError):
        return math.nan


class _Diagnostics:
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

    def add(self, t: float, statuses) -> None:
        self.count += 1
        for name, kv, level in statuses:
            self.levels[name] = max(level, self.levels.get(name, 0))
            kind = _diag.part(name)
            if kind == _diag.STRESS:
                self._stress(t, kv)
            elif kind == _diag.ACTUATOR:
                for key in (_diag.REFUSED_COMMANDS, _diag.SATURATION_EVENTS):
                    self._counter(f"device_{key}", kv.get(key))
            elif kind == _diag.TIMING:
                self._timing(kv)
            elif kind == _diag.LOOP:
                self.controller = dict(kv)
                for key in (_diag.REFUSED_SETPOINTS, _diag.SATURATION_EVENTS):
                    self._counter(f"controller_{key}", kv.get(key))

    def _stress(self, t: float, kv: dict) -> None:
        peak_now = -math.inf
        for k, v in kv.items():
            if k.endswith(_diag.STRESS_RATIO):
                h = k[:-len(_diag.STRESS_RATIO)]
                x = _f(v)
                if math.isfinite(x):
                    self.hinge_peak[h] = max(self.hinge_peak.get(h, 0.0), x)
                    peak_now = max(peak_now, x)
        p = _diag.number(kv, _diag.PEAK_SINCE_RESET)
        if math.isfinite(p):
            self.peak_since_reset = (p if not math.isfinite(self.peak_since_reset)
                                     else max(self.peak_since_reset, p))
        self.yielded |= kv.get(_diag.YIELDED) == _diag.flag(True)
        if math.isfinite(peak_now):
            self.stress_series.append((t, peak_now))

    def _timing(self, kv: dict) -> None:
        r = _diag.number(kv, _diag.REAL_TIME_FACTOR)
        steps = _diag.number(kv, _diag.STEPS)
        if math.isfinite(r) and not steps <= 0:
            self.rtf.add(r)          # (a report over no step says nothing)
        self._counter(_diag.OVERRUNS, kv.get(_diag.OVERRUNS))
        self._counter(_diag.LATE_COMMANDS, kv.get(_diag.LATE_COMMANDS))
        if _diag.STEP_MODE in kv:
            self.step_mode = kv[_diag.STEP_MODE]
        mp = _diag.number(kv, _diag.MAX_PERIOD)
        if math.isfinite(mp):
            self.max_period = mp if not math.isfinite(self.max_period) else max(
                self.max_period, mp)
        c = _diag.number(kv, _diag.CPU_PER_STEP)
        if math.isfinite(c):
            self.cpu.add(c)

    def _counter(self, key: str, value) -> None:
        x = _f(value) if value is not None else math.nan
        if math.isfinite(x):
            self.counters[key] = max(self.counters.get(key, 0.0), x)


def analyze(path, *, identify: bool = False, order: int = 2, frequency_hint="auto",
            resimulate: bool = False, mechanism=None, namespace: str | None = None,
            step_window: float = 10.0, band: float = 0.02,
            progress: Callable[[int, int], None] | None = None) -> Analysis:
    """The analysis of a recording (bag folder or .mcap); see the module docstring.

    ``mechanism``: a file (or 'gripper' ...) to take as the model instead of the one in
    the run metadata. ``frequency_hint`` for ``identify``: 'auto' (the model's modes above
    Nyquist), 'none', or frequencies [Hz].
    """
    from ..recording import BagReader

    where = str(path)
    if not (isinstance(step_window, (int, float)) and math.isfinite(step_window)
            and step_window > 0):
        raise InputError([f"step_window: must be a time > 0 [s], got {step_window!r}"])
    if not (isinstance(band, (int, float)) and 0 < band < 1):
        raise InputError([f"band: must be a fraction in (0, 1), got {band!r}"])
    reader = BagReader(path, progress=progress)
    summary = reader.summary()
    roles, notes = find_topics(summary, namespace)
    if "point_c" not in roles and "force_command" not in roles:
        have = ", ".join(f"{t.name} ({t.type})" for t in summary.topics.values()) or "none"
        if namespace is not None:
            raise InputError([f"namespace: no flexgripper topic under /{namespace.strip('/')} "
                              f"(.../point_c, .../force_command); its topics: {have}"],
                             where=where)
        raise InputError([f"holds none of flexgripper's topics (.../point_c "
                          f"{ROLES['point_c']}, .../force_command {ROLES['force_command']}); "
                          f"its topics: {have}"], where=where)
    ours = {n.rsplit("/", 1)[-1] for n in TOPICS}
    other = [t for t in summary.topics if t not in roles.values()]
    unknown = [t for t in other if t.rsplit("/", 1)[-1] not in ours]
    if unknown:
        notes.append(f"unknown topics, not analysed: {', '.join(unknown)}")
    meta = summary.run_metadata
    if mechanism is not None:
        from ..mechanism import load_model
        from ..paths import resolve_mechanism

        model, model_note = load_model(resolve_mechanism(mechanism)), f"given: {mechanism}"
    else:
        model, model_note = recorded_model(meta, where)
    ctrl_name, axis = _controlled(model)
    rest = None
    if model is not None:
        rest = ControlledAxis.of(model.spec).rest
        origin = {"source": f"rest position of {ctrl_name} in the model", "value": rest}
    else:
        origin = {"source": "the first point-C sample (the device assumed at rest)",
                  "value": None}

    steps = _Steps(float(step_window), float(band))
    try:
        cp = json.loads((meta or {}).get("controller_parameters") or "{}")
        steps.initial = float(cp.get("initial_setpoint", 0.0))
    except (TypeError, ValueError, AttributeError):
        pass
    diag = _Diagnostics()
    track = Stats()
    env_y, env_f, env_sp = Envelope(), Envelope(), []
    forces: list[Held] = []
    end_s = None
    nonfinite = 0
    cmd_first = cmd_last = None
    pc_n = 0
    first_stamp = first_log = None
    stamp_shift, clock_restarts = 0, 0
    last_stamp = last_log = last_pub = None
    pending: list = []             # setpoints waiting for the first sample published after
    periods, arrivals, quantiles = Stats(), Stats(), Quantiles()
    read: dict = {}                # messages read per topic, against the index's counts
    stamp_gaps = 0
    stamps_ok = True               # header stamps advance with the samples
    interval_list: list = []       # the first intervals, to learn the period
    period_guess = None
    wanted = [roles[r] for r in ("point_c", "force_command", "setpoint", "diagnostics")
              if r in roles]
    role_of = {v: k for k, v in roles.items()}
    log0 = summary.start_ns or 0

    def _clock(log_ns: int) -> float:
        """A log time on point C's clock [s from its first sample], through the latest
        point-C sample before it."""
        if last_log is None:
            return (log_ns - log0) * 1e-9
        if not stamps_ok:
            return (log_ns - first_log) * 1e-9
        return (last_stamp - first_stamp + (log_ns - last_log)) * 1e-9

    def _on_pub_clock(pub_ns: int, next_stamp=None, next_pub=None) -> float:
        """A publish time on point C's clock, between the point-C samples published just
        before and just after it (publish times: the publishers' clock, whatever order the
        recorder received things in; the device's clock may be simulated)."""
        if last_pub is None or not stamps_ok:
            return _clock(pub_ns)
        frac = 0.0
        if next_pub is not None and next_pub > last_pub:
            frac = min(1.0, max(0.0, (pub_ns - last_pub) / (next_pub - last_pub)))
        return (last_stamp - first_stamp + frac * ((next_stamp or last_stamp) - last_stamp)) \
            * 1e-9

    def _set(t: float, value: float) -> None:
        nonlocal env_sp
        steps.change(t, value)
        env_sp.append((t, value))
        if len(env_sp) > 20000:
            env_sp = env_sp[::2]

    for m in reader.messages(wanted, fast=FAST_TYPES):
        role = role_of[m.topic]
        read[m.topic] = read.get(m.topic, 0) + 1
        msg = m.msg
        log_s = (m.log_time_ns - log0) * 1e-9      # relative: float64 keeps the ns
        end_s = log_s if end_s is None else max(end_s, log_s)
        if role == "point_c":
            p = _pose(msg)
            pc_n += 1
            st = p.stamp_ns + stamp_shift
            if first_log is None:
                first_log, first_stamp = m.log_time_ns, st
            if last_stamp is not None:
                ds = (st - last_stamp) * 1e-9
                if ds <= 0 and -ds > max(0.1, 10 * (period_guess or 0.0)):
                    # the device's clock started again (a reset in simulated time, a
                    # restart): continue the time line one period after the last sample
                    clock_restarts += 1
                    step = int((period_guess or float(np.median(interval_list or [1e-3])))
                               * 1e9)
                    stamp_shift += last_stamp - st + step
                    st = last_stamp + step
                    ds = step * 1e-9
                if ds <= 0:
                    stamps_ok = False
                if period_guess is None:
                    interval_list.append(ds)
                    if len(interval_list) >= 20:
                        period_guess = float(np.median(interval_list))
                        for d in interval_list:
                            periods.add(d)
                            quantiles.add(d)
                else:
                    periods.add(ds)
                    quantiles.add(ds)
                    if ds > 1.5 * period_guess:
                        stamp_gaps += 1
                arrivals.add((m.log_time_ns - last_log) * 1e-9)
            while pending and pending[0][0] < m.publish_time_ns:
                pub, value = pending.pop(0)
                _set(_on_pub_clock(pub, st, m.publish_time_ns), value)
            last_stamp, last_log, last_pub = st, m.log_time_ns, m.publish_time_ns
            t = ((st - first_stamp) if stamps_ok else (m.log_time_ns - first_log)) * 1e-9
            v = _axis_value(p, axis)
            if rest is None:
                rest = v
                origin["value"] = v
            y = v - rest
            env_y.add(t, y)
            steps.sample(t, y)
            if steps.setpoint is not None:
                track.add(steps.setpoint - y)
        elif role == "force_command":
            vals = _values(msg)
            if not all(math.isfinite(x) for x in vals):
                nonfinite += 1
                continue
            while len(forces) < len(vals):
                forces.append(Held())
            since = log_s - cmd_last if cmd_last is not None else 0.0
            for held, x in zip(forces, vals):
                held.add(x, since)
            if cmd_first is None:
                cmd_first = log_s
            cmd_last = log_s
            if vals:
                env_f.add(_clock(m.log_time_ns), vals[0])
        elif role == "setpoint":
            value = _number(msg)
            if not math.isfinite(value):
                notes.append(f"non-finite setpoint at log time {m.log_time_ns} ns ignored")
                continue
            if m.publish_time_ns and last_pub:
                # dated by when it was published: a recorder that takes it from its queue
                # before samples published earlier would otherwise date it too early
                pending.append((m.publish_time_ns, value))
            else:
                _set(_clock(m.log_time_ns), value)
        elif role == "diagnostics":
            diag.add(_clock(m.log_time_ns), _diag.read(msg))
    for pub, value in pending:
        _set(_on_pub_clock(pub), value)
    steps.close(None)
    if "point_c" in roles and pc_n == 0:
        notes.append(f"{roles['point_c']} holds no message")

    # ---------------------------------------------------------------- figures of the run
    span_stamp = ((last_stamp - first_stamp) * 1e-9 if pc_n > 1 and stamps_ok else None)
    span_log = (last_log - first_log) * 1e-9 if pc_n > 1 else None
    if periods.n == 0 and interval_list:
        for d in interval_list:
            periods.add(d)
            quantiles.add(d)
    if clock_restarts:
        notes.append(f"the device's clock went back {clock_restarts} time(s) (a ~/reset in "
                     "simulated time, or a restart); the samples are kept in order on one "
                     "time line")
    timing = {
        "time_origin": ("the first point-C sample (stamp "
                        f"{first_stamp} ns, log time {first_log} ns)" if pc_n else None),
        "point_c_samples": pc_n,
        "clock_restarts": clock_restarts,
        "sample_clock": "header stamps" if stamps_ok else "log times (stamps do not advance)",
        "period_nominal": (float(np.median(interval_list[:20])) if interval_list else None),
        "period_mean": periods.mean if periods.n else None,
        "period_jitter_std": periods.std if periods.n > 1 else None,
        "period_min": periods.lo if periods.n else None,
        "period_max": periods.hi if periods.n else None,
        "period_quantiles": {f"p{q * 100:g}": quantiles.quantile(q)
                             for q in (0.01, 0.5, 0.99, 0.999)} if periods.n else None,
        "gaps": stamp_gaps,
        "arrival_jitter_std": arrivals.std if arrivals.n > 1 else None,
        "arrival_max": arrivals.hi if arrivals.n else None,
        "stamp_span_over_log_span": (span_stamp / span_log if span_stamp and span_log
                                     else None),
        "real_time_factor_reported": ({"mean": diag.rtf.mean, "min": diag.rtf.lo,
                                       "reports": diag.rtf.n} if diag.rtf.n else None),
        "overruns": diag.counters.get("overruns"),
        "step_mode": diag.step_mode,
        "late_commands": diag.counters.get("late_commands"),
        "max_step_period": diag.max_period if math.isfinite(diag.max_period) else None,
        "cpu_per_step": diag.cpu.mean if diag.cpu.n else None,
    }
    duration = (end_s - cmd_first) if cmd_first is not None else None
    for held in forces:                          # the last command, held to the end
        if held.last is not None:
            held.sq_time += held.last * held.last * (end_s - cmd_last)
    names = list(model.actuator_names) if model is not None else []
    effort = {"commands": forces[0].stats.n if forces else 0,
              "non_finite_commands": nonfinite,
              "actuators": [{"name": names[i] if i < len(names) else f"actuator_{i}",
                             "rms": (math.sqrt(h.sq_time / duration) if duration
                                     else h.stats.rms),
                             "rms_of_commands": h.stats.rms, "peak": h.stats.peak,
                             "min": h.stats.lo, "max": h.stats.hi,
                             "total_variation": h.variation,
                             "variation_per_second": (h.variation / duration if duration
                                                      else None)}
                            for i, h in enumerate(forces)]}
    tracking = {"samples": track.n, "rms_error": track.rms if track.n else None,
                "max_error": track.peak if track.n else None,
                "repeated_setpoints": steps.ignored}
    device = {"diagnostics_messages": diag.count,
              "peak_stress_ratio": (diag.peak_since_reset
                                    if math.isfinite(diag.peak_since_reset) else
                                    (max(diag.hinge_peak.values()) if diag.hinge_peak
                                     else None)),
              "hinge_peak_stress_ratio": diag.hinge_peak,
              "yielded": diag.yielded,
              "saturation_events": diag.counters.get("device_saturation_events"),
              "refused_commands": diag.counters.get("device_refused_commands"),
              "worst_level": {k: ("OK", "WARN", "ERROR", "STALE")[min(v, 3)]
                              for k, v in diag.levels.items()}}
    if diag.count == 0:
        notes.append("no diagnostics recorded: stress, saturations, refused commands and "
                     "the real-time factor are unknown (re-simulate for the stress)")
    controller = {"refused_setpoints": diag.counters.get("controller_refused_setpoints"),
                  "saturation_events": diag.counters.get("controller_saturation_events"),
                  "last_report": diag.controller or None}
    topics = {role: name for role, name in roles.items()}
    lost = {t: summary.topics[t].count - read.get(t, 0) for t in wanted
            if summary.topics[t].count > read.get(t, 0)}
    damage = [p for p in reader.problems if p not in summary.problems]
    damage += [f"{t}: {n} of {summary.topics[t].count} message(s) lost (damaged chunks "
               f"skipped); the figures leave them out" for t, n in lost.items()]
    result = Analysis(
        path=where, summary=_summary_dict(summary), topics=topics, axis=f"{ctrl_name}.{axis}",
        origin=origin, steps=steps.done, tracking=tracking, effort=effort, device=device,
        controller=controller, timing=timing, truncated=summary.truncated,
        problems=([summary.problem] if summary.problem else []) + list(summary.problems)
        + damage, notes=notes + [f"model: {model_note}"],
        lost_messages=lost, damaged=bool(damage))
    result.series = {"y": env_y.arrays(), "force": env_f.arrays(),
                     "setpoint": np.array(env_sp).reshape(-1, 2),
                     "stress": np.array(diag.stress_series).reshape(-1, 2),
                     "y_bin_width": env_y.width}
    if summary.truncated:
        result.notes.append("the recording was cut: everything up to its last complete "
                            "chunk was analysed")

    if identify or resimulate:
        _grid_work(result, path, model, meta, identify, order, frequency_hint, resimulate)
    return result




def _summary_dict(s) -> dict:
    return {"files": [str(p) for p in s.files], "messages": s.message_count,
            "duration": s.duration_s, "start_ns": s.start_ns, "end_ns": s.end_ns,
            "ros_distro": s.ros_distro,
            "run_metadata": sorted(s.run_metadata) if s.run_metadata else None,
            "topics": {t.name: {"type": t.type, "count": t.count, "rate_hz": t.rate_hz}
                       for t in s.topics.values()}}


def _grid_work(result: Analysis, path, model, meta, identify, order, hint, resim) -> None:
    from ..control.compare import compare_with_model
    from ..control.era import frequency_hints, nrmse
    from ..control.era import identify as identify_tf
    from ..control.recorded import load_recording

    topics = result.topics
    if "point_c" not in topics or "force_command" not in topics:
        raise InputError(["--identify/--resimulate need point_c and force_command in the "
                          "recording"], where=str(path))
    data = load_recording(path, force_topic=topics["force_command"],
                          point_topic=topics["point_c"], axis=result.axis.split(".")[1])
    result.extras["data"] = data
    if identify:
        hints, hint_text = frequency_hints(hint, model, data.dt)
        res = identify_tf(data, order, frequency_hint=hints)
        comp = compare_with_model(res, model) if model is not None else None
        result.identification = {"frequency_hint": hint_text, "result": res.to_dict(),
                                 "comparison": comp.to_dict() if comp is not None else None}
        result.extras["identified"] = res
        result.extras["model"] = model
    if resim:
        if model is None:
            raise InputError(["--resimulate: the recording holds no mechanism in its run "
                              "metadata; give one with --mechanism"], where=str(path))
        eng, eng_note = recorded_engine(model, meta)
        F = np.zeros((data.n, eng.modal_input.shape[1]))
        F[:, 0] = data.u - data.rest_force     # the recorded actuator (the first)
        traj = eng.new().run(F, data.dt)
        y_model = traj.outputs[0][:data.n]
        ok = np.isfinite(data.y)
        diff = data.y[ok] - y_model[ok]
        scale = float(np.max(np.abs(data.y[ok]))) if ok.any() else math.nan
        result.resimulation = {
            "engine": eng_note, "samples": int(ok.sum()), "sampling_period": data.dt,
            "rms_difference": float(np.sqrt(np.mean(diff ** 2))) if diff.size else None,
            "max_difference": float(np.max(np.abs(diff))) if diff.size else None,
            "max_difference_of_peak": (float(np.max(np.abs(diff))) / scale
                                       if diff.size and scale > 0 else None),
            "fit_nrmse_percent": nrmse(data.y[ok], y_model[ok]) if diff.size else None,
            "model_peak_stress_ratio": float(np.max(traj.stress)),
            "recorded_peak": scale}
        result.extras["resim"] = (data.t, data.y, y_model)
        result.extras["resim_stress"] = traj.stress[:data.n]
