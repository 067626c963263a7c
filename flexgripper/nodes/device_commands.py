"""How commands reach a device's engine (a part of :class:`~.device.DeviceNode`): the force,
voltage and stamped joint commands checked and refused by name, the driver's DAC and
latency, a stack's hysteresis and creep, and the driver's lag (:mod:`.superposed`)."""

from __future__ import annotations

import math

from ..dynamics import CommandError
from ..msgs import to_ns

__all__ = ["CommandIntake"]


class CommandIntake:
    """The device's command methods; the node's state (sim, driver, stacks, gate, ...) is
    :class:`~.device.DeviceNode`'s."""

    def on_force_command(self, msg, now_ns: int | None = None) -> None:
        """A std_msgs/Float64MultiArray of actuator forces [N], one per actuator.

        With ``now_ns`` the simulation first advances to the moment the command arrived, so
        the force takes effect exactly then (not at the next tick). In lockstep it answers
        the newest sample, if nothing has yet.
        """
        self._command(msg, now_ns, "force_command")

    def on_voltage_command(self, msg, now_ns: int | None = None) -> None:
        """A std_msgs/Float64MultiArray of the piezo stacks' voltages [V], one per actuator
        (a device of stacks; timing as :meth:`on_force_command`)."""
        self._command(msg, now_ns, "voltage_command")

    def _command(self, msg, now_ns, topic: str) -> None:
        self.command_values(list(msg.data), topic, now_ns)

    def command_values(self, data: list, topic: str, now_ns: int | None = None) -> None:
        """The data of a ``topic`` (force_command or voltage_command) message arrived at
        ``now_ns``, checked, refused by name or applied (see :meth:`on_force_command`)."""
        self._arrived(now_ns)
        wanted = "voltage_command" if self.stacks else "force_command"
        if topic != wanted:
            return self._refuse(CommandError([
                f"{topic}: this device's actuators are "
                f"{'piezo stacks driven in volts' if self.stacks else 'driven by force'}: "
                f"publish {wanted}"]))
        if len(data) != self.n_act:
            return self._refuse(CommandError([
                f"{topic}: {len(data)} value(s), the device has {self.n_act} "
                f"actuator(s) ({', '.join(self.model.actuator_names)}); keeping "
                f"{self._held_command()}"]))
        if self.stacks and not all(map(math.isfinite, data)):
            return self._refuse(CommandError([
                f"{topic}: must be finite voltages, got {data}; keeping "
                f"{self._held_command()}"]))
        if self._apply(data) and self.gate is not None:
            self._offer(None)

    def _held_command(self) -> str:
        return f"{self.stacks.voltages} V" if self.stacks else f"{self.sim.command.tolist()} N"

    def on_joint_command(self, msg, now_ns: int | None = None) -> None:
        """A sensor_msgs/JointState: ``name`` = actuators, ``effort`` = their forces [N],
        ``header.stamp`` = the sample it answers (ros2_control's topic-based hardware
        interface). Actuators not named keep their force; position and velocity are
        ignored (the actuators are force-driven)."""
        self._arrived(now_ns)
        if self.stacks:
            return self._refuse(CommandError([
                "joint_command: this device's actuators are piezo stacks driven in volts: "
                "publish voltage_command"]))
        forces = self._joint_forces(list(msg.name), list(msg.effort))
        if isinstance(forces, CommandError):
            return self._refuse(forces)
        stamp = to_ns(msg.header.stamp)
        if self.gate is not None and self.gate.stamp_ns is not None \
                and stamp > self.gate.stamp_ns:
            return self._refuse(CommandError([
                f"joint_command: stamped {stamp * 1e-9:.9f} s, after the newest sample "
                f"({self.gate.stamp_ns * 1e-9:.9f} s); a command answers a sample it has "
                f"seen (header.stamp = that sample's stamp)"]))
        if self._apply(forces) and self.gate is not None:
            self._offer(stamp)

    def _offer(self, stamp: int | None) -> None:
        if not self.gate.started:         # the loop starts: time the real-time factor
            self._restart_window()        # from here
        self.gate.offer(stamp)

    def _joint_forces(self, names: list, effort: list):
        """The full force vector a joint_command asks for, or the CommandError saying why not."""
        if not names:
            return CommandError([f"joint_command: no joint names; name the actuators "
                                 f"({', '.join(self.model.actuator_names)})"])
        if len(effort) != len(names):
            return CommandError([f"joint_command: {len(names)} name(s) but {len(effort)} "
                                 f"effort value(s); one force [N] per named actuator"])
        unknown = [n for n in names if n not in self.actuator_index]
        if unknown:
            return CommandError([f"joint_command: {', '.join(map(repr, unknown))} is not an "
                                 f"actuator (actuators: "
                                 f"{', '.join(self.model.actuator_names)})"])
        if len(set(names)) != len(names):
            return CommandError([f"joint_command: an actuator is named twice: {names}"])
        forces = self.sim.command.tolist()
        for n, f in zip(names, effort):
            forces[self.actuator_index[n]] = f
        return forces

    def _arrived(self, now_ns: int | None) -> None:
        if now_ns is not None and not self.fixed and self.gate is None and \
                now_ns != self._last_now:          # (at the same instant: nothing to do)
            self._advance_to(now_ns)

    def _apply(self, forces) -> bool:
        saturated = self._at_once_applied(forces) if self._at_once is not None else None
        if saturated is None:
            try:
                saturated = self._applied(forces)
            except CommandError as exc:
                self._refuse(exc)
                return False
        if self._bad_burst > 1:
            self.log("info", f"good command again after {self._bad_burst} malformed force "
                             f"commands in a row")
        self._bad_burst = 0
        if True in saturated:
            self.saturation_events += 1
        return True

    def _applied(self, forces):
        """Check ``forces``, and hold them (or queue them in the driver); their saturation
        (a CommandError if refused)."""
        if self.driver is None and not self.stacks:
            return self.sim.set_force(forces).saturated
        status = self.sim.check_force(forces)
        if self.driver is None:            # a linear stack: the voltage itself
            self._hold(list(status.applied), status.saturated)
            return status.saturated
        levels = self.driver.level(status.applied)     # through the driver: its levels,
        if self.driver.latency == 0.0:                 # when it is due
            self._hold(levels, status.saturated)
        else:
            self.driver.send(self.sim.time, levels, status.saturated)
        return status.saturated

    def _at_once_applied(self, forces):
        """:meth:`_applied` of a driver that holds its levels at once (``_at_once``: no
        latency, lag or stacks), for a list of finite numbers, one per actuator: the same
        steps on the engine's simulator, without the checked status and the wrappers
        between (half the cost); None for anything else (the general path takes it)."""
        sim = self._at_once
        listed = sim.checked_list(forces)
        if listed is None:
            return None
        _, applied, saturated = listed
        levels = self.driver.level(applied)
        sim.hold(levels, saturated)
        t = sim.time
        for f in self.on_applied:
            f(t, levels)
        return saturated

    def _drive(self, end: float) -> None:
        """Step to each change of the driver's force due before ``end`` and hold it there."""
        for t, forces, saturated in self.driver.due(end):
            if t > self.sim.time:
                self._integrate(t - self.sim.time)
            self._hold(forces, saturated)

    def _hold(self, forces: list, saturated) -> None:
        """Hold the driver's output: forces, or the stacks' voltages, whose effective
        voltages (through the hysteresis and the creep) are the engine's input."""
        if self.stacks:
            forces = self.stacks.apply(forces)
        self._set_inputs(forces, saturated)

    def _creep(self, dt: float) -> None:
        """After a step of dt: the stacks' creep moves on, and the effective voltages it
        gives are held over the next step (flexgripper.piezo.creep)."""
        self._set_inputs(self.stacks.creep(dt), self.sim.saturated, through_driver=False)

    def _set_inputs(self, forces: list, saturated, through_driver: bool = True) -> None:
        """The engine's inputs from now: held, or reached through the driver's lag (which
        starts from the force applied now); a stack's creep is not the driver's."""
        if through_driver and self.added.lag is not None:
            self.added.retarget(forces, self.sim.command,
                                self.grip is not None and self.sim.placed)
        self.sim.hold(forces, saturated)
        for f in self.on_applied:
            f(self.sim.time, forces)

    def _refuse(self, exc: CommandError) -> None:
        self.refused += 1
        self._bad_burst += 1
        if self._bad_burst == 1:   # once per burst: a flood of bad commands is one line
            self.log("warn", f"refused {exc} (further bad commands are counted, not "
                             f"logged, until a good one arrives)")
