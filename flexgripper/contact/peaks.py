"""The peaks inside one piece of a contact step: the jaws' normal forces (the impact) and
the hinges' stress ratio, each searched for only where a bound could pass its peak so far.

A piece is stepped in closed form (:mod:`.system`), so its response is known at every
instant of (0, T]; these functions sample it where the bound says a new peak may be and
refine the largest.
"""

from __future__ import annotations

import math

import numpy as np

#: the peak stress and the impact force are resolved to this fraction (a grip at rest
#: sits on its own peak)
PEAK_TOLERANCE = 1e-6
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _instants(lam, T: float) -> int:
    """Instants to sample a piece of length T at: 8 per period of its fastest mode, 2 to
    64."""
    f = float(np.abs(lam).max()) / (2.0 * math.pi) if lam.size else 0.0
    return int(min(64, max(2, math.ceil(8.0 * T * f))))


def piece_peaks(piece, resp, T: float, n_inst: int, dt: float, peak_so_far: float,
                impact: np.ndarray) -> float:
    """The peak stress ratio over (0, T] of a piece (at the instants the engine checks, where
    the bound could pass ``peak_so_far``; else 0), with each jaw's peak normal force raised
    in ``impact`` (in place)."""
    impact_peaks(piece, resp, T, impact)
    bound = float(np.abs(piece.S_x @ resp.P0 + piece.S_u @ resp.u).max()) + float(
        piece.stress_weight @ np.abs(resp.a))
    if bound <= peak_so_far:
        return 0.0
    n = max(1, min(int(math.ceil(n_inst * T / dt)), _instants(resp.lam, T)))
    X = resp.states(T * np.arange(1, n + 1) / n)
    return float(np.abs(piece.S_x @ X + (piece.S_u @ resp.u)[:, None]).max())


def impact_peaks(piece, resp, T: float, impact: np.ndarray) -> None:
    """Raise each jaw's peak normal force in ``impact`` to its maximum over (0, T] of the
    piece, where its bound passes the peak so far: 64 instants, then golden-section
    refinement of the largest (a 36 us impact inside a 0.1 ms step is found)."""
    if T <= 0:
        return
    Nu = piece.Lu[0::2] @ resp.u
    NW = piece.Lx[0::2] @ resp.W
    NP = [piece.Lx[0::2] @ P for P in (resp.P0, resp.P1, resp.P2)]

    def N(t):
        t = np.atleast_1d(t)
        return (NP[0][:, None] + np.outer(NP[1], t) + np.outer(NP[2], t * t)
                + Nu[:, None] + (NW @ np.exp(np.outer(resp.lam, t))).real)

    bound = N(0.0)[:, 0] + np.abs(NW).sum(axis=1) + np.abs(NP[1]) * T + np.abs(NP[2]) * T * T
    todo = np.flatnonzero(bound > impact * (1.0 + PEAK_TOLERANCE))
    if not todo.size:
        return
    n = _instants(resp.lam, T)
    ts = np.linspace(0.0, T, n + 1)[1:]
    vals = N(ts)
    h = T / n
    for k in todo:
        i = int(vals[k].argmax())
        top = float(vals[k, i])
        impact[k] = max(impact[k], top)
        if i == n - 1 or top <= impact[k] * 0.99:
            continue             # rising to the end of the piece, or below the peak so far
        a, b = max(0.0, ts[i] - h), min(T, ts[i] + h)

        def Nk(t, k=k):
            return float(N(t)[k, 0])

        for _ in range(30):                        # golden section on the local maximum
            c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
            if Nk(c) > Nk(d):
                b = d
            else:
                a = c
        impact[k] = max(impact[k], Nk(0.5 * (a + b)))
