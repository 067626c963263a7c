"""Exact zero-order-hold discretisation of damped oscillators, vectorised over modes.

A mode q'' + 2 zeta w q' + w^2 q = g f with f held constant over a step h has the exact
solution [q, v](t + h) = E(h) [q, v](t) + G(h) g f, with E = exp(A h),
A = [[0, 1], [-w^2, -2 zeta w]], and G = A^-1 (E - I) [0, 1]^T. Written with
p = -zeta w + i w_d, w_d = w sqrt(1 - zeta^2) (imaginary when overdamped), every term is a
combination of exp(p h) and exp(conj-partner h) whose real parts are <= 0: no overflow for
any zeta, w, h, and the formulas are exact for any step length, so a jittering real-time
timer costs no accuracy. Near critical damping (|w_d h| tiny) a series replaces the divided
difference.

Hand-written because scipy's expm works on one matrix at a time (tens of microseconds per
call); this evaluates all modes for a new step length in one vectorised pass.
"""

from __future__ import annotations

import numpy as np

__all__ = ["oscillator_zoh", "zoh_states"]


def oscillator_zoh(omega, zeta, h):
    """E (2, 2, m) and G (2, m) of m oscillators for a step of length h [s].

    omega [rad/s] > 0 and zeta >= 0 are arrays of the same length. ``h`` may also be an
    array of n step lengths: then E is (2, 2, n, m) and G (2, n, m).
    """
    w = np.asarray(omega, dtype=float)
    z = np.asarray(zeta, dtype=float)
    h = np.asarray(h, dtype=float)
    if h.ndim:
        h = h.reshape(-1, 1)
    else:
        h = float(h)
    sigma = z * w
    wd = np.sqrt((w * w * (1.0 - z * z)).astype(complex))       # imaginary if overdamped
    # choose the root with Re(i w_d) <= 0 so that both exponentials decay
    wd = np.where(wd.imag > 0, -wd, wd)
    e1 = np.exp((-sigma + 1j * wd) * h)
    e2 = np.exp((-sigma - 1j * wd) * h)
    c = 0.5 * (e1 + e2)                                          # e^{-s h} cos(w_d h)
    x = wd * h
    small = np.abs(x) < 1e-4
    safe = np.where(small, 1.0, wd)
    s = np.where(small, h * np.exp(-sigma * h) * (1.0 - x * x / 6.0),
                 (e1 - e2) / (2j * safe))                        # e^{-s h} sin(w_d h) / w_d
    c, s = c.real, s.real
    shape = np.broadcast_shapes(np.shape(h), w.shape)
    sigma, w, z = (np.broadcast_to(a, shape) for a in (sigma, w, z))
    E = np.empty((2, 2) + shape)
    E[0, 0] = c + sigma * s
    E[0, 1] = s
    E[1, 0] = -w * w * s
    E[1, 1] = c - sigma * s
    # G = A^-1 (E - I) e2, A^-1 = [[-2 zeta/w, -1/w^2], [1, 0]]
    G = np.empty((2,) + shape)
    G[0] = (-2.0 * z / w) * E[0, 1] - (E[1, 1] - 1.0) / (w * w)
    G[1] = E[0, 1]
    return E, G


def zoh_states(omega, zeta, dt: float, u, q0=None, v0=None):
    """(q, v), each (m, n): the states of m oscillators q'' + 2 zeta w q' + w^2 q = u(t) at
    t_k = k dt, before u[k] acts, with u[k] held over step k (exact zero-order hold); from
    rest, or from (q0, v0) at t_0. ``u``: (n, m), a force per oscillator, or (n,), one for
    all. The recursion of each oscillator runs as a second-order IIR filter in C
    (scipy.signal.lfilter): what the batch simulator and the identification's regressors
    both use."""
    from scipy.signal import lfilter

    E, G = oscillator_zoh(omega, zeta, dt)
    u = np.asarray(u, dtype=float)
    m, n = np.size(omega), u.shape[0]
    Q, V = np.empty((m, n)), np.empty((m, n))
    impulse = None
    if q0 is not None:
        impulse = np.zeros(n)
        impulse[0] = 1.0
    for i in range(m):
        e00, e01, e10, e11 = E[0, 0, i], E[0, 1, i], E[1, 0, i], E[1, 1, i]
        g0, g1 = G[0, i], G[1, i]
        a = [1.0, -(e00 + e11), e00 * e11 - e01 * e10]
        ui = u if u.ndim == 1 else u[:, i]
        Q[i] = lfilter([0.0, g0, e01 * g1 - e11 * g0], a, ui)
        V[i] = lfilter([0.0, g1, e10 * g0 - e00 * g1], a, ui)
        if impulse is not None:        # the free response from the initial state
            Q[i] += lfilter([q0[i], e01 * v0[i] - e11 * q0[i]], a, impulse)
            V[i] += lfilter([v0[i], e10 * q0[i] - e00 * v0[i]], a, impulse)
    return Q, V
