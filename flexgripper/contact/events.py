"""The first instant one of a piece's functionals reaches zero, certified.

Each functional is g_i(t) = c0 + c1 t + c2 t^2 + Re(sum_j w_ij e^(lam_j t)) (the closed-form
response of a piece, :mod:`.system`). Two lower bounds over what is left of the step:

- global: the polynomial's minimum less sum_j |w_ij e^(lam_j t)| (times e^(Re lam_j T) where
  a mode grows); a functional it clears cannot reach zero in this step;
- local: g + g' tau - M2 tau^2 / 2, with M2 bounding |g''|, stays positive up to its root.

The search advances conservatively: from t it steps by the least local root over the
functionals not yet cleared, which cannot pass a zero of any of them; near a crossing the
step is Newton's from below, so a zero is reached to ``XTOL`` in a handful of steps, and a
graze (a dip that turns before zero) is stepped over without being missed. No step tunnels
through the object.
"""

from __future__ import annotations

import numpy as np

__all__ = ["earliest_zero", "cleared", "XTOL"]

#: the events' time resolution [s]
XTOL = 1e-13
_MAX_ITER = 200000


def _poly_min(c0, c1, c2, t0, t1):
    """Minimum of c0 + c1 t + c2 t^2 over [t0, t1], elementwise."""
    p0 = c0 + t0 * (c1 + t0 * c2)
    p1 = c0 + t1 * (c1 + t1 * c2)
    low = np.minimum(p0, p1)
    with np.errstate(divide="ignore", invalid="ignore"):
        tv = np.where(c2 > 0, -c1 / (2.0 * np.where(c2 > 0, c2, 1.0)), t0)
    inside = (c2 > 0) & (tv > t0) & (tv < t1)
    pv = c0 + tv * (c1 + tv * c2)
    return np.where(inside, np.minimum(low, pv), low)


def cleared(c0, c1, c2, W, lam, T: float) -> bool:
    """Whether the global bound clears every functional over [0, T]."""
    if c0.size == 0:
        return True
    grow = np.exp(np.maximum(lam.real, 0.0) * T)
    return bool(np.all(_poly_min(c0, c1, c2, 0.0, T) - np.abs(W) @ grow > 0.0))


def earliest_zero(c0, c1, c2, W, lam, T: float, start: float = 0.0):
    """(t, indices) of the first zero in (start, T] of the functionals (all > 0 at start),
    with every functional at zero there within ``XTOL``; None when none reaches zero."""
    active = np.arange(c0.size)
    absW = np.abs(W)
    l2 = np.abs(lam) ** 2
    Wl = W * lam
    grow_re = np.maximum(lam.real, 0.0)
    t = start
    for _ in range(_MAX_ITER):
        e = np.exp(lam * t)
        ea = np.abs(e) * np.exp(grow_re * (T - t))
        Wa = W[active]
        a0, a1, a2 = c0[active], c1[active], c2[active]
        amp = absW[active] @ ea
        keep = _poly_min(a0, a1, a2, t, T) - amp <= 0.0
        if not keep.any():
            return None
        active, Wa, a0, a1, a2, amp = (active[keep], Wa[keep], a0[keep], a1[keep], a2[keep],
                                       amp[keep])
        g = a0 + t * (a1 + t * a2) + (Wa @ e).real
        d = a1 + 2.0 * a2 * t + (Wl[active] @ e).real
        M2 = 2.0 * np.abs(a2) + (absW[active] * l2) @ ea + 1e-300
        g = np.maximum(g, 0.0)
        sq = np.sqrt(d * d + 2.0 * M2 * g)
        # the positive root of g + d tau - M2 tau^2 / 2, in the form that does not cancel
        # (an approach nearly on a straight line: 2 M2 g << d^2)
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(d < 0.0, 2.0 * g / (sq - d), (d + sq) / M2)
        k = int(np.argmin(tau))
        if tau[k] < XTOL:
            hits = active[tau < max(XTOL, 4.0 * tau[k])]
            return t + float(tau[k]), hits.tolist()
        t += float(tau[k])
        if t >= T:
            return None
    raise RuntimeError("contact event search did not converge")   # pragma: no cover
