"""What adds to a device's engine state by superposition (free of contact the mechanism is
linear): the driver's first-order lag (:mod:`flexgripper.dynamics.lag`), the floor's
vibration and the thermal drift (:mod:`flexgripper.disturbance`)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Superposed"]


class Superposed:
    """The device's lag, floor and drift, each None when off."""

    def __init__(self, model, engine, params: dict, driver, point: str):
        self.engine, self.point = engine, point
        self.lag = None
        if driver is not None and driver.spec.tau is not None:
            from ..dynamics.lag import LagResponse

            self.lag = LagResponse(engine, [driver.spec.tau] * len(model.actuator_names))
        self.floor = self.thermal = None
        if params["floor"] != "none":
            from ..disturbance import Floor, FloorResponse

            source = Floor(params["floor"], params["noise_seed"], 1.0 / params["publish_rate"])
            self.floor = FloorResponse(model, source, point, params["max_frequency"],
                                       params["full_model"])
        if params["temperature_step"] != 0.0:
            from ..disturbance import ThermalDrift
            from ..errors import InputError

            if model.stacks:
                raise InputError(["temperature_step: a thermal drift of a mechanism with a "
                                  "piezo stack is not modelled (the stack's expansion "
                                  "differs from the piece's and would load the hinges)"])

            self.thermal = ThermalDrift(model, params["temperature_step"],
                                        params["temperature_time_constant"])
        self.disturbed = self.floor is not None or self.thermal is not None
        self.stepping = self.lag is not None or self.floor is not None   # (step() has work)
        self._stress_maps = {}            # step length -> (held forces', lag's) stacked maps
        self.clock = 0.0                  # the environment's time at the device's time 0

    def retarget(self, new: list, old: list, placed: bool = False) -> None:
        """The engine's inputs change from ``old`` to ``new``: the lag starts from the force
        applied now (while an object is placed there is no lag: the force acts at once)."""
        if self.lag is not None and not placed:
            self.lag.retarget(np.subtract(new, old))

    def fold(self, sim):
        """Before an object is placed: the lag's share of the modes goes into the device's
        own state (the contact steps that one alone), and the force reaches its command at
        once. Returns what undoes it (a placement refused)."""
        if self.lag is None:
            return lambda: None
        m2 = 2 * self.engine.size
        z, lag = sim.z[:m2].copy(), self.lag.z.copy()
        sim.z[:m2] += self.lag.z[:m2]
        self.lag.reset()

        def undo():
            sim.z[:m2] = z
            self.lag.z[:] = lag
        return undo

    def lagging(self, placed: bool) -> bool:
        """Whether the lag has a share to add now (none while an object is placed)."""
        return self.lag is not None and not placed and bool(self.lag.z.any())

    def step(self, t0: float, dt: float, sim=None, placed: bool = False, z0=None) -> None:
        """From the device's time t0 by dt [s], beside its simulator ``sim``: the lag's
        share (none while an object is placed) and the floor's step. With ``z0``, the state
        ``sim`` started the step from, the stress of the sum is checked at the instants the
        simulator checks its own at (:meth:`stress_peak`). Time runs on over a reset (the
        floor's and the drift's clock)."""
        if self.lag is not None and not placed:
            if sim is not None and z0 is not None:
                sim.note_stress(self.stress_peak(z0, self.lag.z, dt))
            self.lag.step(dt)
        if self.floor is not None:
            self.floor.step(self.clock + t0, dt)

    def stress_peak(self, z0, lag0, dt: float) -> float:
        """The peak stress ratio of the held forces' state plus the lag's over a step of dt
        from z0 and lag0, at the engine's checked instants of the step (its end included):
        one product each with their stacked maps, made once per step length."""
        maps = self._stress_maps.get(dt)
        if maps is None:
            eng = self.engine
            n = eng.stress_instants(dt)
            S = eng.stress_matrix
            maps = (np.vstack(eng.stress_maps(dt)),
                    np.vstack([S @ T for T in self.lag.instant_maps(dt, n)]))
            if len(self._stress_maps) < 16:
                self._stress_maps[dt] = maps
        return float(np.abs(maps[0] @ z0 + maps[1] @ lag0).max())

    def state(self, z: np.ndarray) -> np.ndarray:
        """The engine state with the lag's share."""
        return z if self.lag is None else z + self.lag.z

    def disturbance(self, t: float, size: int) -> np.ndarray:
        """What the floor and the thermal drift add to the sample at t [s]."""
        d = self.floor.values() if self.floor is not None else np.zeros(size)
        if self.thermal is not None:
            d[-3:-1] += self.thermal.offset(self.point, self.clock + t)
        return d

    def replay(self, inputs: np.ndarray, times, dt: float, axis: int) -> np.ndarray:
        """What the lag, the floor and the drift add to the controlled point's ``axis`` (0 x,
        1 y, 2 theta) at a recording's samples ``times`` [s] (from the device's time 0, ``dt``
        apart), ``inputs[k]`` the engine's inputs over [t_k, t_k + dt): the share a device
        of these parameters added to its samples, for a re-simulation."""
        row = self.engine.controlled_row
        out = np.zeros(len(times))
        prev, now = np.zeros(inputs.shape[1]), 0.0
        for k, t in enumerate(times):
            if t > now:
                self.step(now, dt if k else t - now)
                now = t
            if self.lag is not None:
                out[k] = row @ self.lag.z
                self.retarget(inputs[k], prev)
                prev = inputs[k]
            if self.disturbed:
                out[k] += self.disturbance(t, 3)[axis - 3]
        return out

    def reset(self, elapsed: float) -> None:
        """The device back at rest after ``elapsed`` [s] of its time: the lag's and the
        floor's response go, the floor's signal and the temperature run on (from the
        floor's next sample: the device's steps stay on its grid)."""
        if self.floor is not None:
            T = self.floor.floor.period
            elapsed = math.ceil(elapsed / T - 1e-9) * T
        self.clock += elapsed
        for part in (self.lag, self.floor):
            if part is not None:
                part.reset()
