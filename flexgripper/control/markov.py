"""Step 1 of the fit (:func:`flexgripper.control.era.identify`): the Markov parameters (the
sampled impulse response) by linear least squares (:func:`markov_parameters`), and the
discrete poles of an ERA realization of them (python-control's ``eigensys_realization``).

``control.markov`` solves the same least squares with a dense N x m Toeplitz matrix,
O(N m^2) time and N m memory; :func:`markov_parameters` forms its normal equations from FFT
correlations minus the terms past the end of the record instead, O(N log N + m^3), the same
answer to round-off (a test).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["markov_parameters"]


def markov_parameters(u, y, m: int) -> np.ndarray:
    """The first m Markov parameters h_0..h_{m-1} of y[k] = sum_j h_j u[k-j] (u = 0 before
    the record) by least squares over every sample with a finite y.

    Same problem as ``control.markov(y, u, m)`` (truncate=False), solved through its normal
    equations: R_ij = sum_k u[k-i] u[k-j] is the Toeplitz matrix of the autocorrelation of
    u (FFT) minus X^T X, X the m-1 regressor rows that would run past the end of the record;
    rows with a missing y are subtracted the same way. O(N log N + m^3), not O(N m^2).
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve, lstsq, toeplitz

    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    N = u.size
    miss = np.flatnonzero(~np.isfinite(y))
    yz = np.where(np.isfinite(y), y, 0.0)
    nfft = 1 << int(math.ceil(math.log2(2 * N)))
    U = np.fft.rfft(u, nfft)
    c = np.fft.irfft(U * np.conj(U), nfft)[:m]              # c_d = sum_l u_l u_{l+d}
    r = np.fft.irfft(np.fft.rfft(yz, nfft) * np.conj(U), nfft)[:m]   # r_j = sum y_k u_{k-j}
    R = toeplitz(c)
    # toeplitz(c) also holds the rows k = N .. N+m-2 of the zero-padded regressor matrix
    if m > 1:
        X = _tail_rows(u, m)
        R -= X.T @ X
    if miss.size:
        Phi = _regressors(u, miss, m)
        R -= Phi.T @ Phi
    try:
        h = cho_solve(cho_factor(R), r)
    except LinAlgError:
        h = lstsq(R, r)[0]
    return h


def _regressors(u, rows, m) -> np.ndarray:
    """Rows phi_k = [u_k, u_{k-1}, ..., u_{k-m+1}] (u = 0 outside the record) for k in rows."""
    k = np.asarray(rows)[:, None] - np.arange(m)[None, :]
    valid = (k >= 0) & (k < u.size)
    return np.where(valid, u[np.clip(k, 0, u.size - 1)], 0.0)


def _tail_rows(u, m) -> np.ndarray:
    """The regressor rows k = N .. N+m-2 (past the end; u = 0 there)."""
    return _regressors(u, np.arange(u.size, u.size + m - 1), m)


def _era_poles(h, order, dt, rows=None):
    """Discrete poles of an ERA realization (python-control) of the Markov parameters."""
    import control

    m = h.size
    size = rows if rows is not None else _hankel_rows(m)
    sysd, S = control.eigensys_realization(h, order, m=size, n=size)
    return np.linalg.eigvals(np.atleast_2d(sysd.A)), S


def _hankel_rows(m: int) -> int:
    """Block rows (and columns) of the Hankel matrix ERA builds from m Markov parameters."""
    return min(150, (m - 2) // 2)
