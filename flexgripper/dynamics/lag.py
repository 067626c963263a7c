"""The response to a driver's first-order lag, exact, beside a simulator of held forces.

A driver of bandwidth f_c takes its force to each new command c along
f(t) = c + (f0 - c) exp(-t / tau), tau = 1 / (2 pi f_c). Free of contact the mechanism is
linear, so its response to f is its response to the commands held (the device's own
simulator) plus its response to g = f - c, which decays as exp(-t / tau) between commands
and jumps by -(c_new - c_old) at each. For a mode driven by b g0 exp(-t / tau) over a
step h:

    [q, v](h) = E(h) [q, v] + (exp(-h / tau) I - E(h)) k b g0,
    k = -(A + I / tau)^-1 [0, 1] = [1, -1 / tau] / ((1 / tau - zeta w)^2 + w^2 (1 - zeta^2)),

exact for any h (E from :func:`.zoh.oscillator_zoh`; the determinant vanishes only for an
overdamped mode with a pole at -1 / tau, where scipy's expm of the 3 x 3 block takes
over). The state z = [q; v; g] is in the engine's layout, so ``engine.output_matrix @ z``
is its share of every output, the static correction R g included.
"""

from __future__ import annotations


import numpy as np

from .zoh import oscillator_zoh

__all__ = ["LagResponse"]


class LagResponse:
    """The share of a driver's lag in a device's state (see the module docstring)."""

    def __init__(self, engine, taus):
        self.engine = engine
        self.taus = np.asarray(taus, dtype=float)          # (nact,) [s]
        self._m = engine.size
        self._cache = {}
        self.reset()

    def reset(self) -> None:
        self.z = np.zeros(2 * self._m + self.taus.size)

    @property
    def g(self) -> np.ndarray:
        """The applied input minus the command, per actuator (a force [N], or a stack's
        effective voltage [V])."""
        return self.z[2 * self._m:]

    def retarget(self, delta) -> None:
        """A command changed by ``delta`` (per actuator): the force has not moved yet."""
        self.z[2 * self._m:] -= np.asarray(delta, dtype=float)

    def step(self, h: float) -> None:
        E, Wq, Wv, decay = self._coefficients(h)
        m, z = self._m, self.z
        q, v, g = z[:m], z[m:2 * m], z[2 * m:]
        qn = E[0, 0] * q + E[0, 1] * v + Wq @ g
        vn = E[1, 0] * q + E[1, 1] * v + Wv @ g
        z[:m], z[m:2 * m], z[2 * m:] = qn, vn, g * decay

    def instant_maps(self, dt: float, n: int) -> np.ndarray:
        """(n, nz, nz): the lag's state from the start of a step of dt [s] to its instants
        j dt / n, j = 1..n (the engine's :meth:`~.engine.Engine.instant_maps` for the held
        forces), to check the stress of the sum inside the step."""
        m, na = self._m, self.taus.size
        out = np.zeros((n, 2 * m + na, 2 * m + na))
        for j in range(n):
            E, Wq, Wv, decay = self._exact(dt * (j + 1) / n)
            for r, (a, b, W) in enumerate(((E[0, 0], E[0, 1], Wq), (E[1, 0], E[1, 1], Wv))):
                rows = slice(r * m, (r + 1) * m)
                out[j, rows, :m], out[j, rows, m:2 * m] = np.diag(a), np.diag(b)
                out[j, rows, 2 * m:] = W
            out[j, 2 * m:, 2 * m:] = np.diag(decay)
        return out

    def _coefficients(self, h: float):
        got = self._cache.get(h)
        if got is None:
            got = self._exact(h)
            if len(self._cache) < 16:
                self._cache[h] = got
        return got

    def _exact(self, h: float):
        """(E, Wq, Wv, decay) of a step h: the modes' transition, the lag's input to q and
        v per actuator, and its decay (the module docstring's closed form)."""
        eng = self.engine
        w, zeta = eng.omega[:, None], eng.zeta[:, None]
        E, _ = oscillator_zoh(eng.omega, eng.zeta, h)
        inv = 1.0 / self.taus[None, :]                      # (1, nact)
        det = (inv - zeta * w) ** 2 + w * w * (1.0 - zeta * zeta)
        decay = np.exp(-h * inv)                            # (1, nact)
        kq, kv = 1.0 / det, -inv / det                      # (m, nact)
        Hq = decay * kq - (E[0, 0][:, None] * kq + E[0, 1][:, None] * kv)
        Hv = decay * kv - (E[1, 0][:, None] * kq + E[1, 1][:, None] * kv)
        for i, a in zip(*np.nonzero(np.abs(det) < 1e-9 * (w * w + inv * inv))):
            Hq[i, a], Hv[i, a] = self._by_expm(i, a, h)
        return E, Hq * eng.modal_input, Hv * eng.modal_input, decay[0]

    def _by_expm(self, i: int, a: int, h: float) -> tuple:
        """The degenerate mode's response to a unit g0 through its 3 x 3 exponential."""
        from scipy.linalg import expm

        w, zeta, tau = self.engine.omega[i], self.engine.zeta[i], self.taus[a]
        A = np.array([[0.0, 1.0, 0.0], [-w * w, -2.0 * zeta * w, 1.0], [0.0, 0.0, -1.0 / tau]])
        T = expm(A * h)
        return T[0, 2], T[1, 2]
