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

from .channel import Chain, compiled, straight_lines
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
        straight = [c is None or "read" in vars(c) for c in (self.displacement, self.strain)]
        if all(straight):
            self.read = self._straight_read()        # both chains in one straight line

    def _straight_read(self):
        """:meth:`read` of chains without latency as one generated function: the
        displacement chain's and the strain chain's straight lines
        (flexgripper.sensing.channel) with the gauges' strains of the sample inline, in
        the order read takes them (test_sensing: the same readings to the bit)."""
        names: dict = {}
        lines = ["def read(t, values):"]
        lines += straight_lines(self.displacement, "d", [f"values[{self.index}]"], names)
        if self.strain is None:
            lines.append("    return d_y0, None")
        else:
            truth = []
            for i, ((r0, r1, r2), c) in enumerate(self._strain):
                names.update({f"R{i}_0": r0, f"R{i}_1": r1, f"R{i}_2": r2})
                truth.append(f"R{i}_0 * values[{c}] + R{i}_1 * values[{c + 1}] + "
                             f"R{i}_2 * values[{c + 2}]")
            lines += [f"    g{i} = {e}" for i, e in enumerate(truth)]
            lines += straight_lines(self.strain, "s", [f"g{i}" for i in range(len(truth))],
                                    names)
            lines.append("    return d_y0, [" + ", ".join(
                f"s_y{i}" for i in range(self.strain.k)) + "]")
        return compiled(lines, names)["read"]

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
