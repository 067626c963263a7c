"""A device's piezo stacks (flexgripper.piezo) in its node logic: the voltages the driver
holds through each stack's hysteresis and creep to the engine's effective voltages, and the
stacks' forces watched against their limits."""

from __future__ import annotations

from ..piezo import Stack

__all__ = ["StackDrive"]


class StackDrive:
    """The stacks of one device (``actuators: ideal``: linear stacks without creep)."""

    def __init__(self, model, ideal: bool, log):
        self.stacks = [Stack(a.stack, ideal=ideal) for a in model.spec.actuators]
        self.creeping = any(s.creep is not None for s in self.stacks)
        self.log = log
        self.overloads = 0                # samples a stack's force left its limits

    def __iter__(self):
        return iter(self.stacks)

    @property
    def voltages(self) -> list:
        return [s.voltage for s in self.stacks]

    def apply(self, volts) -> list:
        """Hold the voltages [V]: the effective voltages the engine takes from now."""
        return [s.apply(v) for s, v in zip(self.stacks, volts)]

    def creep(self, dt: float) -> list:
        """The creep after a step of dt [s]: the effective voltages for the next step."""
        for s in self.stacks:
            s.advance(dt)
        return [s.effective for s in self.stacks]

    def check(self, forces) -> None:
        """Count a sample where a stack pushes beyond its blocking force or pulls beyond its
        pull limit (it would crack or come loose: the model no longer holds)."""
        for f, s in zip(forces, self.stacks):
            if f > s.spec.blocking_force or f < -s.spec.pull_limit:
                self.overloads += 1
                if self.overloads == 1:
                    self.log("warn", f"a piezo stack's force {f:.4g} N is beyond its limits "
                                     f"[-{s.spec.pull_limit:g}, {s.spec.blocking_force:.4g}] N "
                                     f"(counted in diagnostics)")
                return

    def reset(self) -> None:
        for s in self.stacks:
            s.reset()
