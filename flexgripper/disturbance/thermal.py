"""A slow thermal drift of the gripper: a uniform change of its temperature.

The piece warms (or cools) toward a new temperature, dT(t) = step (1 - exp(-t / tau)): the
lab's air after a change, or the gripper's own warm-up. A uniform temperature change of a
piece free to expand about its clamp strains nothing and loads no hinge: every point p
moves by alpha dT (p - p0), alpha the material's thermal expansion and p0 the clamp (the
grounded bodies' centroid). So the drift adds to the output points' positions, exactly, and
to nothing else; the sensor reads it, as it would the piece's expansion on a bench.

For the paper's gripper, symmetric about x = 0 where it is clamped, point C (75 um off the
axis) drifts 1.8 nm/K along x, its controlled axis, and 0.22 um/K along y.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = ["ThermalDrift"]


class ThermalDrift:
    """The outputs' thermal displacement [m] at a time, for one model."""

    def __init__(self, model, step: float, time_constant: float):
        alpha = model.spec.material.thermal_expansion
        if alpha is None:
            raise InputError([f"temperature_step: the material {model.spec.material.name!r} "
                              f"has no thermal_expansion [1/K] to drift with"])
        grounded = [b for b in model.spec.bodies if b.grounded]
        m = sum(b.mass for b in grounded)
        self.origin = sum(b.mass * np.asarray(b.centroid) for b in grounded) / m
        self.alpha, self.step, self.tau = float(alpha), float(step), float(time_constant)
        self.points = {o.name: np.asarray(o.point, float) - self.origin
                       for o in model.spec.outputs}

    def temperature(self, t: float) -> float:
        """The temperature change at t [s] [K]."""
        return self.step * -math.expm1(-t / self.tau)

    def offset(self, name: str, t: float) -> tuple:
        """(dx, dy) of output ``name`` at t [s] [m]."""
        d = self.alpha * self.temperature(t) * self.points[name]
        return float(d[0]), float(d[1])
