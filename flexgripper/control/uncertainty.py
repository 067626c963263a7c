"""Confidence intervals of an identified model, from the residuals of its output-error fit.

The fit's parameters are p = (ln w, ln zeta of each mode, ln a of each real pole; the modal
gains theta). Near the optimum the simulation error is linear in them, r(p) ~ r + J dp, with
J = [dr/d(nonlinear) | B / scale] (the first block by central differences of the exact ZOH
simulation, the second the regressors themselves). With white output noise the estimate's
covariance is s^2 (J^T J)^-1, s^2 = |r|^2 / (N - P) (the residuals' variance, N samples, P
parameters), and a level-L interval is +- t_{(1+L)/2, N-P} standard errors:

- a mode's frequency [Hz] and damping ratio: symmetric in the logarithm (so never below 0);
- the static gain, sum of the modes' g: from the gains' covariance block.

The intervals are the noise's: they hold when the model's structure is right (the residuals
are then white). A lag-1 autocorrelation of the residuals above 0.2 is reported in the
notes, the intervals being too narrow then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Interval", "LEVEL", "parameter_intervals"]

LEVEL = 0.95
_STEP = 1e-6              # central-difference step of the log parameters (relative)
_EXP_MAX = 700.0          # exp() of more is beyond a float


@dataclass(frozen=True)
class Interval:
    value: float
    std: float               # standard error
    low: float
    high: float

    def to_dict(self) -> dict:
        return {"value": self.value, "std": self.std, "low": self.low, "high": self.high}

    def __contains__(self, x) -> bool:
        return self.low <= x <= self.high


def _response(est, pairs, reals, theta) -> np.ndarray:
    from .modal_tf import _basis

    B = _basis(pairs, reals, est.ue, est.dt, est.feedthrough)[est.valid]
    return B @ theta / est.scale


def _log_interval(value: float, sd: float, z: float) -> Interval | None:
    """The interval of a positive parameter fitted by its logarithm (standard error ``sd``
    in it), symmetric in the logarithm; None when the data do not bound it (exp(z sd)
    beyond a float)."""
    if not (z * sd < _EXP_MAX and math.log(max(value, 1e-300)) + z * sd < _EXP_MAX):
        return None
    up = math.exp(z * sd)
    return Interval(value, value * sd, value / up, value * up)


def _jacobian(est, x, npairs, theta, B) -> np.ndarray:
    from .refinement import _unpack

    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = _STEP
        up = _response(est, *_unpack(x + d, npairs), theta)
        down = _response(est, *_unpack(x - d, npairs), theta)
        cols.append((up - down) / (2 * _STEP))
    return np.column_stack(cols + [B / est.scale])


def parameter_intervals(est, pairs, reals, origin_samples: int = 0, level: float = LEVEL):
    """({name: Interval}, notes) of the fit at these poles (``est``: the refinement's
    :class:`~flexgripper.control.refinement._Estimation`). Names: ``f<i>`` [Hz] and
    ``zeta<i>`` of each mode by frequency order, ``pole<j>_hz`` of each real pole,
    ``dc_gain`` [output unit per N].

    ``origin_samples`` > 0: the output was measured from the mean of its first so many
    samples (a recording's rest position), which moves every sample alike by that mean's
    noise: the covariance takes it in exactly (it widens the static gain's interval above
    all)."""
    from scipy.stats import t as student

    from .refinement import _pack

    x = _pack(pairs, reals)
    theta, B = est.solve(pairs, reals)
    r = (B @ theta - est.ye[est.valid]) / est.scale
    J = _jacobian(est, x, len(pairs), theta, B)
    N, P = J.shape
    if N <= P + 2:
        return {}, ("too few samples for confidence intervals",)
    s2 = float(r @ r) / (N - P)
    norm = np.linalg.norm(J, axis=0)
    norm[norm == 0] = 1.0
    Jp = np.linalg.pinv(J / norm) / norm[:, None]     # dp = Jp dr (columns of like size)
    cov = Jp @ Jp.T
    if origin_samples > 0:
        # y was taken from the mean m of its first n0 samples, so the residuals move by
        # e - m 1: dp = Jp (I - 1 1_L^T / n0) e, whose covariance adds these terms
        n0 = min(int(origin_samples), N)
        a, b = Jp.sum(axis=1), Jp[:, :n0].sum(axis=1)
        cov = cov - (np.outer(a, b) + np.outer(b, a)) / n0 + np.outer(a, a) / n0
    cov = s2 * cov
    z = float(student.ppf(0.5 + level / 2, N - P))
    out = {}
    order = sorted(range(len(pairs)), key=lambda i: pairs[i][0])
    for k, i in enumerate(order, start=1):
        w, zeta = pairs[i]
        for name, value, j in ((f"f{k}", w / (2 * math.pi), 2 * i),
                               (f"zeta{k}", zeta, 2 * i + 1)):
            sd = math.sqrt(max(cov[j, j], 0.0))
            out[name] = _log_interval(value, sd, z)
    for k, a in enumerate(sorted(reals), start=1):
        j = 2 * len(pairs) + list(reals).index(a)
        sd = math.sqrt(max(cov[j, j], 0.0))
        out[f"pole{k}_hz"] = _log_interval(a / (2 * math.pi), sd, z)
    g = np.zeros(P)                       # the static gain: sum of the g of every term
    nx = x.size
    g[nx:nx + 2 * len(pairs):2] = 1.0
    g[nx + 2 * len(pairs):nx + 2 * len(pairs) + len(reals)] = 1.0
    if est.feedthrough:
        g[-1] = 1.0
    dc = float(g[nx:] @ theta)
    sd = math.sqrt(max(float(g @ cov @ g), 0.0))      # (the gains are in the output's unit)
    out["dc_gain"] = Interval(dc, sd, dc - z * sd, dc + z * sd)
    unbounded = [name for name, iv in out.items() if iv is None]
    notes = (f"the fit's residuals do not bound {', '.join(unbounded)} (a standard error "
             f"in the logarithm past a float's range: the data hardly determine "
             f"{'it' if len(unbounded) == 1 else 'them'}): no {level:.0%} interval",
             ) if unbounded else ()
    return ({name: iv for name, iv in out.items() if iv is not None},
            notes + _whiteness(r, est.ue[est.valid], level))


def _whiteness(r: np.ndarray, u: np.ndarray, level: float, lags: int = 25) -> tuple:
    """A note when the residuals are not the noise alone (the model's structure misses
    something, and the intervals are then too narrow): their autocorrelation at lags 1..25,
    or their correlation with the input at lags 0..25, beyond the 99 % bound 2.58 / sqrt(N)
    of white residuals (the residual tests of system identification)."""
    n = r.size
    if n < 4 * lags:
        return ()
    rn = (r - r.mean()) / (r.std() * n)
    un = (u - u.mean()) / (u.std() or 1.0)
    auto = np.array([np.dot(rn[k:], (r - r.mean())[:-k] / r.std())
                     for k in range(1, lags + 1)])
    cross = np.array([np.dot(rn[k:], un[:n - k]) for k in range(lags + 1)])
    bound = 2.58 / np.sqrt(n)
    worst = max(np.abs(auto).max(), np.abs(cross).max())
    if worst <= 1.5 * bound:          # (a margin: 51 lags, one of them may pass the bound)
        return ()
    what = "with the input" if np.abs(cross).max() >= np.abs(auto).max() else "in time"
    return (f"the fit's residuals are correlated {what} ({worst:.3f}, against "
            f"{bound:.3f} for white noise): the model's structure misses something the data "
            f"hold (another mode, a feedthrough: --order, --feedthrough), and the "
            f"{level:.0%} intervals, which cover the noise alone, are too narrow",)
