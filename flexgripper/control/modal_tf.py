"""The model behind an identified transfer function, private to the identification: a sum of
second-order modes, first-order ones and an optional feedthrough (:class:`_Modal`), simulated
exactly with the zero-order hold (its regressor columns: :func:`_basis`), and the modal form
of a transfer function read back from a file (:func:`_modal_from`). Shared by the fit
(:mod:`flexgripper.control.era`) and the result and its file
(:mod:`flexgripper.control.identified`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


# ============================================================================================
# the model: a sum of modes, simulated exactly with the zero-order hold


@dataclass(frozen=True)
class _Modal:
    """G(s) = sum_i w_i^2 (g_i + h_i s / w_i) / (s^2 + 2 zeta_i w_i s + w_i^2)
    + sum_j g_j a_j / (s + a_j) + d  [output per N]."""

    pairs: tuple = ()          # (w [rad/s], zeta, g, h)
    reals: tuple = ()          # (a [1/s], g)
    d: float = 0.0

    @property
    def order(self) -> int:
        return 2 * len(self.pairs) + len(self.reals)

    @property
    def dc_gain(self) -> float:
        return float(sum(p[2] for p in self.pairs) + sum(r[1] for r in self.reals) + self.d)

    def polynomials(self):
        """(numerator, denominator), descending powers of s, denominator monic."""
        terms = [(np.array([h * w, g * w * w]), np.array([1.0, 2 * z * w, w * w]))
                 for w, z, g, h in self.pairs]
        terms += [(np.array([g * a]), np.array([1.0, a])) for a, g in self.reals]
        den = np.array([1.0])
        for _, dd in terms:
            den = np.polymul(den, dd)
        num = np.zeros(1)
        for i, (nn, _) in enumerate(terms):
            rest = np.array([1.0])
            for j, (_, dd) in enumerate(terms):
                if j != i:
                    rest = np.polymul(rest, dd)
            num = np.polyadd(num, np.polymul(nn, rest))
        if self.d:
            num = np.polyadd(num, self.d * den)
        return np.trim_zeros(num, "f") if np.any(num) else np.zeros(1), den

    def poles(self) -> list:
        out = []
        for w, z, _, _ in self.pairs:
            if z < 1:
                out.append(complex(-z * w, w * math.sqrt(1 - z * z)))
            else:
                r = w * math.sqrt(z * z - 1)
                out += [complex(-z * w + r, 0.0), complex(-z * w - r, 0.0)]
        out += [complex(-a, 0.0) for a, _ in self.reals]
        return out

    def simulate(self, u, dt) -> np.ndarray:
        """y[k] at t_k, before u[k] acts, from rest (u: force deviation, held)."""
        B = _basis([(w, z) for w, z, _, _ in self.pairs], [a for a, _ in self.reals],
                   np.asarray(u, dtype=float), dt, bool(self.d))
        theta = [v for _, _, g, h in self.pairs for v in (g, h)]
        theta += [g for _, g in self.reals]
        if self.d:
            theta.append(self.d)
        return B @ np.asarray(theta) if theta else np.zeros(len(u))


def _basis(pairs, reals, u, dt, feedthrough) -> np.ndarray:
    """Columns: responses (sampled before each new force) to u of w^2/(s^2+2 zeta w s+w^2),
    w s/(...) per pair, a/(s+a) per real pole, and u delayed one sample (feedthrough)."""
    from scipy.signal import lfilter

    from ..dynamics.zoh import zoh_states

    cols = []
    if pairs:
        w = np.array([p[0] for p in pairs])
        Q, V = zoh_states(w, np.array([p[1] for p in pairs]), dt, u)
        for i in range(w.size):
            cols += [w[i] * w[i] * Q[i], w[i] * V[i]]
    for a in reals:
        al = math.exp(-a * dt)
        cols.append(lfilter([0.0, 1.0 - al], [1.0, -al], u))
    if feedthrough:
        cols.append(np.concatenate([[0.0], u[:-1]]))
    return np.column_stack(cols) if cols else np.zeros((u.size, 0))


def _modal_from(num, den, poles) -> _Modal | None:
    """The modal form (pairs, real poles, d) of num/den at its listed poles (residues)."""
    num = num / den[0]
    den = den / den[0]
    d = 0.0
    if num.size == den.size:
        d = float(num[0])
        num = np.polysub(num, d * den)
    dden = np.polyder(den)
    pairs, reals = [], []
    for q in poles:
        s = q.s
        dv = np.polyval(dden, s)
        if abs(dv) < 1e-12 * max(abs(np.polyval(np.abs(dden), abs(s))), 1e-300):
            return None
        r = np.polyval(num, s) / dv
        if s.imag > 0:
            w = abs(s)
            pairs.append((w, -s.real / w, float(-2.0 * (r * np.conj(s)).real / (w * w)),
                          float(2.0 * r.real / w)))
        else:
            a = -s.real
            reals.append((a, float(r.real / a)))
    return _Modal(tuple(pairs), tuple(reals), d)
