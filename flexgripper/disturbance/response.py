"""The mechanism's response to its floor's vibration, beside the actuators' (free air).

The DOFs are displacements relative to the base (the clamp), so a base acceleration a_b
enters as the inertial load -M r a_b, r the rigid translation of every DOF (1 on the x or
y of each point, 0 on angles and on the bodies' fixed-interface modes). Free of contact the
mechanism is linear, and its response to the floor adds to the actuators': a simulator of
its own, on an engine whose two inputs are (ax, ay), steps beside the device's, exact for
the held acceleration (its changes every ``period`` split its steps), and its sample adds
to the device's. With an object gripped the contact is not linear: the floor's response is
still added, but it does not press on the object (noted in the diagnostics).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..dynamics import Engine

__all__ = ["FloorResponse", "rigid_translation"]


def rigid_translation(model) -> np.ndarray:
    """(ndof, 2): every DOF under a unit rigid translation along x, then y."""
    r = np.zeros((model.ndof, 2))
    for i, name in enumerate(model.dof_names):
        axis = name.rsplit(".", 1)[-1]
        if axis in ("x", "y"):
            r[i, "xy".index(axis)] = 1.0
    return r


class FloorResponse:
    """The floor's share of a device's sample (see the module docstring)."""

    def __init__(self, model, floor, point: str, max_frequency=None, full=False):
        from ..nodes.samples import sample_map

        G = -model.M @ rigid_translation(model)
        self.engine = Engine.build(dataclasses.replace(model, input_matrix=G),
                                   max_frequency=max_frequency, full=full)
        self.sim = self.engine.new()
        self.floor = floor
        self.map = sample_map(self.engine, point, commands=False)
        self.k = -1                       # the floor sample held
        self.sum_sq, self.samples = 0.0, 0

    def step(self, t0: float, dt: float) -> None:
        """Advance from t0 by dt [s], the acceleration changing at its sample instants (a
        step within one sample, the usual one, is one step of the same length)."""
        T = self.floor.period
        end = t0 + dt
        k, last = self._index(t0), self._index(end) - (1 if end % T < 1e-9 * T else 0)
        if k >= last:
            self._hold(k)
            self.sim.step(dt)
            return
        t = t0
        while t < end:
            k = self._index(t)
            self._hold(k)
            nxt = min(end, (k + 1) * T)
            if nxt - t > 1e-12 * T:
                self.sim.step(nxt - t)
            t = nxt

    def _index(self, t: float) -> int:
        return int(math.floor(t / self.floor.period + 1e-9))

    def _hold(self, k: int) -> None:
        if k != self.k:
            self.k = k
            a = self.floor.at(k)
            self.sim.hold(a, (False, False))
            self.sum_sq += a[0] * a[0] + a[1] * a[1]
            self.samples += 1

    def values(self) -> np.ndarray:
        """Its share of the device's sample (sample_map's layout)."""
        return self.map @ self.sim.z

    @property
    def rms_acceleration(self) -> float:
        """RMS of |a| over the floor samples so far [m/s^2]."""
        return math.sqrt(self.sum_sq / self.samples) if self.samples else 0.0

    def reset(self) -> None:
        self.sim.reset()
        self.k = -1
        self.sum_sq, self.samples = 0.0, 0
