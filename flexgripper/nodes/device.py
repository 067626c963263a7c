"""The simulated device's node logic, the same over rclpy and over the in-process bus.

The transport (``flexgripper.ros.sim_node`` or ``flexgripper.standalone``) subscribes
``force_command`` to :meth:`DeviceNode.on_force_command`, ``joint_command`` to
:meth:`DeviceNode.on_joint_command` and ``voltage_command`` to
:meth:`DeviceNode.on_voltage_command` (a device of piezo stacks takes only that), calls
:meth:`DeviceNode.on_timer` at ``publish_rate`` (and :meth:`markers`, :meth:`diagnostics` at
theirs), serves ``~/reset`` with
:meth:`on_reset`, and publishes what they return (and :meth:`description` once, latched).
Messages are built with the classes of the ``msgs`` namespace it is given: flexgripper.msgs
(standalone) or the rclpy message modules (ROS); both have the same fields, so this code
does not know which it runs on.

Time, by ``step_mode``:

- ``elapsed``: in ``external`` clock mode the simulation follows the clock the transport
  passes in (the ROS clock, or the bus's simulated clock) and stamps messages with it; in
  ``simulated`` mode (``real_time_factor`` != 1 under ROS) it stamps with its own time from
  0 and publishes ``/clock``, advancing ``real_time_factor`` simulated seconds per second
  of the transport's clock. A command acts from the moment it arrives.
- ``fixed`` (``simulated`` clock): exactly one period per tick, a command acting from the
  last tick.
- ``lockstep``: sample k (stamped t_k = k / publish_rate, going on after a reset) is
  followed by sample k+1 only once the command answering sample k has arrived, or
  ``lockstep_timeout`` has passed (see :mod:`flexgripper.nodes.lockstep`); the command
  acts over [t_k, t_k+1). Under ROS the transport calls :meth:`lockstep_poll` after each
  command and on a wall timer, and the device publishes ``/clock``; on the in-process bus
  (instantaneous delivery) the period timer calls :meth:`on_timer`, which is the same
  step. Markers and diagnostics come on
  the transport's timers as in the other modes (stamped with the newest sample).

Each step is exact for whatever interval elapsed (timer jitter costs no accuracy); a tick
later than 1.5 periods counts as an overrun.
"""

from __future__ import annotations

import math
import time as _time
from array import array
from dataclasses import dataclass

import numpy as np

from .. import msgs as _our_msgs
from ..actuation import Driver, DriverSpec
from ..dynamics import Engine
from ..errors import InputError
from ..mechanism.assembly import Model
from ..msgs import time_from_ns
from .lockstep import Gate
from .samples import (JOINT_AXES, _set, joint_names, plain_state_messages, point_pose,
                      sample_map)
from .markers import MarkerTemplate
from .measured import Measurements
from .device_commands import CommandIntake
from .superposed import Superposed

__all__ = ["DeviceNode", "JOINT_AXES", "joint_names"]


@dataclass
class _Window:
    """Timing statistics since the last diagnostics message."""

    wall0: float
    sim0: float
    steps: int = 0
    dt_max: float = 0.0
    dt_sum: float = 0.0
    cpu: float = 0.0


class DeviceNode(CommandIntake):
    """Node logic of the virtual gripper (see the module docstring)."""

    def __init__(self, model: Model, params: dict, msgs, log=None, clock_mode="external",
                 wall_clock=_time.monotonic, reuse_messages=False):
        """``reuse_messages``: fill the same joint_states and point_c messages at every
        sample (a transport that serialises on publish, as rclpy does, can; the bus hands
        the objects on, so it must not)."""
        self.model = model
        self.params = params
        self.msgs = msgs
        self.log = log or (lambda level, text: None)
        self.engine = Engine.build(model, max_frequency=params["max_frequency"],
                                   full=params["full_model"])
        self.sim = self.engine.new()
        self.grip = None                  # an object between the jaws (nodes.gripping)
        if model.spec.jaws:
            from ..contact import ContactSimulator
            from .gripping import Gripping

            self.sim = ContactSimulator(self.sim, model.spec.jaws, model.spec.material,
                                        model.spec.plate_thickness)
            self.grip = Gripping(self, self.sim)
        self.clock_mode = clock_mode
        self.rtf = float(params["real_time_factor"]) if clock_mode == "simulated" else 1.0
        # (on the in-process bus the ticks are exact already: there it changes nothing)
        self.fixed = (params["step_mode"] == "fixed"
                      and clock_mode == "simulated")
        self.gate = (Gate(params["lockstep_timeout"]) if params["step_mode"] == "lockstep"
                     else None)
        self.period = 1.0 / params["publish_rate"]
        # the step of one period is cached before the first sample: one period (fixed,
        # lockstep), or the timer's period in ns as the clock's ticks give it (elapsed)
        self.sim.prepare(self.period if self.fixed or self.gate is not None else
                         int(round(1e9 / params["publish_rate"])) * 1e-9 * self.rtf)
        self.frame = params["frame_id"]
        self.wall_clock = wall_clock
        self.names = joint_names(model)
        self.n_act = len(model.actuator_names)
        self.actuator_index = {a: i for i, a in enumerate(model.actuator_names)}
        ctrl, axis = model.spec.controlled_output
        self.point_name = ctrl
        self.rest = {o.name: tuple(map(float, o.point)) for o in model.spec.outputs}
        self.rest_xy = self.rest[ctrl][:2]
        self.measured = Measurements(model, params, msgs, self.frame, self.rest_xy)
        self.driver = None if params["actuators"] == "ideal" else \
            Driver(model.force_limits, model.spec.driver or DriverSpec())
        self.stacks = None                # piezo stacks: their hysteresis and creep
        if model.stacks:
            from .stacks import StackDrive

            self.stacks = StackDrive(model, params["actuators"] == "ideal", self.log)
        self._creeping = self.stacks is not None and self.stacks.creeping
        # what adds to the engine's state: the driver's lag, the floor, the thermal drift
        self.added = Superposed(model, self.engine, params, self.driver, ctrl)
        if self.added.floor is not None and self.added.floor.floor.note:
            self.log("warn", self.added.floor.floor.note)
        # f(time [s], inputs): each input the engine holds (forces [N]; a stack's effective
        # voltages [V])
        self.on_applied = []
        # the engine's own simulator where a command goes through the DAC at once (no
        # latency, lag or stacks): CommandIntake's short path
        self._at_once = (self.sim.sim if self.grip is not None else self.sim) if (
            self.driver is not None and self.driver.latency == 0.0 and not self.stacks
            and self.added.lag is None) else None
        self._last_now = None
        self._last_tick = None
        self._bad_burst = 0
        self.refused = 0
        self.overruns = 0
        self.saturation_events = 0
        self._window = _Window(wall_clock(), 0.0)
        self.last_rtf = math.nan
        self._state_map = sample_map(self.engine, ctrl)
        self._sample_out = np.empty(self._state_map.shape[0])   # (dot's out: see sample_values)
        self.values = self.stamp = None   # the newest sample (sample_values) and its stamp
        self._contact_map = self._contact_map_of = None
        self._markers = None              # the drawing's template, built before the loop
        if params.get("marker_rate", 0) > 0:  # starts: 10 ms once, an overrun inside it
            self._markers = MarkerTemplate(model, self.point_name, self.frame)
            self._markers.bind(self.engine)
        self._reuse = (self._new_state_messages() if reuse_messages else None)
        self._plain = msgs is _our_msgs and not reuse_messages   # messages made slot by slot
        self._k = 0                       # lockstep: samples since _base_ns
        self._base_ns = 0
        self._clock0_ns = 0               # the device's own clock at its simulator's time 0
        self.resets = 0                   # ~/reset calls, and the stamp [ns] of the newest
        self.reset_after = None           # sample before the latest (diagnostics)

    def _restart_window(self) -> None:
        """The timing statistics start afresh from now (the loop's first command)."""
        self._window = _Window(self.wall_clock(), self.sim.time)

    def on_reset(self) -> tuple[bool, str]:
        """std_srvs/Trigger ``~/reset``: back to the undeformed state. A device that keeps its
        own clock (lockstep, or /clock) goes on one sample's gap after its newest sample:
        time never runs back, for the nodes on /clock and for a bag. The transports publish
        the diagnostics at once after it, so that a recording holds every reset."""
        t = self.sim.time
        self.resets += 1
        if self.stamp is not None:
            self.reset_after = self.stamp[0] * 1_000_000_000 + self.stamp[1]
        if self.gate is not None or self.clock_mode == "simulated":
            newest = self._lockstep_stamp() if self.gate is not None else self.sim_time_ns()
            # one sample's gap: a period of simulated time (rtf periods when elapsed)
            gap = self.period * (1.0 if self.gate is not None or self.fixed else self.rtf)
            clock0 = newest + int(round(gap * 1e9))
            self.added.reset((clock0 - self._clock0_ns) * 1e-9)
            self._clock0_ns = clock0
        else:
            self.added.reset(t)
        self.sim.reset()
        self.measured.reset()
        if self.driver is not None:
            self.driver.reset()
        if self.stacks:
            self.stacks.reset()
        self._last_now = self._last_tick = None
        self._window = _Window(self.wall_clock(), 0.0)   # the real-time factor restarts too
        self._k, self._base_ns = 0, self._clock0_ns
        if self.gate is not None:
            self.gate.reset()
        return True, (f"reset to the undeformed state after {t:.6f} s of simulated time"
                      + (f"; the device's clock goes on at {self._clock0_ns * 1e-9:.6f} s"
                         if self._clock0_ns else ""))

    def description(self, mechanism_path: str = "") -> list:
        """``device_description`` (std_msgs/String, latched): the mechanism file and the
        node's parameters as YAML, what a recording needs to re-simulate the device."""
        from .device_status import description

        return description(self, mechanism_path)

    def reconfigure(self, params: dict) -> None:
        """Parameters changed at run time: take the new values and what derives from them
        (the period; in lockstep the timeout, and the stamps continue from the newest)."""
        if self.gate is not None:
            self._base_ns, self._k = self._lockstep_stamp(), 0
            self.gate.timeout = float(params["lockstep_timeout"])
        self.params.update(params)
        self.period = 1.0 / params["publish_rate"]

    # ------------------------------------------------------------------ time
    def _lockstep_stamp(self) -> int:
        return self._base_ns + self._k * int(round(self.period * 1e9))

    def sim_time_ns(self) -> int:
        return self._clock0_ns + int(round(self.sim.time * 1e9))

    def on_timer(self, now_ns: int) -> list:
        """Advance to ``now_ns`` and return [(topic, message)] to publish."""
        if self.gate is not None:           # the bus: the next period is the deadline
            if self.gate.stamp_ns is None:
                return self._sample()
            return self._lockstep_step(self.gate.deadline())
        return self._sample(self.tick(now_ns))

    def tick(self, now_ns: int) -> int:
        """Advance for the period timer's tick at ``now_ns`` (not in lockstep); the stamp of
        the sample it gives."""
        self._tick_stats(now_ns)
        first = self._last_tick is None
        self._last_tick = now_ns
        if self.fixed:
            if not first:                 # one period per tick, whenever the tick comes
                self._step(self.period)
        else:
            self._advance_to(now_ns)
        return now_ns if self.clock_mode == "external" else self.sim_time_ns()

    def lockstep_poll(self) -> list:
        """Lockstep under ROS (after each command, and on a wall timer): the next sample
        if the newest one was answered or timed out, else nothing."""
        if self.gate.stamp_ns is None:
            return self._sample()
        late = self.gate.due(self.wall_clock())
        if late is None:
            return []
        return self._lockstep_step(late)

    def _lockstep_step(self, late: bool) -> list:
        if late and self.gate.late == 1:
            self.log("warn", f"lockstep: no command answered the sample at "
                             f"{self.gate.stamp_ns * 1e-9:.6f} s within "
                             f"{self.gate.timeout:g} s; stepping with the held command "
                             f"(late commands are counted in diagnostics)")
        wall = self.wall_clock()
        if self._last_tick is not None:   # wall time between steps (the loop's pace)
            w, since = self._window, wall - self._last_tick
            w.steps, w.dt_sum, w.dt_max = w.steps + 1, w.dt_sum + since, max(w.dt_max, since)
        self._last_tick = wall
        self._step(self.period)
        self._k += 1
        return self._sample()

    def _sample(self, stamp: int | None = None) -> list:
        """joint_states and point_c (and /clock with the device's own clock) at ``stamp``
        (lockstep: k periods)."""
        if self.gate is not None:
            stamp = self._lockstep_stamp()
            self.gate.published(stamp, self.wall_clock())
        js, pc = self.state_messages(stamp)
        out = [("joint_states", js), ("point_c", pc)]
        out += self.measured.messages(self.sim.time, self.values, *self.stamp)
        if self.grip is not None and self.sim.placed:
            out += self.grip.messages(stamp)
        if self.clock_mode == "simulated":
            clk = self.msgs.Clock()
            time_from_ns(stamp, out=clk.clock)
            out.append(("/clock", clk))
        return out

    def stack_forces(self) -> list:
        """Each stack's force on the mechanism now [N] (> 0 pushing): the sample's efforts."""
        n = len(self.names)
        return list(self.values[3 * n - self.n_act:3 * n])

    def _tick_stats(self, now_ns: int) -> None:
        if self._last_tick is not None:
            since = (now_ns - self._last_tick) * 1e-9
            w = self._window
            w.steps += 1
            w.dt_sum += since
            w.dt_max = max(w.dt_max, since)
            if since > 1.5 * self.period:
                self.overruns += 1

    def _step(self, dt: float) -> None:
        if self.driver is not None and self.driver.pending:
            end = self.sim.time + dt
            self._drive(end)
            dt = end - self.sim.time
            if dt <= 0.0:
                return
        self._integrate(dt)

    def _integrate(self, dt: float) -> None:
        c0 = _time.perf_counter()
        placed = self.grip is not None and self.sim.placed
        z0 = None
        if self.added.lag is not None and self.added.lagging(placed):
            # the stress is the sum's: the held forces' alone is not what the mechanism feels
            z0 = self.sim.z.copy()
            held = self.sim.sim if self.grip is not None else self.sim
            peak = (held.peak_stress_ratio, held.yielded)
        try:
            self.sim.step(dt)
        except InputError as exc:         # a contact that chatters: the object goes
            if self.grip is None or not self.sim.placed:
                raise
            self.sim.remove()
            self.log("error", f"{exc}; the object was removed, the device goes on")
            self.sim.step(dt)
        if z0 is not None:
            held.peak_stress_ratio, held.yielded = peak
        if self.added.stepping:
            self.added.step(self.sim.time - dt, dt, self.sim, placed, z0)
        if self._creeping:
            self._creep(dt)
        self._window.cpu += _time.perf_counter() - c0

    def _advance_to(self, now_ns: int) -> None:
        if self._last_now is not None:
            elapsed = (now_ns - self._last_now) * 1e-9
            if elapsed > 0:
                self._step(elapsed * self.rtf)
            elif elapsed < 0:
                return                    # a message stamped before the last step: ignore time
        self._last_now = now_ns

    def stamp_ns(self, now_ns: int) -> int:
        if self.gate is not None:
            return self._lockstep_stamp()
        return now_ns if self.clock_mode == "external" else self.sim_time_ns()

    # ------------------------------------------------------------------ messages
    def _contact_state_map(self) -> np.ndarray:
        """The sample's rows per unit contact load (sample_map of the contact model's
        columns), made once per placed object."""
        cm = self.sim.cm
        if self._contact_map_of is not cm:
            self._contact_map = sample_map(self.engine, self.point_name, cm.Y_c)
            self._contact_map_of = cm
        return self._contact_map

    def _new_state_messages(self):
        js, pc = self.msgs.JointState(), self.msgs.PoseStamped()
        js.header.frame_id = pc.header.frame_id = self.frame
        _set(js, "name", self.names)             # strings (joint_names): nothing to check
        return js, pc

    def sample_values(self, stamp_ns: int) -> array:
        """The sample at ``stamp_ns`` as numbers, in :func:`.samples.sample_map`'s order (the
        joints' positions, velocities and efforts, then point C's displacement x, y, theta),
        kept with its stamp (sec, nanosec) for the messages; a stack's overload is counted
        here."""
        z = self.sim.z
        # dot into a kept buffer, copied at once below: a third of matmul's cost at this
        # size, and the same BLAS product
        v = self._state_map.dot(z if self.added.lag is None else self.added.state(z),
                                out=self._sample_out)
        if self.added.disturbed:
            v = v + self.added.disturbance(self.sim.time, self._state_map.shape[0])
        if self.grip is not None and self.sim.placed and self.sim.lam.any():
            v = v + self._contact_state_map() @ self.sim.loads
        y = array("d", v.tobytes())
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        if not 0 <= sec < 2**31:
            time_from_ns(stamp_ns)                  # says what is wrong with the stamp
        self.values, self.stamp = y, (sec, nanosec)
        if self.stacks:
            self.stacks.check(self.stack_forces())
        return y

    def state_messages(self, stamp_ns: int):
        """joint_states (hinge joints, then the actuators) and point_c at ``stamp_ns``.

        The values are stored with ``object.__setattr__``: they are of the stored types
        already (float, int, array('d')), so flexgripper.msgs' check of every assignment is
        skipped here, the device's hot path; rclpy's field properties still check theirs."""
        y = self.sample_values(stamp_ns)
        return self.state_messages_of(y, *self.stamp)

    def state_messages_of(self, y: array, sec: int, nanosec: int):
        """joint_states and point_c of the sample values ``y`` stamped (sec, nanosec)."""
        n = len(self.names)
        if self._plain:
            return plain_state_messages(self.names, self.frame, self.rest_xy, y, sec, nanosec)
        js, pc = self._reuse or self._new_state_messages()
        for stamp in (js.header.stamp, pc.header.stamp):
            _set(stamp, "sec", sec)
            _set(stamp, "nanosec", nanosec)
        _set(js, "position", y[:n])
        _set(js, "velocity", y[n:2 * n])
        _set(js, "effort", y[2 * n:3 * n])
        px, py, qz, qw = point_pose(self.rest_xy, y, n)
        p, q = pc.pose.position, pc.pose.orientation
        _set(p, "x", px)
        _set(p, "y", py)
        _set(p, "z", 0.0)
        _set(q, "z", qz)
        _set(q, "w", qw)
        return js, pc

    def markers(self, now_ns: int):
        """visualization_msgs/MarkerArray of the deformed mechanism, exaggerated, as CDR
        bytes (:class:`~flexgripper.nodes.markers.MarkerTemplate`: built once, updated in
        place; the transports publish bytes as they are)."""
        scale, stamp = self.params["marker_exaggeration"], self.stamp_ns(now_ns)
        if self.grip is None or not self.sim.placed:   # free: the modal state's picture
            return [("markers", self.free_markers(self.sim.z, scale, stamp))]
        if self._markers is None:
            self._markers = MarkerTemplate(self.model, self.point_name, self.frame)
        u = self.sim.state()[:self.model.ndof]
        out = [("markers", self._markers.render(u, scale, stamp))]
        grip = self.grip.markers(stamp, u, scale)
        return out + ([("markers", grip)] if grip is not None else [])

    def free_markers(self, z, scale: float, stamp_ns: int) -> bytes:
        """The MarkerArray's CDR bytes of the simulator state ``z`` free of contact,
        exaggerated ``scale`` times, stamped ``stamp_ns``."""
        if self._markers is None:
            self._markers = MarkerTemplate(self.model, self.point_name, self.frame)
        return self._markers.render_state(self.engine, z, scale, stamp_ns)

    def diagnostics(self, now_ns: int):
        """diagnostic_msgs/DiagnosticArray: stress, actuator, timing, sensors (and the
        contact's): :func:`flexgripper.nodes.device_status.diagnostics`."""
        from .device_status import diagnostics

        return diagnostics(self, now_ns)

    def _late(self) -> int:
        return self.gate.late if self.gate is not None else 0
