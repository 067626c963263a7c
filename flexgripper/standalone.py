"""The embedded default: the device, (the controller) and the recorder on the in-process bus.

Same node logic as the ROS nodes (``flexgripper.nodes``), same topic names (namespace
``/gripper``), same message layouts, in simulated time: deterministic and faster than real
time on a machine without ROS. A bag written here and one written by the ROS nodes are
interchangeable.
"""

from __future__ import annotations

import bisect
import math
import time as _time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import interrupts, msgs
from .errors import InputError
from .mechanism import load_model
from .nodes import diag
from .nodes.bus import Bus
from .nodes.device import DeviceNode
from .nodes.params import CONTROLLER_PARAMS, SIM_PARAMS, load_param_file, validate
from .nodes.pose import ControlledAxis
from .nodes.recorder import RecorderNode, run_metadata
from .nodes.topics import CONTROLLER_NODE, NAMESPACE, SIM_NODE, device_topics
from .paths import config_path, resolve_mechanism
from .standalone_tick import SampleTick

__all__ = ["Standalone", "RunLog", "sim_parameters", "controller_parameters"]

# simulated seconds a run must have ahead to hand work to a second process: below, the
# child's first touches of the memory it shares (copied on write) and the re-simulation's
# last batch, which waits for the run's end, cost more than it saves (at 1 kHz: 4 s 25 x
# in one process, 25 x handed off; 6 s 26 x, 31 x; 10 s 30 x, 44 x)
_HAND_OFF = 5.0


def sim_parameters(params_file=None, overrides=None) -> dict:
    """Simulation node parameters: the file's (default config/sim.yaml), then overrides."""
    path = params_file or config_path("sim.yaml")
    values = load_param_file(path, SIM_NODE)
    values.update(overrides or {})
    return validate(values, SIM_PARAMS, where=str(path))


def controller_parameters(params_file=None, overrides=None) -> dict:
    """Controller node parameters: the file's (default config/controller.yaml), then overrides."""
    path = params_file or config_path("controller.yaml")
    values = load_param_file(path, CONTROLLER_NODE)
    values.update(overrides or {})
    return validate(values, CONTROLLER_PARAMS, where=str(path))


def _doubles():
    return field(default_factory=lambda: array("d"))


@dataclass
class RunLog:
    """What the runner keeps of a run for metrics and plots (the bag has everything).

    ``keep``: windows (start, end) [s] whose samples and commands are kept (None: all);
    8 bytes a value (array('d')). Whatever the windows, fixed-size pictures of the whole
    run (``y_picture``, ``force_picture``: min/max/mean bins) and each segment's peak force
    (``segments``: times [s] that split the run) are kept, so memory does not grow with a
    long run's length. Samples taken by numbers (flexgripper.standalone_ledger) are logged
    thousands at a time: the log is whole when ``Standalone.run`` returns (a callback that
    reads it during the run may find the newest samples not there yet)."""

    keep: list | None = None
    segments: list = field(default_factory=list)
    t: array = _doubles()            # point_c stamps [s]
    y: array = _doubles()            # controlled axis displacement [m]
    tm: array = _doubles()           # point_c_measured stamps [s]
    ym: array = _doubles()           # what the sensor reads of it [m]
    cmd_t: array = _doubles()        # force_command arrival [s]
    cmd: array = _doubles()          # force_command data [N], flat: n_act per command
    sp_t: array = _doubles()         # setpoint arrival [s]
    sp: array = _doubles()           # setpoint [m] (as published)
    stress_t: array = _doubles()
    stress: array = _doubles()       # peak stress ratio (diagnostics)
    logs: list = field(default_factory=list)         # (time, node, level, text)

    def __post_init__(self):
        from .analysis.accumulators import Envelope

        self.y_picture, self.force_picture = Envelope(), Envelope()
        self.segment_peak: list = [None] * len(self.segments)     # per actuator [N]
        self.peak_force = None
        merged: list = []                  # the windows sorted, overlaps joined
        for a, b in sorted(self.keep or ()):
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        self._starts, self._ends = [a for a, _ in merged], [b for _, b in merged]
        # the window the last time kept was in (all of time when everything is kept)
        self._in = (-math.inf, math.inf) if self.keep is None else (math.inf, -math.inf)

    def kept(self, t: float) -> bool:
        if self.keep is None:
            return True
        i = bisect.bisect_right(self._starts, t) - 1
        if i >= 0 and t <= self._ends[i]:
            self._in = (self._starts[i], self._ends[i])
            return True
        return False

    def sample(self, t: float, y: float) -> None:
        self.y_picture.add(t, y)
        if self._in[0] <= t <= self._in[1] or self.kept(t):   # (the window of the last)
            self.t.append(t)
            self.y.append(y)

    def measured(self, t: float, y: float) -> None:
        if self._in[0] <= t <= self._in[1] or self.kept(t):
            self.tm.append(t)
            self.ym.append(y)

    def command(self, t: float, values) -> None:
        self.force_picture.add(t, values[0])
        i = bisect.bisect_right(self.segments, t) - 1
        if i >= 0:
            if self.segment_peak[i] is None:
                self.segment_peak[i] = list(values)
            else:
                _raise_to(self.segment_peak[i], values)
        if self.peak_force is None:
            self.peak_force = list(values)
        else:
            _raise_to(self.peak_force, values)
        if self._in[0] <= t <= self._in[1] or self.kept(t):
            self.cmd_t.append(t)
            self.cmd.extend(values)

    # a stretch at a time (flexgripper.standalone_ledger): what sample, measured and
    # command of each in turn keep, to the bit
    def samples(self, t, y) -> None:
        """:meth:`sample` of each (t [s], y [m]) of two float arrays."""
        self.y_picture.extend(t, y)
        self._keep_all(t, (self.t, t), (self.y, y))

    def measured_many(self, t, y) -> None:
        """:meth:`measured` of each (t, y)."""
        self._keep_all(t, (self.tm, t), (self.ym, y))

    def commands(self, t, values) -> None:
        """:meth:`command` of each (t [s], values (n, n_act) [N]), finite values only."""
        if not len(t):
            return
        self.force_picture.extend(t, values[:, 0])
        if self.segments:
            seg = np.searchsorted(self.segments, t, side="right") - 1
            for i in np.unique(seg[seg >= 0]).tolist():
                self.segment_peak[i] = _raised(self.segment_peak[i], values[seg == i])
        self.peak_force = _raised(self.peak_force, values)
        self._keep_all(t, (self.cmd_t, t), (self.cmd, values))

    def _keep_all(self, t, *pairs) -> None:
        """Each array of ``pairs`` (log, values) extended by the values whose time is in
        a window (all with no windows)."""
        if self.keep is not None:
            i = np.searchsorted(self._starts, t, side="right") - 1
            ends = np.asarray(self._ends + [-math.inf])        # (i = -1: before them all)
            mask = (i >= 0) & (t <= ends[i])
            pairs = [(log, v[mask]) for log, v in pairs]
        for log, v in pairs:
            log.frombytes(np.ascontiguousarray(v, dtype=np.float64).tobytes())

    def arrays(self):
        """numpy views of the kept log, no copy (drop them before running further: an
        array that lends its buffer cannot grow)."""
        out = {k: np.frombuffer(v, dtype=float) if len(v) else np.empty(0)
               for k, v in self.__dict__.items() if isinstance(v, array)}
        n = len(self.cmd_t)
        out["cmd"] = out["cmd"].reshape(n, -1) if n else np.empty((0, 1))
        return out


def _raised(peaks: list | None, values) -> list:
    """The per-actuator peaks after rows ``values`` (n, n_act) in turn, as :func:`_raise_to`
    raises them (a strictly greater value; the first of equal ones: argmax)."""
    top = values[np.argmax(values, axis=0), np.arange(values.shape[1])].tolist()
    if peaks is None:
        return top
    _raise_to(peaks, top)
    return peaks


def _raise_to(peaks: list, values) -> None:
    """peaks[j] = max(peaks[j], values[j]), in place."""
    for j, v in enumerate(values):
        if v > peaks[j]:
            peaks[j] = v


class Standalone:
    """Build the nodes on a bus; ``command_at``/``setpoint_at`` schedule inputs; ``run``."""

    def __init__(self, mechanism=None, params: dict | None = None, record=None,
                 overwrite=False, extra_metadata: dict | None = None,
                 controller: dict | None = None, plant=None, log: RunLog | None = None,
                 contact: bool = False, offload: bool | None = None):
        """``controller``: controller node parameters (closed loop); ``plant``: its
        transfer function (default: loaded from the parameters' tf_file); ``log``: what
        to keep of the run (default: everything); ``contact``: record the object's and
        the jaws' contact topics too (a grasp); ``offload``: hand the recording and the
        re-simulation (:meth:`resimulate`) to a second process (None: when the machine
        has two CPUs for it, fork exists, and a run of _HAND_OFF or more goes by numbers
        -- flexgripper.standalone_offload; the files are the same either way; while that
        process lives, BLAS here runs on one thread)."""
        self.params = params if params is not None else sim_parameters()
        self.mechanism_path = resolve_mechanism(mechanism or self.params["mechanism"] or
                                                "gripper")
        self.model = load_model(self.mechanism_path)
        self.bus = Bus()
        self.log = RunLog() if log is None else log
        self.command_listeners = []        # f(time [s], inputs): every input applied (N, or V)
        self.device = DeviceNode(self.model, self.params, msgs,
                                 log=lambda lvl, txt: self._log(SIM_NODE, lvl, txt),
                                 clock_mode="external")
        node = self.bus.node(SIM_NODE, NAMESPACE)
        self.sim_node = node
        if self.device.driver is not None:  # the forces as the driver holds them, when
            self.device.on_applied.append(self._on_applied)   # it holds them
        node.subscribe("force_command",
                       lambda m: self.device.on_force_command(m, self.bus.now_ns))
        node.subscribe("joint_command",
                       lambda m: self.device.on_joint_command(m, self.bus.now_ns))
        node.subscribe("voltage_command",
                       lambda m: self.device.on_voltage_command(m, self.bus.now_ns))
        self.bus.timer(int(round(1e9 / self.params["publish_rate"])),
                       lambda now: self.sampler.tick(now),
                       batch=lambda *stretch: self.sampler.batch(*stretch))
        if self.params["marker_rate"] > 0:
            node.timer(self.params["marker_rate"], lambda now: self.sampler.markers(now))
        node.timer(self.params["diagnostics_rate"],
                   lambda now: node.publish_all(self.device.diagnostics(now)))
        node.service("~/reset", lambda *_: self._reset(node))
        grip = self.device.grip
        if grip is not None:                 # an object between the jaws
            node.service("~/place_object", lambda *_: grip.on_place())
            node.service("~/release_object", lambda *_: grip.on_release())
            node.service("~/remove_object", lambda *_: grip.on_remove())
            node.subscribe("object_pull", grip.on_pull)
        self.command_node = self.bus.node("command_script", NAMESPACE)
        self.controller = None
        if controller is not None:
            self._add_controller(controller, plant)
        self.recorder = None
        if record is not None:
            topics = [node.resolve(n) for n in device_topics(
                [j.name for j in self.model.spec.jaws] if contact else None)]
            extra = dict(extra_metadata or {})
            if self.controller is not None:
                extra["controller_parameters"] = controller
                extra["controller_design"] = self.controller.design.to_dict()
            meta = run_metadata(self.model.spec.source_text, self.params,
                                mechanism_path=str(self.mechanism_path), mode="standalone",
                                **extra)
            self.recorder = RecorderNode(record, topics, meta, overwrite=overwrite)
            self.bus.listen(self.recorder.on_message, topics=self.recorder.topics)
        self.controlled = ControlledAxis.of(self.model.spec)
        self._n_act = len(self.model.actuator_names)
        for topic, take in self._collectors().items():   # each only on its own topic
            self.bus.listen(take, topics=[topic])
        node.publish_all(self.device.description(str(self.mechanism_path)))
        self.sampler = SampleTick(self)    # (after the run's own wiring: any more is a user's)
        self.wall_time = 0.0
        self.between = None                # the re-simulation between the samples, if any
        self.offload, self._offload = offload, None

    def _reset(self, node) -> tuple:
        """``~/reset``: the device back at rest, and its diagnostics at once (the reset, in a
        recording)."""
        result = self.device.on_reset()
        node.publish_all(self.device.diagnostics(self.bus.now_ns))
        return result

    def _add_controller(self, params: dict, plant) -> None:
        from .control.identified import load_identified
        from .nodes.controller import ControllerNode, check_transfer_function

        if plant is None:
            tf_path = params["tf_file"] or config_path("identified_tf.yaml")
            ident = load_identified(tf_path)
            for warning in check_transfer_function(self.model, ident, tf_path):
                self._log(CONTROLLER_NODE, "warn", warning)
            plant = ident.tf
        if self.model.stacks and params["command_topic"] == "force_command":
            params = dict(params, command_topic="voltage_command")   # (the default's)
        self.controller = ControllerNode(self.model, plant, params, msgs,
                                         log=lambda lvl, txt: self._log(CONTROLLER_NODE, lvl,
                                                                        txt))
        c = self.controller
        node = self.bus.node(CONTROLLER_NODE, NAMESPACE)
        self.controller_node = node
        node.subscribe("setpoint", c.on_setpoint)
        node.subscribe(params["feedback"],
                       lambda m: node.publish_all(c.on_point_c(m, self.bus.now_ns)))
        if params["trigger"] == "timer":
            node.timer(params["control_rate"], lambda now: node.publish_all(c.on_timer(now)))
        node.timer(params["diagnostics_rate"], lambda now: node.publish_all(c.diagnostics(now)))

    def resimulate(self, between) -> None:
        """Re-simulate between the samples as the run goes: ``between`` (a
        :class:`~flexgripper.analysis.resim.BetweenSamples`) takes every command applied.
        Read :attr:`between` for its result after the run: a run that hands the work to a
        second process puts the remote one there."""
        self.between = between
        self.command_listeners.append(between.add)

    def _hand_off(self, duration: float) -> None:
        """Give the recording and the re-simulation to a second process now, if a run of
        ``duration`` [s] more is to (see ``offload``)."""
        if self._offload is not None or self.offload is False or \
                (self.recorder is None and self.between is None):
            return
        if self.offload is None and (      # (before any import: a short run's time counts)
                duration < _HAND_OFF or not self.sampler.numeric() or
                (self.recorder is not None and not self.sampler.targets())):
            return
        from . import offload as _offload

        if not _offload.available():
            return
        from .standalone_offload import hand_off

        self._offload = hand_off(self)
        if self._offload is None:          # (the system refused: one process from now on)
            self.offload = False

    def _log(self, node, level, text):
        self.log.logs.append((self.bus.now_ns * 1e-9, node, level, text))

    def _collectors(self) -> dict:
        """What the run's log takes from each topic: topic -> f(topic, msg, now_ns)."""
        name = self.sim_node.resolve
        return {name("point_c"): self._on_point_c,
                name("point_c_measured"): lambda _, m, now: self._logged().measured(
                    msgs.to_ns(m.header.stamp) * 1e-9, self.controlled.displacement(m.pose)),
                name("force_command"): lambda _, m, now: self._on_command(m.data, now),
                name("joint_command"): lambda _, m, now: self._on_command(m.effort, now),
                name("voltage_command"): lambda _, m, now: self._on_command(m.data, now),
                name("setpoint"): self._on_setpoint, name("diagnostics"): self._on_diagnostics}

    def _logged(self) -> RunLog:
        """The run's log, with the samples the sampler's ledger keeps logged first (they
        came before what is logged now)."""
        ledger = self.sampler.ledger
        if ledger is not None:
            ledger.flush_log()
        return self.log

    def _on_point_c(self, topic, msg, now_ns) -> None:
        self._logged().sample(msgs.to_ns(msg.header.stamp) * 1e-9,
                              self.controlled.displacement(msg.pose))

    def _on_command(self, vals, now_ns) -> None:
        if len(vals) == self._n_act and all(map(math.isfinite, vals)):  # (others: refused)
            t = now_ns * 1e-9
            self._logged().command(t, vals)
            if self.device.driver is None:  # (else: _on_applied)
                for f in self.command_listeners:
                    f(t, vals)

    def _on_applied(self, t: float, forces) -> None:
        for f in self.command_listeners:
            f(t, forces)

    def _on_setpoint(self, topic, msg, now_ns) -> None:
        self.log.sp_t.append(now_ns * 1e-9)
        self.log.sp.append(msg.data)

    def _on_diagnostics(self, topic, msg, now_ns) -> None:
        for st, values, _ in diag.read(msg):
            if diag.part(st) == diag.STRESS and diag.PEAK_SINCE_RESET in values:
                self.log.stress_t.append(now_ns * 1e-9)
                self.log.stress.append(diag.number(values, diag.PEAK_SINCE_RESET))

    # -- inputs ---------------------------------------------------------------------
    def command_at(self, time_s: float, forces) -> None:
        """Publish a force command on /gripper/force_command at ``time_s`` (a device of
        piezo stacks: voltages on /gripper/voltage_command)."""
        f = [float(v) for v in np.atleast_1d(forces)]
        topic = "voltage_command" if self.model.stacks else "force_command"

        def send(now):
            m = msgs.Float64MultiArray()
            m.data = f
            self.command_node.publish(topic, m)
        self.bus.at(int(round(time_s * 1e9)), send)

    def setpoint_at(self, time_s: float, value: float) -> None:
        """Publish a setpoint [m] on /gripper/setpoint at ``time_s``."""
        def send(now):
            m = msgs.Float64()
            m.data = float(value)
            self.command_node.publish("setpoint", m)
        self.bus.at(int(round(time_s * 1e9)), send)

    # -- run ------------------------------------------------------------------------
    def run(self, duration: float, progress=None) -> RunLog:
        if not (np.isfinite(duration) and duration > 0):
            raise InputError([f"duration: must be a finite time > 0 [s], got {duration}"])
        t0 = _time.perf_counter()
        self._hand_off(duration - self.bus.now_ns * 1e-9)
        end = int(round(duration * 1e9))
        chunk = int(1e9 * min(max(0.05, duration / 100), 0.25))   # progress, signals
        try:
            now = self.bus.now_ns
            with interrupts.deferred():    # Ctrl-C/SIGTERM stop between stretches
                while now < end:
                    now = min(end, now + chunk)
                    self.bus.run_until(now)
                    if progress is not None:
                        progress(now * 1e-9, duration)
                    interrupts.check()
            # a last report at the end, so that the recording holds the run's final stress,
            # counters and real-time factor however short it was against the 1 Hz rate
            self.sim_node.publish_all(self.device.diagnostics(self.bus.now_ns))
            if self.controller is not None:
                self.controller_node.publish_all(self.controller.diagnostics(self.bus.now_ns))
            if self._offload is not None:  # what the run recorded is in the other process
                self._offload.send()       # when it returns (a failure there raised here)
        finally:                           # the log holds every sample that ran
            self._logged()
            self.wall_time += _time.perf_counter() - t0
        return self.log

    def close(self) -> None:
        """Finish the bag (summary, index, final metadata.yaml): what the bus carries after
        it is not recorded."""
        if self.recorder is not None:
            self.bus.unlisten(self.recorder.on_message)
            self.recorder.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def bag_path(self) -> Path | None:
        return None if self.recorder is None else Path(self.recorder.path)
