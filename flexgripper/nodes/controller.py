"""The controller's node logic: setpoint and point C in, force command out.

Transport-independent like ``device.DeviceNode``: ``flexgripper.ros.controller_node`` and
the standalone runner call :meth:`on_setpoint`, :meth:`on_point_c`, :meth:`on_timer` (at
``control_rate``, when ``trigger`` is ``timer``) and :meth:`diagnostics`, and publish what
they return.

``trigger`` (default ``point_c``): a control step for every point-C sample, the command sent
in reply to it -- the loop is the sampled-data loop the design assumes, in step with the
device whatever its timer does. With ``timer``, the node's own timer samples the latest
point C: on a loaded machine the two timers drift in phase and add up to a period of delay
(and a sample may be used twice or skipped), which at 1 kHz is beyond the loop's delay
margin (34 deg at 65 Hz: 1.4 ms).

The controller is designed at start-up from the identified transfer function
(``tf_file``) for the control period (see ``flexgripper.control.controller``). The mechanism
file gives what the transfer function does not: the rest position of point C (point_c is a
pose; the setpoint a displacement from rest), the actuator's force limits and the yield
force. A setpoint whose static force (setpoint / static gain) lies outside the actuator's
limits or above ``yield_fraction`` of the yield force is refused with a log line, and the
previous setpoint stays.
"""

from __future__ import annotations

import math
from array import array
from collections import deque

from ..control.controller import design_controller, design_pid
from ..control.delays import DELAY_SCAN
from ..errors import InputError
from ..mechanism import yield_forces
from ..mechanism.assembly import Model
from ..msgs import time_from_ns, to_ns
from . import diag
from .pose import ControlledAxis
from .samples import _set
from .topics import CONTROLLER_NODE

__all__ = ["ControllerNode", "LET_GO"]

#: grip_force_setpoint <= 0 opens the jaws this far beyond the object [m]
LET_GO = 5e-6


class ControllerNode:
    def __init__(self, model: Model, plant, params: dict, msgs, log=None, actuator: int = 0):
        self.model = model
        self.params = params
        self.msgs = msgs
        self.log = log or (lambda level, text: None)
        self.actuator = actuator
        self.n_act = len(model.actuator_names)
        Ts = 1.0 / params["control_rate"]
        self.unit = model.units[actuator]
        _check_command(model, params)
        u_min, u_max = (float(v) for v in model.force_limits[actuator])
        if params["design"] == "pid":
            self.design = design_pid(plant, Ts, u_min, u_max, params["settling_time"])
        else:
            self.design = design_controller(
                plant, Ts, u_min, u_max, params["settling_time"],
                reference_time=params["reference_time"] or None,
                feedforward_gain=params["feedforward_gain"], loop_delay=params["loop_delay"])
        self.law = self.design.new()
        self._check_driver_delay(model)
        (f_yield, hinge), = yield_forces(model)[actuator:actuator + 1]
        self.f_yield, self.yield_hinge = f_yield, hinge
        self.u_limits = (u_min, u_max)
        self.controlled = ControlledAxis.of(model.spec)
        self.setpoint = float(params["initial_setpoint"])
        # (stamp of the first sample answered with it [ns], setpoint), the newest 1000
        self.adopted = deque(maxlen=1000)
        self._pending = True
        self.y = None
        self.sample_ns = None             # stamp of the point-C sample being answered
        self.command_stamp = None         # what the newest command is stamped with [ns]
        self.last_u = 0.0
        self.refused = 0
        self.saturations = 0
        self.max_abs_error = 0.0
        self.age = SampleAge()
        self._was_late = False
        self.estimator, self.estimator_report = _estimator(model, plant, self.design, params)
        self._levels = None               # the DAC of the device's driver, for the estimator
        if self.estimator is not None:
            from ..actuation import Driver, DriverSpec

            self._levels = Driver([self.u_limits], model.spec.driver or DriverSpec())
        self._held = 0.0
        # a stack's hysteresis compensated: the law's command is the effective voltage,
        # the stack gets the inverse PI model's voltage for it
        self.compensator = _compensator(model, params, actuator)
        self.y_measured = None
        self.grasp = None                 # grip-force control, with jaws (nodes.grasp)
        if model.spec.jaws:
            from .grasp import GraspLogic

            self.grasp = GraspLogic(self, plant, params)
        why = self.refusal(self.setpoint)         # the first setpoint, checked as the others
        if why is not None:
            raise InputError([f"initial_setpoint: {why}"])

    def _check_driver_delay(self, model) -> None:
        """Warn when the mechanism's driver delays a command (its latency, and its lag's time
        constant as a delay) by more than the feedback stays stable with."""
        drv, tolerated = model.spec.driver, self.design.report.get("tolerated_delay")
        if drv is None or tolerated is None:
            return
        delay = drv.latency + (drv.tau or 0.0)
        if delay > max(tolerated, DELAY_SCAN[0] * self.design.Ts):
            self.log("warn", f"the mechanism's driver acts about {delay * 1e3:.3g} ms after a "
                             f"command (latency and lag), beyond the {tolerated * 1e3:g} ms "
                             f"the feedback stays stable with: the loop may go unstable; "
                             f"set loop_delay (or identify the device through its driver)")

    @property
    def f_allowed(self) -> tuple[float, float]:
        """Static forces a setpoint may need [N]: the actuator's limits and
        ``yield_fraction`` of the yield force (read now: the parameter can change)."""
        frac = self.params["yield_fraction"]
        return (max(self.u_limits[0], -frac * self.f_yield),
                min(self.u_limits[1], frac * self.f_yield))

    # ---------------------------------------------------------------- inputs
    def static_force(self, r: float) -> float:
        """Force that holds the setpoint r [m] at rest (model's static gain) [N]."""
        return r / self.design.K_dc

    def refusal(self, r) -> str | None:
        """Why the setpoint r [m] would be refused, or None if it is allowed: not a finite
        displacement, or a static force outside the actuator's limits or above
        ``yield_fraction`` of the yield force."""
        if not (isinstance(r, float) and math.isfinite(r)):
            return f"{r!r} is not a finite displacement [m]"
        f = self.static_force(r)
        lo, hi = self.f_allowed
        if lo <= f <= hi:
            return None
        act_lo, act_hi = self.model.force_limits[self.actuator]
        bound = hi if f > hi else lo
        u, what = self.unit, "voltage" if self.unit == "V" else "force"
        why = (f"the actuator's {'maximum' if f > hi else 'minimum'} {what}"
               if bound in (act_lo, act_hi) else
               f"{self.params['yield_fraction']:g} of the yield {what} "
               f"({self.f_yield:.4g} {u}, first at hinge {self.yield_hinge})")
        return (f"{r:.6g} m needs {f:.4g} {u} at rest, beyond {why}: allowed "
                f"[{lo:.4g}, {hi:.4g}] {u}")

    def on_setpoint(self, msg) -> bool:
        r = msg.data
        why = self.refusal(r)
        if why is not None:
            self.refused += 1
            self.log("warn", f"setpoint refused: {why}; keeping {self.setpoint:.6g} m")
            return False
        self.setpoint = r
        self._pending = True
        return True

    def on_point_c(self, msg, now_ns: int = 0) -> list:
        """Take the measurement; with ``trigger`` point_c, the command in reply to it."""
        self.take(to_ns(msg.header.stamp), self.controlled.displacement(msg.pose), now_ns)
        if self.params["trigger"] == "point_c":
            return self.on_timer(now_ns)
        return []

    def take(self, stamp_ns: int, y: float, now_ns: int | None = None) -> None:
        """The sample stamped ``stamp_ns`` of the controlled axis, y [m] from rest (what
        :meth:`on_point_c` reads off the pose), taken at ``now_ns`` (its age counted)."""
        if now_ns is not None:
            self.age.add(now_ns - stamp_ns)
        self.sample_ns = stamp_ns
        self.y_measured = y
        if self.estimator is not None:
            if self.grasp is not None and self.grasp.phase in ("force", "release"):
                # pressed on an object the free-air model does not hold: the filter starts
                # afresh once the jaws are free, and meanwhile the loop takes y as it is
                self.estimator.reset()
            else:                          # (with the force that acted since the last sample)
                y = self.estimator.update(y, self._held)
        self.y = y

    # ---------------------------------------------------------------- output
    def on_timer(self, now_ns: int) -> list:
        """[(command_topic, msg)] for this control period (nothing before point C is seen).

        ``joint_command`` is stamped with the point-C sample it answers (trigger point_c)
        or with ``now_ns`` (trigger timer)."""
        data = self.command(now_ns)
        if data is None:
            return []
        return [(self.params["command_topic"], self.command_message(data))]

    def command_message(self, data: list):
        """The message of ``command_topic`` carrying ``data`` (one value per actuator)."""
        if self.params["command_topic"] == "joint_command":
            msg = self.msgs.JointState()
            time_from_ns(self.command_stamp, out=msg.header.stamp)
            msg.name = list(self.model.actuator_names)
            msg.effort = data
        else:
            msg = self.msgs.Float64MultiArray()
            _set(msg, "data", array("d", data))      # floats: nothing to check
        return msg

    def command(self, now_ns: int) -> list | None:
        """The command of this control period, one value per actuator (None before point C
        is seen): what :meth:`on_timer` publishes."""
        if self.y is None:
            return None
        u = self.grasp.step(self.y_measured) if self.grasp is not None else None
        if u is None:                      # the position law's step (not a grip's)
            u = self.law.step(self.setpoint, self.y)
            if self.law.saturated:
                self.saturations += 1
            self.max_abs_error = max(self.max_abs_error, abs(self.law.y_ref - self.y))
        stamp = self.sample_ns if self.params["trigger"] == "point_c" else now_ns
        if self._pending:
            self.adopted.append((stamp, self.setpoint))
            self._pending = False
        self.last_u = u
        # the force the device's driver will hold for it: on its DAC's levels (the file's)
        self._held = self._levels.level([u])[0] if self._levels is not None else u
        if self.compensator is not None and math.isfinite(u):   # (the effective voltage
            self._held = u                                        # is u, near enough)
            lo, hi = self.u_limits
            u = min(max(self.compensator(u), lo), hi)
        data = [0.0] * self.n_act
        data[self.actuator] = float(u)
        self.command_stamp = stamp
        return data

    def on_gripper_goal(self, position: float, max_effort: float):
        """A control_msgs/action/GripperCommand goal: ``position`` the gap between the
        jaws' faces [m], ``max_effort`` the grip force [N]; a
        :class:`~flexgripper.nodes.grasp.GraspGoal` whose ``done`` the transport polls."""
        if self.grasp is None:
            from .grasp import GraspGoal

            return GraspGoal(position, max_effort, True, message="refused: the mechanism "
                             "has no jaws (jaws: in its file)")
        goal = self.grasp.start(position, max_effort)
        self.log("info" if not goal.done else "warn",
                 f"gripper goal: gap {position * 1e3:.4g} mm, grip force "
                 f"{max_effort * 1e3:.4g} mN" + (f": {goal.message}" if goal.done else ""))
        return goal

    def on_grip_force(self, msg):
        """std_msgs/Float64 ``grip_force_setpoint`` [N]: > 0 closes on the object and holds
        that grip force; <= 0 lets go: the jaws open to ``LET_GO`` beyond where they would
        be free of the object (the gap they hold plus their deflection under the grip)."""
        F = float(msg.data)
        if self.grasp is None or not math.isfinite(F):
            return None
        if F > 0:
            return self.on_gripper_goal(0.0, F)
        g = self.grasp
        gap = g.gap(self.y) if self.y is not None else g.jaws.gap_rest
        # the jaws held open by the grip spring back by its deflection when let go
        spring = g.jaws.gap_per_c * g.jaws.C_cc * max(g.estimate, 0.0)
        return self.on_gripper_goal(gap + spring + LET_GO, 0.0)

    def _late(self, age_mean: float, n: int) -> bool:
        """Whether the loop's delay, about twice the samples' mean age, is beyond what the
        feedback stays stable for (the design's ``tolerated_delay``; a PID's is not known:
        the first delay a design is checked at); logged as it begins."""
        rep = self.design.report
        allowed = max(rep.get("tolerated_delay") or 0.0, DELAY_SCAN[0] * self.design.Ts)
        late = n > 0 and 2.0 * age_mean > allowed
        if late and not self._was_late:
            self.log("warn", f"the samples reach the controller {age_mean * 1e3:.3g} ms "
                             f"after their stamps on average: a loop delay of about "
                             f"{2e3 * age_mean:.3g} ms, beyond the {allowed * 1e3:.3g} ms "
                             f"the feedback stays stable for (designed for a loop_delay of "
                             f"{rep.get('loop_delay', 0.0) * 1e3:g} ms), and the loop may go "
                             f"unstable: set loop_delay (the launch file's in real time: 3 "
                             f"ms; the robust design only) or run in lockstep")
        self._was_late = late
        return late

    def on_reset(self) -> tuple[bool, str]:
        self.law.reset()
        if self.compensator is not None:
            self.compensator.reset()
        if self.estimator is not None:
            self.estimator.reset()
        self.y = self.y_measured = None
        return True, "controller state reset"

    def diagnostics(self, now_ns: int):
        m = self.msgs
        S = m.DiagnosticStatus
        err = (self.law.y_ref - self.y) if self.y is not None else math.nan
        age_mean, age_max, n_age = self.age.report()
        late = self._late(age_mean, n_age)
        if self.y is None:
            level, message = S.WARN, f"no sample on {self.params['feedback']} yet"
        elif late:
            level, message = S.WARN, "samples older than the feedback's delay tolerance"
        elif self.law.saturated:
            level, message = S.WARN, "force command saturated"
        else:
            level, message = S.OK, "tracking"
        rep = self.design.report
        values = [("setpoint", self.setpoint), ("reference", self.law.y_ref),
                  ("measurement", self.y_measured if self.y is not None else math.nan),
                  ("estimate", self.y if self.y is not None else math.nan),
                  ("estimator", self.params["estimator"]),
                  ("estimated_disturbance", self.estimator.disturbance
                   if self.estimator is not None else 0.0),
                  ("error", err), ("command", self.last_u),
                  ("saturated", diag.flag(self.law.saturated)),
                  (diag.SATURATION_EVENTS, float(self.saturations)),
                  (diag.REFUSED_SETPOINTS, float(self.refused)),
                  ("control_rate", self.params["control_rate"]),
                  ("trigger", self.params["trigger"]),
                  ("design", self.design.kind),
                  ("loop_delay", rep.get("loop_delay", 0.0)),        # (the design's)
                  ("tolerated_delay", rep.get("tolerated_delay", math.nan)),
                  ("sample_age_mean", age_mean), ("sample_age_max", age_max),
                  ("gain_margin_db", rep.get("gain_margin_db", math.nan)),
                  ("phase_margin_deg", rep.get("phase_margin_deg", math.nan)),
                  ("closed_loop_bandwidth_hz", rep.get("closed_loop_bandwidth_hz", math.nan)),
                  ("worst_spectral_radius", rep.get("worst_spectral_radius", math.nan))]
        if self.grasp is not None:
            g = self.grasp
            values += [("grasp_phase", g.phase), ("grip_force_estimate", g.estimate),
                       ("grip_force_reference", g.f_ref),
                       ("grip_force_goal", g.goal.effort if g.goal else 0.0),
                       ("object_compliance", g.C_o)]
        st = diag.status(m, f"{CONTROLLER_NODE}: {diag.LOOP}", level, message,
                         f"flexgripper/{self.model.spec.name}", values)
        return [("diagnostics", diag.array(m, now_ns, [st]))]


class SampleAge:
    """How old the samples are when the controller takes them (its clock minus their
    stamps [ns]), over the window since the last :meth:`report`. Half of the loop's
    transport delay: the command goes back the same way."""

    def __init__(self):
        self.sum, self.n, self.max = 0, 0, 0

    def add(self, age_ns: int) -> None:
        age_ns = max(age_ns, 0)       # (a clock behind the stamps: /clock, no age)
        self.sum += age_ns
        self.n += 1
        if age_ns > self.max:
            self.max = age_ns

    def report(self) -> tuple[float, float, int]:
        """(mean [s], max [s], count) of the window, which starts again."""
        out = (self.sum * 1e-9 / self.n if self.n else 0.0, self.max * 1e-9, self.n)
        self.sum, self.n, self.max = 0, 0, 0
        return out


def _check_command(model, params: dict) -> None:
    """Refuse, naming the parameter, a command topic that does not fit the device's
    actuators (forces or piezo stacks' voltages)."""
    topic = params["command_topic"]
    if model.stacks != (topic == "voltage_command"):
        raise InputError([f"command_topic: {topic!r}, but the mechanism's actuators are "
                          + ("piezo stacks driven in volts: use voltage_command"
                             if model.stacks else "force-driven: use force_command or "
                             "joint_command")])


def check_transfer_function(model, ident, path) -> list:
    """Refuse a transfer function that cannot be this mechanism's, naming the file: an input
    in another unit than the actuator's (a force's TF for a stack's voltage), an output in
    another unit than the controlled axis's. Returns the warnings to log: a TF identified
    on another mechanism, or whose output or input names are not this one's (a robustness
    experiment, or a slip)."""
    from ..control.identified import against_mechanism

    unit = (ident.input or {}).get("unit", "N")
    if unit != model.units[0]:
        raise InputError([f"tf_file: {path} is a transfer function from {unit}, but the "
                          f"mechanism's actuator takes {model.units[0]}: identify this "
                          f"mechanism (flexgripper identify MECH -o TF.yaml) and pass that"])
    problems, names = against_mechanism(ident, model.spec)
    if problems:
        raise InputError([f"tf_file: {path}: {p}" for p in problems])
    mine, of = model.spec.name, (ident.provenance or {}).get("mechanism")
    if of and of != mine:
        return [f"the transfer function {path} was identified on {of!r}, not on {mine!r}: "
                f"the controller is designed for {of!r} (identify this mechanism, flexgripper "
                f"identify MECH -o TF.yaml, and pass --tf TF.yaml for its own design)"]
    return [f"tf_file: {path}: {w}" for w in names]


def _compensator(model, params: dict, actuator: int):
    """The inverse of the stack's PI model (None: a force actuator, or no compensation)."""
    stack = model.spec.actuators[actuator].stack
    if stack is None or params["hysteresis_compensation"] == "none":
        return None
    pi = stack.hysteresis_model()
    return None if pi is None else pi.inverse()


def _estimator(model, plant, design, params: dict):
    """The running Kalman filter of ``estimator: kalman`` (None for ``none``), for the noise
    of ``measurement_noise`` or of the mechanism's displacement sensor, checked to keep the
    loop stable over the design's uncertainty set (refused, naming the parameter, if not).
    Returns (running filter or None, report dict)."""
    if params["estimator"] == "none":
        return None, {}
    from ..control.controller import _dense_family
    from ..control.estimator import design_estimator, loop_radius
    from ..control.plants import UncertaintySet
    from ..errors import InputError
    from ..sensing import SensorsSpec, reading_rms

    rms = params["measurement_noise"]
    if rms == 0.0:
        d = (model.spec.sensors or SensorsSpec()).displacement
        rms = float(reading_rms(d.noise_density, d.bandwidth, d.range, d.adc_bits))
    dist = params["estimator_disturbance"]
    est = design_estimator(plant, design.Ts, rms, dist)
    unc = UncertaintySet(**design.report["uncertainty"]) if "uncertainty" in design.report \
        else UncertaintySet()
    worst = float(loop_radius(est, design.feedback_tf,
                              _dense_family(plant, design.Ts, unc)[1]).max())
    if worst >= 0.999:
        raise InputError([f"estimator_disturbance: {dist:g} N/sqrt(s) leaves the loop "
                          f"{'unstable' if worst >= 1 else 'barely stable'} for part of the "
                          f"design's uncertainty set (worst closed-loop spectral radius "
                          f"{worst:.4f}): take a smaller value (the default is 1e-05), or "
                          f"estimator: none"])
    return est.new(), {"measurement_rms": rms, "estimate_rms": est.error_variance(est.R) ** 0.5,
                       "predicted_reduction": est.reduction, "worst_spectral_radius": worst}
