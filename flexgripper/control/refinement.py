"""Step 3 of the fit (:func:`flexgripper.control.era.identify`): output-error refinement.
The continuous model is a sum of modes (:class:`~flexgripper.control.modal_tf._Modal`)
simulated exactly with the zero-order hold; its simulation error on the estimation data
(:class:`_Estimation`) is minimised by ``scipy.optimize.least_squares`` over (ln w, ln zeta)
of each mode and ln a of each real pole, the gains solved linearly inside (variable
projection), from the best starts (:class:`_Start`) of ERA (:func:`_best`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aliasing import _place
from .modal_tf import _basis, _Modal


@dataclass(frozen=True)
class _Estimation:
    """The record split for fitting: the force deviation u [N] over the whole record and its
    first ``n_est`` samples ``ue``, the output there ``ye`` (``valid``: its finite samples),
    the output's scale; and the modal gains of given poles fitted on them (linear least
    squares: the inner problem of the variable projection)."""

    u: np.ndarray
    ue: np.ndarray
    ye: np.ndarray
    valid: np.ndarray
    scale: float
    n_est: int
    dt: float
    feedthrough: bool

    @property
    def samples(self) -> int:
        """The estimation samples with a finite output."""
        return int(self.valid.sum())

    def solve(self, pairs, reals):
        """(gains theta, regressors B) of the modes (w, zeta) and real poles a, least squares."""
        B = _basis(pairs, reals, self.ue, self.dt, self.feedthrough)[self.valid]
        theta, *_ = np.linalg.lstsq(B, self.ye[self.valid], rcond=None)
        return theta, B

    def residual(self, pairs, reals) -> np.ndarray:
        """The simulation error of the best gains at these poles, over the output's scale."""
        theta, B = self.solve(pairs, reals)
        return (B @ theta - self.ye[self.valid]) / self.scale

    def cost(self, pairs, reals) -> float:
        """The sum of squares of :meth:`residual`."""
        return float(np.sum(self.residual(pairs, reals) ** 2))


@dataclass(frozen=True)
class _Start:
    """Continuous poles to refine from, their cost, and the ERA order they came from."""

    cost: float
    pairs: list
    reals: list
    era_order: int


def _pack(pairs, reals) -> np.ndarray:
    """The refinement's parameters: ln w, ln zeta of each pair, ln a of each real pole."""
    return np.array([v for w, zz in pairs for v in (math.log(w), math.log(zz))]
                    + [math.log(a) for a in reals])


def _unpack(x, npairs):
    """(pairs (w, zeta), real poles a) of the parameters :func:`_pack` made."""
    pr = [(math.exp(x[2 * i]), math.exp(x[2 * i + 1])) for i in range(npairs)]
    rl = [math.exp(v) for v in x[2 * npairs:]]
    return pr, rl


def _bounds(npairs: int, nreals: int, dt: float):
    """(lower, upper) of the parameters: ln w within [1 mHz, 1000 fs], ln zeta within
    [1e-5, 1e3] -- a spurious mode fitting noise cannot drift off to zero damping or
    infinite frequency."""
    lw = (math.log(2 * math.pi * 1e-3), math.log(2 * math.pi * 1e3 / dt))
    lz = (math.log(1e-5), math.log(1e3))
    lo = np.array([b for _ in range(npairs) for b in (lw[0], lz[0])] + [lw[0]] * nreals)
    hi = np.array([b for _ in range(npairs) for b in (lw[1], lz[1])] + [lw[1]] * nreals)
    return lo, hi


def _refined(est: _Estimation, x, npairs: int):
    """scipy's least_squares solution from x: the parameters with the least simulation error
    on the estimation data, the gains solved linearly inside (variable projection)."""
    from scipy.optimize import least_squares

    lo, hi = _bounds(npairs, x.size - 2 * npairs, est.dt)

    def residual(x):
        return est.residual(*_unpack(x, npairs))

    return least_squares(residual, np.clip(x, lo + 1e-9, hi - 1e-9),
                         bounds=(lo, hi), method="trf", x_scale=1.0, xtol=1e-10,
                         ftol=1e-10, gtol=1e-10, max_nfev=40 * (x.size + 1))


def _best(est: _Estimation, starts: list, hints: list, refine: bool):
    """(pairs, real poles, the refinement's solution or None, ERA order of the start) of the
    best of the two best starts refined (of the best start alone without ``refine``)."""
    best = None
    for start in starts[:2 if refine else 1]:
        pr = start.pairs
        if hints:                   # the cost is the same on every branch: place them now
            pr = _place(pr, hints, est.dt)
        x = _pack(pr, start.reals)
        sol = _refined(est, x, len(pr)) if refine else None
        if sol is not None:
            x = sol.x
        c1 = est.cost(*_unpack(x, len(pr)))
        if best is None or c1 < best[0]:
            best = (c1, x, len(pr), sol, start.era_order)
    _, x, npairs, sol, era_order = best
    pairs, reals = _unpack(x, npairs)
    return pairs, reals, sol, era_order


def _modal(est: _Estimation, pairs, reals) -> _Modal:
    """The modal model at these poles, its gains by least squares on the estimation data."""
    theta, _ = est.solve(pairs, reals)
    k = 0
    mp = []
    for w, zz in pairs:
        mp.append((w, zz, float(theta[k]), float(theta[k + 1])))
        k += 2
    mr = []
    for a in reals:
        mr.append((a, float(theta[k])))
        k += 1
    d = float(theta[k]) if est.feedthrough else 0.0
    return _Modal(tuple(mp), tuple(mr), d)
