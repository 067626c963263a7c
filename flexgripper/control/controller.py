"""Closed-loop control of point C, designed from an identified transfer function.

Structure (two degrees of freedom, on the sampled plant)::

    y_ref = F_y(z) r        reference the nominal plant can follow exactly
    u     = F_u(z) r  +  C(z) (y_ref - y),      C(z) = R(z) / (1 - z^-1)

- **Setpoint shaping and feedforward**, from the identified model G(z) = B(z)/A(z)
  (exact ZOH discretisation): F_u = A M / B(1), F_y = B M / B(1) with a short FIR M
  (taps >= 0, sum 1) fitted by non-negative least squares to a minimum-jerk move of
  ``reference_time``. The nominal plant driven by F_u r is exactly at F_y r at every sample
  and at rest when the move ends, so on the nominal device the feedback has nothing to do
  and no vibration is left over; its static gain is the inverse static gain 1/B(1)·A(1)
  = 1/K of the model.
- **Feedback** C(z): integral action times a biproper second-order filter R(z) (it acts as
  the lead that damps the mode, or as the notch that keeps away from it, whichever the plant
  allows at the control rate). Its six coefficients minimise the worst closed-loop spectral
  radius over an uncertainty set of the identified model (stiffness scaled by
  ``stiffness_range`` — natural frequency by sqrt, static gain by the inverse — and damping
  by ``damping_range``) plus a quarter of its mean, and the nominal loop must keep a
  stability margin: fixed-structure robust tuning in the spirit of MATLAB's systune, done by
  scipy's differential evolution from a fixed seed (deterministic) and cached on disk.
- **Limits**: the command is clamped to [u_min, u_max]; while it is, the integrator stops
  integrating in the saturating direction (conditional integration: no wind-up). Setpoints
  the actuator cannot hold are refused by the controller node before they get here, so
  saturation is a transient (a down-step of a push-only piezo).

What the control rate allows: at 10 kHz the gripper's 903 Hz mode is well below the Nyquist
frequency and the feedback damps it over the whole uncertainty set. At 1 kHz it lies above
(it shows in the samples at 1000 - 903 = 97 Hz, and a hinge thickness of +-10 % moves that
alias between 30 and 220 Hz): no controller of this structure can then damp the mode
robustly — the best worst-case spectral radius is the open loop's own — so the feedback is
slow and safe, and the nominal performance comes from the exact feedforward.

python-control does the discretisation (``c2d``), the margins (``stability_margins``) and
the frequency responses; the design loops are numpy/scipy. The plants and their
uncertainty set are in :mod:`.plants`, the designed controller and the law that runs it in
:mod:`.law`; this module designs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError, Problems
from .law import ControlLaw, ControllerDesign
from .delays import TOLERANCE_PERIODS, check_loop_delay, delay_grid, tolerated_delay
from .plants import (UncertaintySet, _Family, _tf_coeffs, _zadd, _zpoly_at, discretize,
                     scaled_plant, z_tf)

__all__ = ["ControllerDesign", "ControlLaw", "UncertaintySet", "design_controller",
           "design_pid", "discretize", "predicted_step", "scaled_plant"]


def _check(plant, Ts, u_min, u_max, settling_time):
    p = Problems("controller design")
    try:
        num, den = _tf_coeffs(plant)
    except Exception:
        raise InputError(["plant: must be a SISO control.TransferFunction"]) from None
    if getattr(plant, "dt", 0) not in (0, None):
        p.add("plant", "must be a continuous-time transfer function")
    if not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        p.add("control_rate", f"must give a control period > 0, got Ts = {Ts!r}")
    poles = np.roots(den)
    if np.any(poles.real >= 0):
        p.add("plant", "has poles in the right half plane or on the imaginary axis")
    k0 = np.polyval(num, 0.0) / np.polyval(den, 0.0)
    if not np.isfinite(k0) or k0 <= 0:
        p.add("plant", f"static gain must be finite and > 0, got {k0!r}")
    if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < u_max):
        p.add("limits", f"need finite u_min < u_max, got [{u_min}, {u_max}]")
    if not (math.isfinite(settling_time) and settling_time > 4 * Ts):
        p.add("settling_time", f"must be more than four control periods ({4 * Ts:g} s), got "
                               f"{settling_time!r}")
    p.raise_if_any()
    return float(k0)


def _min_jerk(x):
    """The minimum-jerk move 10 x^3 - 15 x^4 + 6 x^5 from 0 to 1 at x = t / T in [0, 1]."""
    return 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5


#: a shaping FIR of more taps is fitted as at most this many blocks of equal taps (the fit's
#: cost grows with the cube of its unknowns); the fine grid between the samples is thinned
#: towards FINE_ROWS rows (to 2 points a control period at the least)
FREE_TAPS, FINE_ROWS = 200, 1 << 15


def _reference(plant, Ts: float, n: int, sub: int = 16):
    """FIR M (taps >= 0, sum 1, n taps) of the setpoint shaping.

    With u = A M / B(1) r the nominal sampled plant is exactly at B M / B(1) r at every
    sample and at rest once the move is over, whatever M; M is chosen so that the motion
    *between* the samples too follows a minimum-jerk move of n samples as closely as
    possible (non-negative least squares on a grid ``sub`` times finer than the control
    period, using the continuous model), which keeps the staircase from ringing the mode
    during the move. Tap j's response is tap 0's delayed by j samples (the plant is
    linear and time-invariant), so one response is computed; beyond FREE_TAPS taps, M is
    fitted as ceil(n / ceil(n / FREE_TAPS)) blocks of equal taps, at most FREE_TAPS (the
    move is then long and smooth).
    """
    from scipy.optimize import nnls

    b, a = discretize(plant, Ts)
    B1 = b.sum()
    steps = n + len(a) + 5
    sub = max(2, min(sub, FINE_ROWS // steps))
    bf, af = discretize(plant, Ts / sub)
    t = np.arange(steps * sub) / (sub * max(n, 1))
    target = _min_jerk(np.clip(t, 0.0, 1.0))
    width = -(-n // FREE_TAPS)                      # taps per unknown
    k = -(-n // width)
    sizes = np.minimum(width, n - width * np.arange(k))     # (the last may be short)
    rows = steps * sub
    cols = np.zeros((rows, k))
    full = _block_response(a, bf, af, B1, steps, sub, width)
    for j in range(k):
        block = full if sizes[j] == width else \
            _block_response(a, bf, af, B1, steps, sub, int(sizes[j]))
        cols[j * width * sub:, j] = block[:rows - j * width * sub]
    weight = 1e3 * max(1.0, np.abs(cols).max())
    lhs, rhs = np.vstack([cols, weight * sizes]), np.r_[target, weight]
    if width > 1:              # the same least squares on its k x k triangular factor
        r = np.linalg.qr(np.column_stack([lhs, rhs]), mode="r")
        lhs, rhs = r[:k, :k], r[:k, k]
    x, _ = nnls(lhs, rhs)
    M = np.repeat(x, width)[:n]
    return M / M.sum()


def _block_response(a, bf, af, B1, steps: int, sub: int, width: int) -> np.ndarray:
    """The continuous model on the fine grid driven by ``width`` taps of 1 from tap 0 (u =
    A M / B(1) for a unit step of r, held over each sample)."""
    from scipy.signal import lfilter

    u = np.cumsum(np.r_[np.convolve(a, np.ones(width)), np.zeros(steps)])[:steps] / B1
    return lfilter(bf, af, np.repeat(u, sub))


def _stability_margin(b, a, num, den, n=2000):
    """min |1 + L(e^{jw})| over [0, pi]: the inverse of the peak sensitivity."""
    zi = np.exp(-1j * np.linspace(1e-4, math.pi, n))
    L = _zpoly_at(b, zi) * _zpoly_at(num, zi) / (_zpoly_at(a, zi) * _zpoly_at(den, zi))
    return float(np.abs(1 + L).min())


def _cache_path(key: dict) -> Path | None:
    from ..hinge.fem import cache_dir

    base = cache_dir()
    if base is None:
        return None
    h = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:32]
    return base.parent / "controllers" / f"{h}.json"


def design_controller(plant, Ts: float, u_min: float, u_max: float,
                      settling_time: float = 10e-3, reference_time: float | None = None,
                      feedforward_gain: float = 1.0, uncertainty: UncertaintySet | None = None,
                      seed: int = 0, effort: int = 1, use_cache: bool = True,
                      loop_delay: float = 0.0) -> ControllerDesign:
    """Design the controller of the module docstring for the identified ``plant``.

    ``settling_time``: the 2 % settling the nominal response is designed for; the reference
    move takes ``reference_time`` (default: 80 % of it, leaving a control period of latency;
    the longer the move, the less it
    rings the mode between samples at low control rates). ``feedforward_gain`` scales the
    feedforward (1: the model's inverse static gain; below 1 trades nominal speed for less
    overshoot on a stiffer-than-modelled device). ``effort`` scales the optimiser's
    iterations (1: the default, a few seconds; results are cached). ``loop_delay`` [s]: the
    feedback stays stable with the command acting up to that much after its sample (a
    transport's delay, e.g. ROS in real time): every plant of the uncertainty set is also
    taken with the delays of :func:`~.delays.delay_grid`, and the nominal plant (the
    shaping, the margins) is the one delayed by half of it, so that a delay anywhere in
    [0, loop_delay] leaves the reference at most half of it off.
    """
    K0 = _check(plant, Ts, u_min, u_max, settling_time)
    check_loop_delay(loop_delay, Ts, settling_time)
    unc = uncertainty or UncertaintySet()
    if loop_delay > 0.0:
        unc = dataclasses.replace(unc, delays=delay_grid(loop_delay, Ts, 1))
    t_ref = _reference_time(Ts, settling_time, reference_time)
    if not (math.isfinite(feedforward_gain) and 0.0 <= feedforward_gain <= 1.5):
        raise InputError([f"feedforward_gain: must be in [0, 1.5], got {feedforward_gain!r}"])
    delay = 0.5 * float(loop_delay)
    key = _cache_key(plant, Ts, u_min, u_max, settling_time, t_ref, unc, seed, effort)
    if delay:                             # (the nominal loop's margin is tuned on)
        key["nominal_delay"] = delay
    path = _cache_path(key) if use_cache else None
    nominal = discretize(plant, Ts, delay)
    theta, worst, tolerated = _cached_theta(path)
    if theta is None or tolerated is None:
        if theta is None:
            theta, worst = _tuned(plant, Ts, unc, nominal, K0, seed, effort)
        tolerated = tolerated_delay(plant, Ts, unc, theta,
                                    min(settling_time, TOLERANCE_PERIODS * Ts))
        _store_theta(path, key, theta, worst, tolerated)
    d = _shaped_design(plant, Ts, K0, theta, t_ref, feedforward_gain, u_min, u_max, nominal,
                       delay)
    d.report.update(_report(d, nominal))
    d.report.update({"worst_spectral_radius": worst,
                     "uncertainty": unc.as_dict(), "reference_time": t_ref,
                     "loop_delay": float(loop_delay), "tolerated_delay": tolerated,
                     "settling_target": settling_time, "feedforward_gain": feedforward_gain})
    return d


def _reference_time(Ts: float, settling_time: float, reference_time) -> float:
    """The reference move's duration [s]: ``reference_time``, or 80 % of the settling time;
    between one control period and the settling time."""
    t_ref = 0.8 * settling_time if reference_time is None else float(reference_time)
    if not (math.isfinite(t_ref) and Ts <= t_ref <= settling_time):
        raise InputError([f"reference_time: must be between one control period and the "
                          f"settling time ({Ts:g} .. {settling_time:g} s), got {t_ref!r}"])
    return t_ref


def _cache_key(plant, Ts, u_min, u_max, settling_time, t_ref, unc, seed, effort) -> dict:
    """What the tuned feedback depends on: the cache file's key."""
    num_c, den_c = _tf_coeffs(plant)
    return {"v": 6, "num": num_c.tolist(), "den": den_c.tolist(), "Ts": Ts,
            "limits": [u_min, u_max], "settling": settling_time, "t_ref": t_ref,
            "unc": unc.as_dict(), "seed": seed, "effort": effort}


def _tuned(plant, Ts, unc, nominal, K0, seed, effort):
    """(theta, worst spectral radius over the dense grid): the tuned feedback."""
    plants = unc.plants(plant, Ts)
    dense = _dense_family(plant, Ts, unc)
    theta = _tune_feedback(nominal, _Family(plants), K0, seed, effort)
    theta = _robust_between_points(nominal, plants, dense, theta, K0, effort)
    return theta, float(dense[0].radii(theta).max())


def _cached_theta(path: Path | None):
    """(feedback coefficients, worst spectral radius, tolerated delay or None) cached at
    ``path``, or (None, None, None) (no cache, or unreadable)."""
    from ..diskcache import load_text

    text = load_text(path)
    if text is None:
        return None, None, None
    try:
        d = json.loads(text)
        tolerated = d.get("tolerated_delay")
        return (np.array(d["theta"], dtype=float), float(d["worst_spectral_radius"]),
                None if tolerated is None else float(tolerated))
    except (ValueError, KeyError, TypeError, AttributeError):
        return None, None, None


def _store_theta(path: Path | None, key: dict, theta, worst: float,
                 tolerated: float) -> None:
    """Cache the feedback coefficients at ``path`` (atomically; a failure only loses it)."""
    from ..diskcache import save_text

    save_text(path, json.dumps({"key": key, "theta": theta.tolist(),
                                "worst_spectral_radius": worst,
                                "tolerated_delay": tolerated}))


def _feedback_den(theta) -> np.ndarray:
    """C(z)'s denominator in z^-1: the integrator (1 - z^-1) times 1 + t4 z^-1 + t5 z^-2."""
    return np.convolve([1.0, -1.0], [1.0, theta[4], theta[5]])


def _cost(nominal, fam: "_Family", K0: float):
    """(cost of the scaled coefficients, their scale): the worst closed-loop spectral
    radius over the family plus a quarter of its mean, with a penalty below a stability
    margin of 0.4 on the nominal loop."""
    b, a = nominal
    scale = np.array([1 / K0] * 4 + [1.0, 1.0])

    def cost(x):
        th = x * scale
        r = fam.radii(th)
        if r.max() >= 1.0:
            return 10.0 + r.max()
        c = r.max() + 0.25 * r.mean()
        sm = _stability_margin(b, a, th[:4], _feedback_den(th), 400)
        return c + 5.0 * max(0.0, 0.4 - sm)
    return cost, scale


def _tune_feedback(nominal, fam: _Family, K0: float, seed: int, effort: int) -> np.ndarray:
    """C(z)'s six coefficients (numerator in z^-1, then the filter's denominator) minimising
    :func:`_cost`: differential evolution from ``seed``, then Nelder-Mead."""
    from scipy.optimize import differential_evolution, minimize

    cost, scale = _cost(nominal, fam, K0)
    bounds = [(-4.0, 4.0)] * 4 + [(-1.95, 1.95), (-0.97, 0.97)]
    res = differential_evolution(cost, bounds, popsize=12, maxiter=120 * effort,
                                 seed=seed, tol=1e-10, polish=False)
    res2 = minimize(cost, res.x, method="Nelder-Mead",
                    options=dict(maxiter=3000 * effort, xatol=1e-9, fatol=1e-12))
    x = res2.x if res2.fun < res.fun else res.x
    return x * scale


#: the stability check between the tuning grid's points: this many times as many stiffness
#: points (the aliased first mode sweeps through a multiple of the sampling rate inside the
#: set, where the loop's margin changes fast)
DENSE_FACTOR = 8


def _dense_family(plant, Ts, unc: UncertaintySet):
    """(family, its plants): the uncertainty set on a grid DENSE_FACTOR times finer."""
    fine = UncertaintySet(unc.stiffness_range, unc.damping_range,
                          DENSE_FACTOR * (unc.points - 1) + 1,
                          delay_grid(max(unc.delays), Ts, 2) if unc.delays else ())
    plants = fine.plants(plant, Ts)
    return _Family(plants), plants


def _robust_between_points(nominal, plants, dense, theta, K0, effort, rounds=3):
    """Re-tune while some plant of the dense grid is unstable or nearly so: its worst
    plants join the tuning family (cutting planes), and Nelder-Mead restarts from the last
    coefficients."""
    from scipy.optimize import minimize

    fam_dense, dense_plants = dense
    for _ in range(rounds):
        r = fam_dense.radii(theta)
        if r.max() < 0.999:
            break
        worst = np.argsort(-r)[:6]
        plants = plants + [dense_plants[i] for i in worst]
        cost, scale = _cost(nominal, _Family(plants), K0)
        res = minimize(cost, theta / scale, method="Nelder-Mead",
                       options=dict(maxiter=3000 * effort, xatol=1e-9, fatol=1e-12))
        theta = res.x * scale
    return theta


def _shaped_design(plant, Ts, K0, theta, t_ref, feedforward_gain, u_min, u_max,
                   nominal, delay: float = 0.0) -> ControllerDesign:
    """The design of feedback ``theta`` with the setpoint shaping and feedforward of a
    reference move of ``t_ref`` [s]: F_u = g A M / B(1), F_y = B M / B(1)."""
    b, a = nominal
    M = _reference(plant, Ts, max(1, int(round(t_ref / Ts))))
    B1 = b.sum()
    return ControllerDesign(Ts, plant, K0, feedforward_gain * np.convolve(a, M) / B1,
                            np.convolve(b, M) / B1, theta[:4].copy(), _feedback_den(theta),
                            float(u_min), float(u_max), "robust", delay=delay)


def predicted_step(d: ControllerDesign, plant_d=None, steps: int | None = None,
                   r: float = 1.0) -> np.ndarray:
    """Sampled response y_k of the linear loop (no limits) to a setpoint step r at k = 0,
    on the nominal discretised plant or on ``plant_d`` = (b, a)."""
    from scipy.signal import lfilter

    b, a = plant_d if plant_d is not None else discretize(d.plant, d.Ts, d.delay)
    steps = steps or int(round(0.05 / d.Ts))
    rr = np.full(steps, r)
    c, dc = d.ctrl_num, d.ctrl_den
    den = _zadd(np.convolve(a, dc), np.convolve(b, c))
    num = _zadd(np.convolve(np.convolve(b, dc), d.ff), np.convolve(np.convolve(b, c), d.ref))
    return lfilter(num, den, rr)


def _settling(y, target, band=0.02):
    out = np.flatnonzero(np.abs(y - target) > band * abs(target))
    return 0 if out.size == 0 else int(out[-1]) + 1


def _report(d: ControllerDesign, nominal) -> dict:
    """Predicted margins, bandwidth and step metrics of a design on the nominal model."""
    import control

    b, a = nominal
    L = d.feedback_tf * z_tf(b, a, d.Ts)
    # all crossings; the integrator's pole at z = 1 makes python-control report a phase
    # crossing at 0 Hz, which is not a margin: keep the crossings above 0.1 % of Nyquist
    with warnings.catch_warnings():       # (its fallback to the frequency response is fine)
        warnings.filterwarnings("ignore", "stability_margins: Falling back")
        gms, pms, sms, wpcs, wgcs, wmss = control.stability_margins(L, returnall=True)
    w_low = 1e-3 * math.pi / d.Ts
    keep_g = [(g, w) for g, w in zip(np.atleast_1d(gms), np.atleast_1d(wpcs)) if w > w_low]
    keep_p = [(p, w) for p, w in zip(np.atleast_1d(pms), np.atleast_1d(wgcs)) if w > w_low]
    gm, wpc = min(keep_g, key=lambda x: abs(math.log(x[0])) if x[0] > 0 else math.inf) \
        if keep_g else (math.inf, math.nan)
    pm, wgc = min(keep_p, key=lambda x: abs(x[0])) if keep_p else (math.inf, math.nan)
    # python-control does not look at the Nyquist frequency itself, where the phase of a
    # sampled loop often ends on -180 deg: take that crossing too
    Ln = complex(_zpoly_at(b, -1.0) * _zpoly_at(d.ctrl_num, -1.0)
                 / (_zpoly_at(a, -1.0) * _zpoly_at(d.ctrl_den, -1.0)))
    if Ln.real < 0 and abs(Ln.imag) <= 1e-9 * abs(Ln) and 1.0 / abs(Ln) < gm:
        gm, wpc = 1.0 / abs(Ln), math.pi / d.Ts
    sm = float(np.min(np.atleast_1d(sms))) if np.size(sms) else math.nan
    # (long enough for the shaped move to end and settle)
    y = predicted_step(d, nominal, max(int(round(0.05 / d.Ts)), 3 * d.ref.size))
    # closed-loop bandwidth r -> y: the first -3 dB frequency
    w = np.logspace(0, math.log10(math.pi / d.Ts) - 1e-6, 1500)
    zi = np.exp(-1j * w * d.Ts)
    Gw = _zpoly_at(b, zi) / _zpoly_at(a, zi)
    Cw = _zpoly_at(d.ctrl_num, zi) / _zpoly_at(d.ctrl_den, zi)
    T = Gw * (_zpoly_at(d.ff, zi) + Cw * _zpoly_at(d.ref, zi)) / (1 + Gw * Cw)
    below = np.flatnonzero(np.abs(T) < 10 ** (-3 / 20))
    bw = float(w[below[0]] / (2 * math.pi)) if below.size else float(w[-1] / 2 / math.pi)
    poles = np.roots(_zadd(np.convolve(a, d.ctrl_den), np.convolve(b, d.ctrl_num)))
    return {
        "kind": d.kind, "control_period": d.Ts,
        "gain_margin_db": float(20 * math.log10(gm)) if np.isfinite(gm) and gm > 0 else math.inf,
        "phase_margin_deg": float(pm) if np.isfinite(pm) else math.inf,
        "gain_crossover_hz": float(wgc / 2 / math.pi) if np.isfinite(wgc) else math.nan,
        "phase_crossover_hz": float(wpc / 2 / math.pi) if np.isfinite(wpc) else math.nan,
        "stability_margin": float(sm),
        "closed_loop_bandwidth_hz": bw,
        "nominal_spectral_radius": float(np.abs(poles).max()),
        "nominal_stable": bool(np.abs(poles).max() < 1.0),
        "predicted_overshoot_percent": float(max(0.0, y.max() - 1.0) * 100.0),
        "predicted_settling_time": _settling(y, 1.0) * d.Ts,
        "feedforward_taps": int(d.ff.size),
    }


def design_pid(plant, Ts: float, u_min: float, u_max: float, settling_time: float = 10e-3,
               detune_for_margin_db: float | None = None) -> ControllerDesign:
    """A plain PID on the same model, without shaping, notch or feedforward: the baseline.

    Tuned by pole placement on the plant's dominant mode (w0, zeta0, static gain K):
    closed-loop poles (s + w_c)^3 with w_c = 6 / settling_time, the derivative filtered at
    10 w_c, discretised with Tustin as a control.c2d user would. With
    ``detune_for_margin_db`` the gains are scaled down (x 0.8 at a time) until the sampled
    loop is stable with that gain margin, the usual fix when a tuned PID rings.
    """
    import control

    K0 = _check(plant, Ts, u_min, u_max, settling_time)
    num, den = _tf_coeffs(plant)
    poles = np.roots(den)
    cplx = poles[np.abs(poles.imag) > 1e-9 * np.abs(poles)]
    p = cplx[np.argmin(np.abs(cplx))] if cplx.size else poles[np.argmin(np.abs(poles))]
    w0 = abs(p)
    z0 = -p.real / w0
    wc = 6.0 / settling_time
    g = K0 * w0 * w0
    # K w0^2/(s^2 + 2 z0 w0 s + w0^2) with kp + ki/s + kd s: match (s + wc)^3
    kd = (3 * wc - 2 * z0 * w0) / g
    kp = (3 * wc * wc - w0 * w0) / g
    ki = wc ** 3 / g
    s = control.tf("s")
    pid = kp + ki / s + kd * s / (s / (10 * wc) + 1)
    Gd = control.c2d(plant, Ts, method="zoh")
    scale, stable = 1.0, False
    for _ in range(120):
        C = control.c2d(pid * scale, Ts, method="tustin")
        cl = control.feedback(C * Gd, 1)
        stable = bool(np.all(np.abs(control.poles(cl)) < 1.0))
        gm = control.stability_margins(C * Gd)[0]
        if detune_for_margin_db is None or (stable and np.isfinite(gm) and gm > 0 and
                                            20 * math.log10(gm) >= detune_for_margin_db):
            break
        scale *= 0.8
    n, dd = _tf_coeffs(C)
    n = np.concatenate([np.zeros(dd.size - n.size), n])     # to powers of z^-1
    d = ControllerDesign(Ts, plant, K0, np.zeros(1), np.ones(1), n / dd[0], dd / dd[0],
                         float(u_min), float(u_max), "pid")
    d.report.update(_report(d, discretize(plant, Ts)))
    d.report.update({"kp": float(kp * scale), "ki": float(ki * scale),
                     "kd": float(kd * scale), "detune_scale": float(scale),
                     "tuning": f"pole placement (s + {wc:.4g})^3, Tustin"
                               + (f", detuned to {detune_for_margin_db} dB gain margin"
                                  if detune_for_margin_db is not None else "")})
    return d
