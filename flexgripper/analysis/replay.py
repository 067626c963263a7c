"""Analysis of a recorded run (``flexgripper analyze``): any ROS 2 MCAP holding our topics.

One streaming pass over the recording (one chunk in memory at a time, fixed-size buffers):
a handler per topic feeds the accumulators of :mod:`flexgripper.analysis.passes`, and
their reports make the :class:`Analysis`:

- every setpoint change (``setpoint``): rise time, overshoot, 2 % settling time and
  steady-state error of point C (``point_c``, along the mechanism's controlled axis, as a
  displacement from its rest position), by :func:`flexgripper.analysis.step_metrics`; the
  window of a step runs to the next change, at most ``step_window`` seconds;
- over the run: tracking error (setpoint - point C) RMS and peak after the first setpoint;
  control effort (``force_command``, or a stack's ``voltage_command``: RMS over time of
  the command held between commands, peak, total variation per second, count, non-finite
  commands); from ``diagnostics``: peak stress ratio (per hinge, and the device's peak
  since reset, which includes the instants between samples), saturations,
  refused commands and setpoints, the real-time factor and timer overruns the device
  reports; timing of the device from point C's header stamps (period, jitter, gaps) and of
  the transport from the log times (arrival jitter);
- plot series: min/max/mean envelopes of fixed size (:class:`Envelope`).

The clock is the recording's timeline (:mod:`flexgripper.recording.timeline`, the rules
identification places the force by): point C's header stamp (its sample instant) while
the stamps advance with the samples, else its log time; a force command or diagnostics
report at its log time, a setpoint (a Float64, no header) at its publish time -- the
recorder may take messages from its queues out of order, so log times can date it several
samples early -- each placed on point C's clock between the samples logged (published)
just before and just after it.

``identify`` and ``resimulate`` (:mod:`.gridded`) work on point C and the force on a
uniform grid (:func:`flexgripper.control.identification.load_recording`: 24 bytes per
sample, 86 MB for an hour at 1 kHz -- the only part that grows with the file).
Re-simulation feeds the recorded force, held as the device holds it, to the model stored
in the recording's run metadata (or a given one), with the engine settings the device ran
with, and compares.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..mechanism.description import AXES
from ..nodes import diag as _diag
from ..nodes.pose import ControlledAxis, axis_value
from ..nodes.topics import TOPICS
from .accumulators import Envelope, Stats
from .grasp import GraspMetrics, is_contact_topic
from ..recording.decoding import Pose, as_pose, command_values, fast_decoders
from ..recording.timeline import MAX_WAITING, REPORT_LAG, Clock
from .gridded import grid_work, recorded_engine, recorded_model
from .passes import Diagnostics, Effort, PointC, Setpoints, Steps

__all__ = ["ROLES", "Analysis", "Envelope", "analyze", "find_topics", "recorded_model",
           "recorded_engine"]

#: role -> the ROS type our nodes publish it with (joint_command: stamped force commands)
ROLES = {name: TOPICS[name][0] for name in ("point_c", "force_command", "joint_command",
                                            "voltage_command", "setpoint", "diagnostics",
                                            "joint_states", "point_c_measured")}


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
    for other in ("joint_command", "voltage_command"):
        topic = roles.pop(other, None)        # the commands came stamped, or in volts
        if topic is not None and summary.topics[topic].count and not (
                "force_command" in roles and summary.topics[roles["force_command"]].count):
            roles["force_command"] = topic
    return roles, notes


def _controlled(model) -> tuple[str, str]:
    if model is not None:
        name, axis = model.spec.controlled_output
        return name, AXES[axis]
    return "C", "x"


def _axis_value(p: Pose, axis: int) -> float:
    return axis_value(p.x, p.y, p.qz, p.qw, axis)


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
    steps: list                # StepRow per setpoint change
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
    grasp: dict | None = None      # from contact_<jaw> topics (analysis/grasp.py)
    lost_messages: dict = field(default_factory=dict)   # topic -> messages lost to damage
    damaged: bool = False          # chunks were corrupt: the figures miss what they held
    series: dict = field(default_factory=dict, repr=False)      # for the plots
    extras: dict = field(default_factory=dict, repr=False)      # TF, arrays of resim

    def to_dict(self) -> dict:
        keys = ("path", "summary", "topics", "axis", "origin", "steps", "tracking", "effort",
                "device", "controller", "timing", "truncated", "damaged", "lost_messages",
                "problems", "notes", "identification", "resimulation", "grasp")
        from ..control.identified import plain

        out = {k: getattr(self, k) for k in keys}
        out["steps"] = [dict(r) for r in self.steps]
        return plain(out, finite=True)


# ------------------------------------------------------------------------------- the pass

class _Pass:
    """The one pass: a handler per role feeds the accumulators (analysis/passes.py);
    ``report`` gathers their parts into the Analysis."""

    def __init__(self, summary, roles, model, rest, origin, notes, window, band):
        self.roles, self.model, self.rest, self.origin, self.notes = (roles, model, rest,
                                                                       origin, notes)
        self.axis = AXES.index(_controlled(model)[1])      # read off every sample
        self.log0 = summary.start_ns or 0
        self.clock = Clock(self.log0, samples="point_c" in roles)
        self.timing = PointC(self.clock)
        self.steps = Steps(window, band)
        self.setpoints = Setpoints(self.steps, self.clock)
        self.effort = Effort()
        self.diag = Diagnostics()
        self.track = Stats()
        self.env_y = Envelope()
        self.nonfinite = 0             # point-C samples whose value is not finite
        self.end_s = None

    def _seen(self, m) -> float:
        log_s = (m.log_time_ns - self.log0) * 1e-9      # relative: float64 keeps the ns
        self.end_s = log_s if self.end_s is None else max(self.end_s, log_s)
        return log_s

    def point_c(self, m) -> None:
        self._seen(m)
        p = as_pose(m.msg)
        t = self.timing.sample(p.stamp_ns, m.log_time_ns, m.publish_time_ns)
        v = _axis_value(p, self.axis)
        if not math.isfinite(v):       # on the clock, but out of the figures
            self.nonfinite += 1
            return
        if self.rest is None:
            self.rest = self.origin["value"] = v
        y = v - self.rest
        self.env_y.add(t, y)
        self.steps.sample(t, y)
        if self.steps.setpoint is not None:
            self.track.add(self.steps.setpoint - y)

    def force_command(self, m) -> None:
        values = command_values(m.msg)[0] or ()
        self.clock.at_log(m.log_time_ns, self._command, (self._seen(m), values))

    def _command(self, t: float, seen) -> None:
        self.effort.add(seen[0], t, seen[1])

    def setpoint(self, m) -> None:
        self._seen(m)
        value = _number(m.msg)
        if not math.isfinite(value):
            self.notes.append(f"non-finite setpoint at log time {m.log_time_ns} ns ignored")
            return
        self.setpoints.add(m.log_time_ns, m.publish_time_ns, value)

    def diagnostics(self, m) -> None:
        self._seen(m)
        self.clock.at_log(m.log_time_ns, self._diagnostics, _diag.read(m.msg))

    def _diagnostics(self, t: float, statuses) -> None:
        """A device's report (published at once after each reset): a reset ends the step
        in progress after the newest sample before it (or at the report, without stamps)."""
        self.diag.add(t, statuses)
        for stamp in self.diag.new_resets:
            t_reset = None if stamp is None else self.clock.instant_of_stamp(stamp)
            period = self.clock.period or self.clock.interval or 0.0
            lag = REPORT_LAG * period + 1e-6         # (the timeline's rule: a queue may
            if t_reset is None or not t - lag <= t_reset <= t + lag:   # reorder them)
                t_reset = t
            self.steps.reset(t_reset)
        self.diag.new_resets.clear()

    # -- the report -------------------------------------------------------------------
    def report(self, where, reader, summary, wanted, read, ctrl_name, axis, model_note):
        self.clock.close()
        self.setpoints.close()
        notes = self.notes
        if "point_c" in self.roles and self.clock.n == 0:
            notes.append(f"{self.roles['point_c']} holds no message")
        if self.clock.early:
            notes.append(f"{self.clock.early} command(s) or setpoint(s) came more than "
                         f"{MAX_WAITING} events after the last point-C sample and were "
                         "dated from it, at the recorder's pace (the samples stopped)")
        if self.nonfinite:
            notes.append(f"{self.nonfinite} of {self.clock.n} point-C sample(s) in "
                         f"{self.roles['point_c']} with a non-finite {ctrl_name}.{axis}: "
                         "left out of the step metrics, the tracking error and the plots")
        if self.clock.restarts:
            notes.append(f"the device's clock went back {self.clock.restarts} time(s) (a "
                         "~/reset in simulated time, or a restart); the samples are kept in "
                         "order on one time line")
        if self.diag.count == 0:
            notes.append("no diagnostics recorded: stress, saturations, refused commands "
                         "and the real-time factor are unknown (re-simulate for the stress)")
        names = list(self.model.actuator_names) if self.model is not None else []
        lost = {t: summary.topics[t].count - read.get(t, 0) for t in wanted
                if summary.topics[t].count > read.get(t, 0)}
        damage = [p for p in reader.problems if p not in summary.problems]
        damage += [f"{t}: {n} of {summary.topics[t].count} message(s) lost (damaged chunks "
                   f"skipped); the figures leave them out" for t, n in lost.items()]
        result = Analysis(
            path=where, summary=_summary_dict(summary), topics=dict(self.roles),
            axis=f"{ctrl_name}.{axis}", origin=self.origin, steps=self.steps.done,
            tracking={"samples": self.track.n,
                      "rms_error": self.track.rms if self.track.n else None,
                      "max_error": self.track.peak if self.track.n else None,
                      "repeated_setpoints": self.steps.ignored},
            effort=self.effort.report(self.end_s, names), device=self.diag.device_report(),
            controller=self.diag.controller_report(),
            timing={**self.timing.report(), **self.diag.timing_report()},
            truncated=summary.truncated,
            problems=([summary.problem] if summary.problem else []) + list(summary.problems)
            + damage, notes=notes + [f"model: {model_note}"],
            lost_messages=lost, damaged=bool(damage) or reader.metadata_damaged)
        result.series = {"y": self.env_y.arrays(), "force": self.effort.envelope.arrays(),
                         "setpoint": np.array(self.setpoints.series).reshape(-1, 2),
                         "stress": np.array(self.diag.stress_series).reshape(-1, 2),
                         "y_bin_width": self.env_y.width}
        if summary.truncated:
            result.notes.append("the recording was cut: everything up to its last complete "
                                "chunk was analysed")
        return result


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
    roles, notes = _roles(summary, namespace, where)
    meta = summary.run_metadata
    model, model_note = _model(meta, mechanism, where)
    ctrl_name, axis = _controlled(model)
    rest = None
    if model is not None:
        rest = ControlledAxis.of(model.spec).rest
        origin = {"source": f"rest position of {ctrl_name} in the model", "value": rest}
    else:
        origin = {"source": "the first point-C sample (the device assumed at rest)",
                  "value": None}

    p = _Pass(summary, roles, model, rest, origin, notes, float(step_window), float(band))
    try:
        cp = json.loads((meta or {}).get("controller_parameters") or "{}")
        p.steps.initial = float(cp.get("initial_setpoint", 0.0))
    except (TypeError, ValueError, AttributeError):
        pass
    grasp = GraspMetrics()
    handlers, role_of, wanted, contacts = _dispatch(p, grasp, summary, roles)
    read: dict = {}                # messages read per topic, against the index's counts
    for m in reader.messages(wanted + contacts, fast=fast_decoders()):
        read[m.topic] = read.get(m.topic, 0) + 1
        handlers[role_of[m.topic]](m)
    result = p.report(where, reader, summary, wanted, read, ctrl_name, axis, model_note)
    result.grasp = grasp.report()
    if identify or resimulate:
        grid_work(result, path, model, meta, identify, order, frequency_hint, resimulate)
    return result


def _roles(summary, namespace, where: str) -> tuple:
    """(role -> topic, notes) of a recording's topics; InputError if none is flexgripper's."""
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
    _refuse_nothing(summary, roles, where)
    ours = {n.rsplit("/", 1)[-1] for n in TOPICS}
    other = [t for t in summary.topics if t not in roles.values()]
    unknown = [t for t in other if t.rsplit("/", 1)[-1] not in ours
               and not is_contact_topic(t, summary.topics[t].type)]
    if unknown:
        notes.append(f"unknown topics, not analysed: {', '.join(unknown)}")
    return roles, notes


def _refuse_nothing(summary, roles: dict, where: str) -> None:
    """InputError when neither point C (nor its measurement) nor a force command holds a
    message: there is nothing to analyse."""
    data = ("point_c", "point_c_measured", "force_command")
    if any(summary.topics[roles[r]].count for r in data if r in roles):
        return
    named = [roles.get(r, f".../{r}") for r in data]
    held = [f"{t.name} {t.count}" for t in summary.topics.values() if t.count]
    why = f"; the recording is damaged: {summary.problem}" if summary.problem else ""
    raise InputError([f"nothing to analyse: {', '.join(named)} hold no message "
                      f"(the recording holds {sum(t.count for t in summary.topics.values())} "
                      f"message(s) in all{': ' + ', '.join(held) if held else ''}){why}"],
                     where=where)


def _model(meta, mechanism, where: str) -> tuple:
    """(model or None, where it came from): the given mechanism, else the recorded one."""
    if mechanism is None:
        return recorded_model(meta, where)
    from ..mechanism import load_model
    from ..paths import resolve_mechanism

    return load_model(resolve_mechanism(mechanism)), f"given: {mechanism}"


def _dispatch(p, grasp, summary, roles) -> tuple:
    """(handler per role, role per topic, the pass's topics, the grasp's topics): who
    takes each message read."""
    handlers = {"point_c": p.point_c, "force_command": p.force_command,
                "setpoint": p.setpoint, "diagnostics": p.diagnostics}
    wanted = [roles[r] for r in handlers if r in roles]
    role_of = {v: k for k, v in roles.items()}
    contacts = [t.name for t in summary.topics.values() if is_contact_topic(t.name, t.type)]
    for name in contacts:
        role_of[name] = name
        handlers[name] = lambda m: grasp.add(m.topic, m.msg)
    pulls = [t.name for t in summary.topics.values()
             if t.name.rsplit("/", 1)[-1] == "object_pull" and t.type == TOPICS[
                 "object_pull"][0]] if contacts else []
    for name in pulls:
        role_of[name] = name
        handlers[name] = lambda m: grasp.pull(m.msg)
    return handlers, role_of, wanted, contacts + pulls


def _summary_dict(s) -> dict:
    return {"files": [str(p) for p in s.files], "messages": s.message_count,
            "duration": s.duration_s, "start_ns": s.start_ns, "end_ns": s.end_ns,
            "ros_distro": s.ros_distro,
            "run_metadata": sorted(s.run_metadata) if s.run_metadata else None,
            "topics": {t.name: {"type": t.type, "count": t.count, "rate_hz": t.rate_hz}
                       for t in s.topics.values()}}
