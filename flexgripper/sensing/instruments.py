"""The device's instruments: what its sensors read of each sample, and their messages.

- ``point_c_measured`` (geometry_msgs/PoseStamped): the displacement sensor's reading along
  the controlled axis, added to the rest pose of point C; the axes the sensor does not
  measure hold their rest values. ``point_c`` stays the ground truth.
- ``strain`` (std_msgs/Float64MultiArray): one strain [-] per gauged hinge, in the order of
  the mechanism file's ``sensors.strain_gauges``; ``layout.dim[0].label`` names them
  (comma-separated). It is published with each sample, with ``point_c_measured``.

With ``ideal`` every reading is the truth itself, to the bit.

A gauge reads the surface strain at its hinge's neck (the surface point of largest bending
stress per unit moment), from the hinge model's surface stress: strain = sigma_t / E in plane
stress (sigma_t (1 - nu^2) / E in plane strain). A quarter bridge reads the top face; half and
full bridges, with gauges on both faces, read the bending strain (top - bottom) / 2.
"""

from __future__ import annotations

import math

import numpy as np

from .channel import Chain
from .spec import SensorsSpec

__all__ = ["Instruments"]


def _neck_rows(hinge_model):
    """(top, bottom) strain per unit end load (3,) at the neck's two surface points."""
    hm = hinge_model
    S = np.asarray(hm.stress_matrix, float)
    E, nu = hm.material.youngs_modulus, hm.material.poisson_ratio
    if hm.plane == "strain":     # the stored stress is von Mises: |sigma_t| sqrt(1 - nu + nu^2)
        S = S / math.sqrt(1.0 - nu + nu * nu) * (1.0 - nu * nu)
    rows = []
    for side in (1, -1):
        on = np.flatnonzero(np.asarray(hm.stress_side) == side)
        i = on[np.argmax(np.abs(S[on, 2]))]
        rows.append(S[i] / E)
    return rows


class Instruments:
    """The sensors of one device (``sensors``: the mechanism's, parsed), seeded by ``seed``."""

    def __init__(self, model, sensors: SensorsSpec, seed: int, ideal: bool = False):
        self.spec = sensors
        self.ideal = ideal
        name, self.axis = model.spec.controlled_output
        self.point = name
        n = 3 * len(model.hinges) + len(model.actuator_names)
        self.index = 3 * n + self.axis                       # in the sample's values
        d = sensors.displacement
        self.displacement = Chain("displacement", seed, d.noise_density, d.bandwidth, d.range,
                                  d.adc_bits, d.latency, d.bias, d.drift, ideal)
        gauges = sensors.strain_gauges
        self.gauge_names = [g.hinge for g in gauges]
        order = {h.name: i for i, h in enumerate(model.hinges)}
        hinges = {h.name: h for h in model.hinges}
        # per gauge: its reading per unit hinge load (Fx, Fy, Mz), and where the hinge's
        # efforts are in a sample's values
        self._strain = []
        for g in gauges:
            top, bottom = _neck_rows(hinges[g.hinge].model)
            row = top if g.arms == 1 else 0.5 * (top - bottom)
            self._strain.append((tuple(map(float, row)), 2 * n + 3 * order[g.hinge]))

        def field(key):
            return [getattr(g, key) for g in gauges]

        self.strain = Chain("strain", seed, [g.noise_density for g in gauges],
                            field("bandwidth"), field("range"), field("adc_bits"),
                            field("latency"), field("bias"), field("drift"), ideal) \
            if gauges else None

    def reset(self) -> None:
        self.displacement.reset()
        if self.strain is not None:
            self.strain.reset()

    def true_strain(self, values) -> list:
        """The gauges' strains [-] of a sample's values (sample_map's order)."""
        return [r0 * values[c] + r1 * values[c + 1] + r2 * values[c + 2]
                for (r0, r1, r2), c in self._strain]

    def read(self, t: float, values) -> tuple:
        """(displacement reading [m or rad], strain readings or None) of a sample."""
        d = self.displacement.read(t, (values[self.index],))[0]
        s = self.strain.read(t, self.true_strain(values)) if self.strain is not None else None
        return d, s

    def describe(self) -> dict:
        """What a recording stores of the models: the sensors and whether they were ideal."""
        return {"ideal": self.ideal, **self.spec.to_dict()}
