"""The fit: (force, point C) data -> continuous-time transfer function [SI] (:func:`identify`),
with its steps -- Markov parameters (:func:`markov_parameters`) and ERA, the aliasing branch
of each pole (``frequency_hint``; :func:`frequency_hints` reads the option), output-error
refinement -- and the fit measure (:func:`nrmse`). Its data are an
:class:`~flexgripper.control.experiments.ExperimentData`, its answer an
:class:`~flexgripper.control.identified.IdentificationResult`.

Method (:func:`identify`), in three steps:

1. Markov parameters (the sampled impulse response) by linear least squares on the
   estimation data, and discrete realizations from them by the eigensystem realization
   algorithm (python-control's ``eigensys_realization``): of the requested order, and of a
   few higher orders cut back to it by keeping the poles that carry most of the output
   (noise in poorly excited directions of the Markov estimate makes spurious poles; the
   data reject them). The best fitting of these starts are refined. All of this is linear,
   has no local minima and is consistent under sensor noise (the regressors are the known
   forces). ``control.markov`` solves the same least squares with a dense
   N x m Toeplitz matrix, O(N m^2) time and N m memory: for 14 000 samples and m = 1000
   (a mode with damping ratio 0.01 at 10 kHz needs m ~ 500..1000) 2.1 s and 112 MB, for a
   100 kHz record (140 000 samples, m = 2000) 2.2 GB. We form its normal equations from
   FFT correlations minus the terms past the end of the record instead, O(N log N + m^3):
   0.25 s for the first case, the same answer to round-off (a test).
2. The discrete poles z are carried to continuous time, s = log(z) / dt. A sampled mode is
   known only modulo the sampling frequency (a 902.6 Hz mode sampled at 1 kHz rings exactly
   like one at 97.4 Hz, 1097.4 Hz, ...; the fit is the same on every branch): without
   ``frequency_hint`` the principal branch (below the Nyquist frequency) is taken; with it,
   the branch nearest each hint. The decay rate zeta w, the DC gain and the sampled
   response are identified whatever the branch; which branch, only prior knowledge says.
3. Output-error refinement: the continuous model is written as a sum of second-order
   modes w^2 (g + h s / w) / (s^2 + 2 zeta w s + w^2) (and first-order ones, and an
   optional feedthrough), simulated exactly with the zero-order hold (the engine's
   ``oscillator_zoh``), and the simulation error on the estimation data is minimised by
   ``scipy.optimize.least_squares`` over (ln w, ln zeta) of each mode, the gains solved
   linearly inside (variable projection). For white sensor noise this is the maximum-
   likelihood (prediction-error) estimate; parameterised in continuous time it needs no
   d2c, keeps every mode stable and handles modes above the Nyquist frequency.

The fit is the NRMSE [%] = 100 (1 - ||y - y_model|| / ||y - mean(y)||) on data not used for
fitting: the last ``validation`` fraction of the record (the model is simulated from the
start of the record, so its state at the split is right) or a second experiment.
"""

from __future__ import annotations

import datetime as _dt
import math

import numpy as np

from ..errors import InputError, Problems
from .experiments import ExperimentData
from .identified import Fit, IdentificationResult, Pole, _describe_source, _software, plain
from .modal_tf import _basis, _Modal

__all__ = ["identify", "markov_parameters", "frequency_hints", "nrmse", "METHOD"]

MARKOV_LENGTH = 500        # Markov parameters of the ERA start: first pass
MARKOV_LENGTH_MAX = 2000   # and at most, for slowly decaying modes (cost ~ m^3)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# ============================================================================================
# step 1: Markov parameters and ERA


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
    size = rows if rows is not None else min(150, (m - 2) // 2)
    sysd, S = control.eigensys_realization(h, order, m=size, n=size)
    return np.linalg.eigvals(np.atleast_2d(sysd.A)), S


# ============================================================================================
# step 2: discrete -> continuous poles, with the aliasing branch


def _continuous_poles(z, dt):
    """Pairs (w, zeta) and real poles a of the discrete poles z, principal branch
    (s = log z / dt, damped frequency below the Nyquist frequency). Only a start for the
    refinement: an unstable pole is reflected inside the unit circle, a negative real one
    (no real continuous equivalent) becomes a real pole of the same decay."""
    pairs, reals = [], []
    for zi in z:
        mag = abs(zi)
        if mag >= 1.0:
            mag = 1.0 / mag if mag > 1.0 else 1.0 - 1e-9
        mag = max(mag, 1e-8)
        ang = math.atan2(zi.imag, zi.real)
        sigma = -math.log(mag) / dt
        if abs(zi.imag) <= 1e-12 * max(abs(zi), 1e-300):
            reals.append(max(sigma, 1e-6 / dt))
        elif ang > 0:
            w = math.hypot(sigma, ang / dt)
            pairs.append((w, max(sigma / w, 1e-6)))
    return pairs, reals


def _place(pairs, hints, dt):
    """The pairs with each hint [Hz] moving the pair nearest to it onto the alias branch
    nearest to it: damped frequency f_d -> |k/dt +- f_d| (the samples cannot tell these
    apart; the decay rate zeta w stays). Pairs and hints are matched one to one, closest
    first."""
    fs = 1.0 / dt
    cand = []
    for i, (w, z) in enumerate(pairs):
        sigma, fa = z * w, w * math.sqrt(max(1.0 - z * z, 0.0)) / (2 * math.pi)
        for j, f in enumerate(hints):
            k = round(f / fs)
            fcs = [kk * fs + sign * fa for kk in (k - 1, k, k + 1) for sign in (1, -1)]
            fc = min((c for c in fcs if c > 0), key=lambda c: abs(c - f))
            cand.append((abs(fc - f), i, j, fc, sigma))
    out = list(pairs)
    used_p, used_h = set(), set()
    for _, i, j, fc, sigma in sorted(cand):
        if i in used_p or j in used_h:
            continue
        used_p.add(i)
        used_h.add(j)
        w = math.hypot(sigma, 2 * math.pi * fc)
        out[i] = (w, sigma / w)
    return out


def _strongest(pairs, reals, order, solve):
    """The poles (pairs count 2) that carry most of the fitted output, ``order`` in all;
    (None, None) if they cannot make up exactly ``order``."""
    theta, B = solve(pairs, reals)
    groups, k = [], 0
    for p in pairs:
        groups.append((float(np.linalg.norm(B[:, k:k + 2] @ theta[k:k + 2])), "pair", p))
        k += 2
    for a in reals:
        groups.append((float(np.linalg.norm(B[:, k] * theta[k])), "real", a))
        k += 1
    groups.sort(key=lambda g: -g[0])
    left, pr, rl = order, [], []
    for _, kind, p in groups:
        need = 2 if kind == "pair" else 1
        if need <= left:
            (pr if kind == "pair" else rl).append(p)
            left -= need
        if left == 0:
            return pr, rl
    return None, None


# ============================================================================================
# frequency hints and the fit measure


def frequency_hints(values, model, dt: float, option: str = "frequency_hint"):
    """(hints [Hz] or None, what they are) for :func:`identify` from ``values``: ['auto']
    (the model's modes above the Nyquist frequency that carry >= 1 % of the gain; none
    without a model), ['none'], or frequencies [Hz]."""
    values = [values] if isinstance(values, (str, int, float)) else list(values)
    words = [str(w).lower() for w in values]
    if words in (["auto"], ["none"]):
        if words == ["none"] or model is None:
            return None, "none"
        from ..mechanism import modal_table

        nyq = 0.5 / dt
        modes = [m for m in modal_table(model, count=min(model.ndof, 20))
                 if abs(m.participation) >= 0.01 and m.frequency > nyq]
        if not modes:
            return None, "none needed (no mode carrying >= 1 % of the gain above Nyquist)"
        hz = [m.frequency for m in modes]
        return hz, ("the model's modes above Nyquist: "
                    + ", ".join(f"{f:.6g} Hz" for f in hz) + " (prior knowledge: the data "
                    f"fix each frequency modulo {1 / dt:g} Hz)")
    out = []
    for w in values:
        try:
            v = float(w)
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and v > 0):
            raise InputError([f"{option}: must be frequencies > 0 [Hz], 'auto' or "
                              f"'none', got {w!r}"])
        out.append(v)
    return out, "given: " + ", ".join(f"{v:g} Hz" for v in out)


def nrmse(y, y_model) -> float:
    """100 (1 - ||y - y_model|| / ||y - mean(y)||) [%] over the finite samples of y."""
    y = np.asarray(y, dtype=float)
    ym = np.asarray(y_model, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    e = np.linalg.norm(y[ok] - ym[ok])
    d = np.linalg.norm(y[ok] - y[ok].mean())
    return float(100.0 * (1.0 - e / d)) if d > 0 else float("nan")


# ============================================================================================
# identify


METHOD = ("Markov parameters by least squares + ERA (python-control eigensys_realization) "
          "-> continuous poles (log z / dt{branch}) -> output-error refinement of the "
          "continuous modal model, exact zero-order hold (scipy least_squares, variable "
          "projection)")


def identify(data: ExperimentData, order: int = 2, *, validation=0.3,
             feedthrough: bool = False, frequency_hint=None, markov_length: int | None = None,
             refine: bool = True) -> IdentificationResult:
    """A continuous-time transfer function with ``order`` poles (2..8) from ``data``.

    ``validation``: the fraction (0 <= f < 0.9) of the record held out at its end, or a
    second :class:`ExperimentData` (any sampling period) to score the model on.
    ``feedthrough``: add a constant term d (a biproper model: higher modes seen
    quasi-statically); default strictly proper. ``frequency_hint`` [Hz]: a frequency or a
    list, where modes are expected; each picks the aliasing branch of the identified mode
    nearest to it (needed only for modes above the Nyquist frequency 1/(2 dt)).
    ``markov_length``: Markov parameters for the ERA start (default min(500, N/4),
    lengthened up to 2000 until the slowest mode found has decayed by e^-3 within them).
    ``refine=False`` stops after ERA (the start of the refinement; for diagnosis).
    See the module docstring for the method.
    """
    import control
    from scipy.optimize import least_squares

    p = Problems("identify")
    if not isinstance(data, ExperimentData):
        raise InputError([f"data: must be an ExperimentData, got {type(data).__name__}"],
                         where="identify")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 2 <= order <= 8:
        p.add("order", f"must be a whole number of poles from 2 to 8, got {order!r}")
    val_data = None
    if isinstance(validation, ExperimentData):
        val_data, frac = validation, 0.0
    else:
        try:
            frac = float(validation if validation is not None else 0.0)
        except (TypeError, ValueError):
            frac = float("nan")
        if not (0.0 <= frac < 0.9):
            p.add("validation", f"must be a fraction in [0, 0.9) of the record, or "
                                f"ExperimentData, got {validation!r}")
            frac = 0.0
    hints = []
    if frequency_hint is not None:
        for h in np.atleast_1d(np.asarray(frequency_hint, dtype=object)).tolist():
            try:
                hv = float(h)
            except (TypeError, ValueError):
                hv = float("nan")
            if not (math.isfinite(hv) and hv > 0):
                p.add("frequency_hint", f"must be frequencies > 0 [Hz], got {frequency_hint!r}")
                break
            hints.append(hv)
    p.raise_if_any()
    dt = data.dt
    n_est = data.n - int(round(frac * data.n))
    u = data.u - data.rest_force
    y = data.y
    ue, ye = u[:n_est], y[:n_est]
    valid = np.isfinite(ye)
    if valid.sum() < 10 * order + 20:
        raise InputError([f"data: {int(valid.sum())} usable estimation samples; need at "
                          f"least {10 * order + 20}"], where="identify")
    scale = float(np.std(ye[valid]))
    if not scale > 0 or not np.any(ue != 0):
        raise InputError(["data: the output (or the force) does not vary: nothing to "
                          "identify"], where="identify")
    m = int(markov_length) if markov_length is not None else min(MARKOV_LENGTH, n_est // 4)
    if m < 2 * order + 6 or m > n_est // 2:
        raise InputError([f"markov_length: must be from {2 * order + 6} to {n_est // 2} for "
                          f"{n_est} estimation samples, got {m}"], where="identify")
    notes: list = []
    h = markov_parameters(ue, ye, m)
    z, _ = _era_poles(h, int(order), dt)
    if markov_length is None:
        # the impulse response should have decayed (by e^-3) within the Markov parameters:
        # lengthen them for a slow mode (the slowest decaying complex pair found)
        mag = np.abs(z[(np.abs(z.imag) > 0) & (np.abs(z) < 1)])
        if mag.size:
            want = int(math.ceil(3.0 / -math.log(float(mag.max()))))
            if want > 1.2 * m:
                m = max(m, min(want, MARKOV_LENGTH_MAX, n_est // 4))
                h = markov_parameters(ue, ye, m)

    def solve(pr, rl):
        B = _basis(pr, rl, ue, dt, feedthrough)[valid]
        theta, *_ = np.linalg.lstsq(B, ye[valid], rcond=None)
        return theta, B

    def cost(pr, rl):
        theta, B = solve(pr, rl)
        return float(np.sum(((B @ theta - ye[valid]) / scale) ** 2))

    # starts: ERA of the requested order, and of higher orders reduced to the requested one
    # by keeping the poles that carry most of the output (noise and poorly excited
    # directions of the Markov estimate make spurious poles; the data say which matter)
    starts = []
    size = min(150, (m - 2) // 2)
    for r in sorted({int(order), int(order) + 2, int(order) + 4, 2 * int(order) + 2}):
        if r > size:
            continue
        pr, rl = _continuous_poles(_era_poles(h, r, dt)[0], dt)
        if r > order:
            pr, rl = _strongest(pr, rl, int(order), solve)
            if pr is None:
                continue
        starts.append((cost(pr, rl), pr, rl, r))
    starts.sort(key=lambda c: c[0])

    def pack(pr, rl):
        return np.array([v for w, zz in pr for v in (math.log(w), math.log(zz))]
                        + [math.log(a) for a in rl])

    def unpack(x, npairs):
        pr = [(math.exp(x[2 * i]), math.exp(x[2 * i + 1])) for i in range(npairs)]
        rl = [math.exp(v) for v in x[2 * npairs:]]
        return pr, rl

    best = None
    for c0, pr, rl, r in starts[:2 if refine else 1]:
        if hints:                   # the cost is the same on every branch: place them now
            pr = _place(pr, hints, dt)
        x = pack(pr, rl)
        sol = None
        if refine:
            # ln w within [1 mHz, 1000 fs], ln zeta within [1e-5, 1e3]: a spurious mode
            # fitting noise cannot drift off to zero damping or infinite frequency
            lw = (math.log(2 * math.pi * 1e-3), math.log(2 * math.pi * 1e3 / dt))
            lz = (math.log(1e-5), math.log(1e3))
            lo = np.array([b for _ in pr for b in (lw[0], lz[0])] + [lw[0]] * len(rl))
            hi = np.array([b for _ in pr for b in (lw[1], lz[1])] + [lw[1]] * len(rl))
            npairs = len(pr)

            def residual(x):
                p_, r_ = unpack(x, npairs)
                theta, B = solve(p_, r_)
                return (B @ theta - ye[valid]) / scale

            sol = least_squares(residual, np.clip(x, lo + 1e-9, hi - 1e-9),
                                bounds=(lo, hi), method="trf", x_scale=1.0, xtol=1e-10,
                                ftol=1e-10, gtol=1e-10, max_nfev=40 * (x.size + 1))
            x = sol.x
        c1 = cost(*unpack(x, len(pr)))
        if best is None or c1 < best[0]:
            best = (c1, x, len(pr), sol, r)
    _, x, npairs, sol, era_order = best
    if sol is not None and sol.status == 0:
        notes.append(f"the refinement stopped at its limit of {sol.nfev} evaluations "
                     "(poles the data hardly determine: a lower order may do)")
    elif sol is not None and not sol.success:
        notes.append(f"the refinement stopped: {sol.message}")
    pr, rl = unpack(x, npairs)
    theta, _ = solve(pr, rl)
    k = 0
    mp = []
    for w, zz in pr:
        mp.append((w, zz, float(theta[k]), float(theta[k + 1])))
        k += 2
    mr = []
    for a in rl:
        mr.append((a, float(theta[k])))
        k += 1
    d = float(theta[k]) if feedthrough else 0.0
    modal = _Modal(tuple(mp), tuple(mr), d)
    nyq = 0.5 / dt
    for w, zz, _, _ in modal.pairs:
        fd = w * math.sqrt(max(1.0 - zz * zz, 0.0)) / (2 * math.pi)
        if fd > nyq:
            fa = abs(fd - round(fd * dt) / dt)
            notes.append(f"the mode at {w / (2 * math.pi):.6g} Hz is above the Nyquist "
                         f"frequency {nyq:g} Hz: the samples see it ring at {fa:.6g} Hz and "
                         f"fix its frequency only modulo {1 / dt:g} Hz (frequency_hint "
                         "placed it); its decay rate zeta w and gain they fix")
    num, den = modal.polynomials()
    tf = control.tf(num, den)
    poles = tuple(sorted((Pole.of(s) for s in modal.poles() if s.imag >= 0),
                         key=lambda q: (q.frequency, q.damping_ratio)))
    # fit
    ysim = modal.simulate(u, dt)
    est_fit = nrmse(ye, ysim[:n_est])
    if val_data is not None:
        yv = modal.simulate(val_data.u - val_data.rest_force, val_data.dt)
        v_fit = nrmse(val_data.y, yv)
        vdesc = ("a second experiment: " + _describe_source(val_data.provenance))
        n_val = int(np.count_nonzero(np.isfinite(val_data.y)))
    elif n_est < data.n:
        v_fit = nrmse(y[n_est:], ysim[n_est:])
        vdesc = (f"the last {100 * frac:g} % of the record (t >= {data.t[n_est]:g} s), not "
                 "used for fitting")
        n_val = int(np.count_nonzero(np.isfinite(y[n_est:])))
    else:
        v_fit, vdesc, n_val = None, "none (validation = 0)", 0
    fit = Fit(v_fit, est_fit, vdesc, int(valid.sum()), n_val)
    if val_data is None and n_est < data.n:
        yv_ = y[n_est:][np.isfinite(y[n_est:])]
        if yv_.size > 1 and np.std(yv_) < 0.05 * scale:
            notes.append("the held-out end of the record hardly moves (a settled step?): "
                         "its NRMSE says little; validate on a second experiment")
    if v_fit is not None and math.isfinite(v_fit) and v_fit < 50.0:
        notes.append(f"WARNING: the model predicts the validation data poorly (NRMSE "
                     f"{v_fit:.4g} %; 100 % is exact, 0 % no better than its mean): do not "
                     f"design from it without a better experiment")
    for i in range(len(mp)):
        for j in range(i + 1, len(mp)):
            (w1, z1, *_), (w2, z2, *_) = mp[i], mp[j]
            if abs(w1 - w2) < 2 * max(z1, z2, 1e-3) * max(w1, w2):
                notes.append(f"two modes nearly coincide ({w1 / 2 / math.pi:.6g} and "
                             f"{w2 / 2 / math.pi:.6g} Hz): the order is probably higher than "
                             "the data support")
    method = METHOD.format(branch=", the branch nearest frequency_hint" if hints else
                           ", principal branch: below the Nyquist frequency")
    method += "; feedthrough" if feedthrough else "; strictly proper"
    if not refine:
        method += " (refinement off)"
    prov = dict(data.provenance)
    prov["identification"] = {
        "date": _now(), "order": int(order), "feedthrough": bool(feedthrough),
        "markov_length": m, "frequency_hint": hints or None,
        "start": f"the {order} poles of an order-{era_order} ERA realization"
                 + (" that carry most of the output" if era_order > order else ""),
        "estimation_samples": int(valid.sum()),
        "software": _software()}
    if val_data is not None:
        prov["validation_data"] = plain(val_data.provenance)
    return IdentificationResult(
        tf, int(order), modal.dc_gain, poles, fit, method, dt,
        {"name": data.input_name, "quantity": "force", "unit": "N"},
        {"name": data.output_name, "quantity": "displacement" if data.output_unit == "m"
         else "rotation", "unit": data.output_unit},
        prov, tuple(dict.fromkeys(notes)), data, val_data, modal)
