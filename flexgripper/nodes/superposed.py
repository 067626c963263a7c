"""What adds to a device's engine state by superposition (free of contact the mechanism is
linear): the driver's first-order lag (:mod:`flexgripper.dynamics.lag`), the floor's
vibration and the thermal drift (:mod:`flexgripper.disturbance`)."""

from __future__ import annotations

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

            self.thermal = ThermalDrift(model, params["temperature_step"],
                                        params["temperature_time_constant"])
        self.disturbed = self.floor is not None or self.thermal is not None

    def retarget(self, new: list, old: list, placed: bool) -> None:
        """The engine's inputs change from ``old`` to ``new``: the lag starts from the force
        applied now (with an object placed the force acts at once: the lag's share goes)."""
        if self.lag is not None:
            if placed:
                self.lag.reset()
            else:
                self.lag.retarget([a - b for a, b in zip(new, old)])

    def step(self, sim, dt: float) -> None:
        """After the device's simulator stepped dt: the lag's share and the floor's step
        too; the stress of the lag's sum is checked at the step's end."""
        if self.lag is not None:
            self.lag.step(dt)
            if self.lag.z.any():
                z = sim.z + self.lag.z
                sim.note_stress(float(np.abs(self.engine.stress_matrix @ z).max()))
        if self.floor is not None:
            self.floor.step(sim.time - dt, dt)

    def state(self, z: np.ndarray) -> np.ndarray:
        """The engine state with the lag's share."""
        return z if self.lag is None else z + self.lag.z

    def disturbance(self, t: float, size: int) -> np.ndarray:
        """What the floor and the thermal drift add to the sample at t [s]."""
        d = self.floor.values() if self.floor is not None else np.zeros(size)
        if self.thermal is not None:
            d[-3:-1] += self.thermal.offset(self.point, t)
        return d

    def reset(self) -> None:
        for part in (self.lag, self.floor):
            if part is not None:
                part.reset()
