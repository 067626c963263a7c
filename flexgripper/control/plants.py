"""The plant side of the controller design: transfer-function coefficients, the exact ZOH
discretisation (python-control's ``c2d``), the identified model scaled in stiffness and
damping (:func:`scaled_plant`), and the uncertainty set of such plants the feedback is
tuned over (:class:`UncertaintySet`), with the polynomial helpers the tuning evaluates
them by."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["scaled_plant", "discretize", "UncertaintySet", "z_tf"]


def _tf_coeffs(tf):
    num = np.atleast_1d(np.squeeze(np.asarray(tf.num[0][0], dtype=float)))
    den = np.atleast_1d(np.squeeze(np.asarray(tf.den[0][0], dtype=float)))
    return num, den


def scaled_plant(tf, freq: float = 1.0, gain: float = 1.0, damping: float = 1.0):
    """The continuous TF with every pole and zero scaled in frequency by ``freq``, complex
    ones' damping by ``damping`` (kept below 0.95), and the static gain by ``gain``."""
    import control

    num, den = _tf_coeffs(tf)
    k0 = float(np.polyval(num, 0.0) / np.polyval(den, 0.0))

    def move(roots):
        out = []
        for r in roots:
            w = abs(r) * freq
            if abs(r.imag) > 1e-12 * abs(r):
                z = min(-r.real / abs(r) * damping, 0.95)
                out.append(complex(-z * w, math.copysign(w * math.sqrt(1 - z * z), r.imag)))
            else:
                out.append(r * freq)
        return np.array(out)

    p = move(np.roots(den))
    z = move(np.roots(num)) if num.size > 1 else np.array([])
    d = np.real(np.poly(p))
    n = np.real(np.poly(z)) if z.size else np.array([1.0])
    n = n * (k0 * gain) * np.polyval(d, 0.0) / np.polyval(n, 0.0)
    return control.tf(n, d)


def discretize(tf, Ts: float, delay: float = 0.0):
    """(b, a) of the ZOH discretisation, as polynomials in z^-1 with a[0] = 1; with
    ``delay`` [s], of the plant whose held input acts that much later (a transport delay
    between the sample and the device: :func:`_delayed`)."""
    import control

    if delay > 0.0:
        return _delayed(tf, Ts, delay)
    d = control.c2d(tf, Ts, method="zoh")
    num, den = _tf_coeffs(d)
    b = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    return b, den / den[0]


def _delayed(tf, Ts: float, delay: float):
    """(b, a) of G(s) e^{-s delay} sampled through a ZOH (the modified z-transform; python-
    control's c2d has no input delay). With delay = (m + f) Ts, 0 <= f < 1, the sample k+1
    sees u_{k-m} held over the last (1 - f) Ts of the period and u_{k-m-1} over its first
    f Ts: x_{k+1} = Phi x_k + G0 u_{k-m} + G1 u_{k-m-1}, with G0 = int_0^{(1-f)Ts} e^{As} B
    ds and G1 = e^{A(1-f)Ts} int_0^{f Ts} e^{As} B ds."""
    from scipy.linalg import expm
    from scipy.signal import ss2tf, tf2ss

    num, den = _tf_coeffs(tf)
    A, B, C, D = tf2ss(num, den)
    n = A.shape[0]
    m = int(math.floor(delay / Ts + 1e-9))
    f = max(0.0, delay / Ts - m)
    f = 0.0 if f < 1e-9 else f

    def held(t):                      # (e^{At}, int_0^t e^{As} B ds)
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n:] = A * t, B * t
        E = expm(M)
        return E[:n, :n], E[:n, n:]

    Phi, _ = held(Ts)
    E0, G0 = held((1.0 - f) * Ts)
    _, Gf = held(f * Ts)
    G1 = E0 @ Gf
    num0, a = ss2tf(Phi, G0, C, np.zeros((1, 1)))     # a: det(I - Phi z^-1), in z^-1
    b0, b1 = num0[0], ss2tf(Phi, G1, C, np.zeros((1, 1)))[0][0]
    b = _zadd(b0, np.r_[0.0, b1])
    if D[0, 0] != 0.0:                # the feedthrough acts on the input the delay holds
        b = _zadd(b, np.r_[np.zeros(1 if f > 0 else 0), D[0, 0] * a])
    b = np.trim_zeros(np.r_[np.zeros(m), b], "b")
    a = np.asarray(a, float)
    return b / a[0], a / a[0]


def z_tf(b, a, Ts: float):
    """The discrete control.TransferFunction of polynomials in z^-1 (b, a): padded to one
    length, they are its polynomials in z (python-control reads coefficients as powers of
    z and drops leading zeros, which would drop a delay)."""
    import control

    b, a = np.asarray(b, float), np.asarray(a, float)
    m = max(b.size, a.size)
    return control.tf(np.pad(b, (0, m - b.size)), np.pad(a, (0, m - a.size)), Ts)


def _zadd(p, q):
    """Sum of two polynomials in z^-1 (coefficients of 1, z^-1, z^-2, ...)."""
    n = max(len(p), len(q))
    return (np.pad(np.asarray(p, float), (0, n - len(p)))
            + np.pad(np.asarray(q, float), (0, n - len(q))))


@dataclass(frozen=True)
class UncertaintySet:
    """Plants the feedback must stay stable and damped for.

    Stiffness scaled by ``stiffness_range`` (frequency ~ sqrt, static gain ~ 1/stiffness):
    the default 0.7 .. 1.35 covers a hinge-thickness tolerance of +-10 % (stiffness about
    +-25 %, which config/gripper_thin.yaml and gripper_thick.yaml realise) with margin;
    damping from half to twice the identified ratio.
    """

    stiffness_range: tuple = (0.7, 1.35)
    damping_range: tuple = (0.5, 2.0)
    points: int = 9
    #: transport delays [s] between a sample and its command acting, beyond none, that each
    #: plant of the set is also taken with (:func:`.delays.delay_grid`)
    delays: tuple = ()

    def scales(self):
        lo, hi = self.stiffness_range
        out = []
        for s in np.geomspace(lo, hi, self.points):
            for d in (self.damping_range[0], 1.0, self.damping_range[1]):
                out.append((math.sqrt(s), 1.0 / s, d))
        return out

    def plants(self, plant, Ts: float) -> list:
        """(b, a) of every plant of the set sampled at Ts: each scale with no delay, then
        with each of ``delays``."""
        scaled = [scaled_plant(plant, f, g, z) for f, g, z in self.scales()]
        return [discretize(p, Ts, tau) for tau in (0.0,) + tuple(self.delays)
                for p in scaled]

    def as_dict(self) -> dict:
        out = {"stiffness_range": list(self.stiffness_range),
               "damping_range": list(self.damping_range), "points": self.points}
        if self.delays:                   # (a set without: the key of the designs before)
            out["delays"] = [float(t) for t in self.delays]
        return out


class _Family:
    """Closed-loop characteristic polynomials of C(theta) with many plants, vectorised:
    P = A (1 - z^-1) * (1, d1, d2) + B * (c0..c3) for every plant at once."""

    def __init__(self, plants):
        L = max(max(len(a) + 3, len(b) + 3) for b, a in plants)
        self.A = np.zeros((len(plants), L, 3))
        self.B = np.zeros((len(plants), L, 4))
        for i, (b, a) in enumerate(plants):
            ma = _conv_matrix(np.convolve(a, [1.0, -1.0]), 3)
            mb = _conv_matrix(b, 4)
            self.A[i, :ma.shape[0]] = ma
            self.B[i, :mb.shape[0]] = mb

    def radii(self, theta):
        P = self.A @ np.r_[1.0, theta[4], theta[5]] + self.B @ theta[:4]
        while P.shape[1] > 2 and np.all(P[:, -1] == 0):
            P = P[:, :-1]
        n = P.shape[1] - 1
        comp = np.zeros((P.shape[0], n, n))
        comp[:, 0, :] = -P[:, 1:] / P[:, :1]
        comp[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        return np.abs(np.linalg.eigvals(comp)).max(axis=1)


def _conv_matrix(p, n):
    """Matrix M with M @ q = p * q (convolution) for q of length n."""
    M = np.zeros((len(p) + n - 1, n))
    for j in range(n):
        M[j:j + len(p), j] = p
    return M


def _zpoly_at(p, z_inv):
    """Value of a polynomial in z^-1 at the points z^-1 = z_inv."""
    return np.polyval(np.asarray(p, float)[::-1], z_inv)
