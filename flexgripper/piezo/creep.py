"""Logarithmic creep of a piezo stack, as a linear creep operator (a Prony series).

After a voltage step a stack's extension keeps growing about ``gamma`` of itself per decade
of time, L(t) = L(t0) (1 + gamma log10(t / t0)) (t0 = 0.1 s, gamma 1 to 2 %). The operator
u = g0 h + sum_k c_k z_k, z_k' = (h - z_k) / tau_k on the hysteresis' output h, with time
constants at every half decade from t0 to t1 and nonnegative weights fitted to that law
over [t0, t1] (scipy's nnls), reproduces it there and settles beyond t1: the stack's stroke
per volt is its extension t0 after a step, the datasheet's.

Each element is advanced exactly for any step (z_k relaxes by exp(-dt / tau_k)); the node
holds the creep's output over a step, so within a step it lags by at most
sum_k c_k |h - z_k| dt / tau_k, 1 % of the creep's change per step at 1 kHz.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Creep", "creep_weights"]


def creep_weights(gamma: float, t0: float, t1: float):
    """(g0, [(tau_k, c_k)]) of the operator fitted to L(t)/L(t0) = 1 + gamma log10(t/t0)."""
    decades = math.log10(t1 / t0)
    taus = t0 * 10.0 ** np.arange(0.0, decades + 0.25, 0.5)
    t = t0 * 10.0 ** np.linspace(0.0, decades, 200)
    A = np.hstack([np.ones((t.size, 1)), 1.0 - np.exp(-t[:, None] / taus[None, :])])
    target = 1.0 + gamma * np.log10(t / t0)
    A[0] *= 100.0                      # the stroke at t0 is the datasheet's: hold it there
    target[0] *= 100.0
    from scipy.optimize import nnls

    x, _ = nnls(A, target)
    return float(x[0]), [(float(a), float(c)) for a, c in zip(taus, x[1:]) if c > 0.0]


class Creep:
    """The creep operator's state in plain floats."""

    def __init__(self, gamma: float, t0: float, t1: float):
        self.g0, elements = creep_weights(gamma, t0, t1)
        self.taus = [tau for tau, _ in elements]
        self.weights = [c for _, c in elements]
        self.z = [0.0] * len(self.taus)
        self._decay = {}

    @property
    def dc_gain(self) -> float:
        """Extension at rest (t -> infinity) over that t0 after a step."""
        return self.g0 + sum(self.weights)

    def output(self, h: float) -> float:
        return self.g0 * h + sum(c * z for c, z in zip(self.weights, self.z))

    def advance(self, h: float, dt: float) -> None:
        """Relax the elements toward ``h`` for ``dt`` [s], exactly."""
        decay = self._decay.get(dt)
        if decay is None:
            decay = [math.exp(-dt / tau) for tau in self.taus]
            if len(self._decay) < 16:
                self._decay[dt] = decay
        self.z = [h + (z - h) * e for z, e in zip(self.z, decay)]

    def reset(self) -> None:
        self.z = [0.0] * len(self.taus)
