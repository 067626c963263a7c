"""The fit: (force, point C) data -> continuous-time transfer function [SI] (:func:`identify`),
with its steps -- Markov parameters (:func:`~flexgripper.control.markov.markov_parameters`)
and ERA (:mod:`flexgripper.control.markov`), the aliasing branch of each pole
(``frequency_hint``; :mod:`flexgripper.control.aliasing`, whose :func:`frequency_hints` reads
the option), output-error refinement (:mod:`flexgripper.control.refinement`) -- and the fit
measure (:func:`nrmse`). Its data are an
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
from dataclasses import replace

import numpy as np

from ..errors import InputError, Problems
from .aliasing import (_continuous_poles, _frequency, alias_frequency, damped_frequency,
                       frequency_hints)
from .experiments import ExperimentData, seen_input
from .identified import (Fit, IdentificationResult, Pole, _by_frequency, _describe_source,
                         _software, plain)
from .markov import _era_poles, _hankel_rows, markov_parameters
from .modal_tf import _Modal
from .refinement import _best, _Estimation, _modal, _Start
from .uncertainty import LEVEL, parameter_intervals

__all__ = ["identify", "markov_parameters", "frequency_hints", "nrmse", "METHOD"]

MARKOV_LENGTH = 500        # Markov parameters of the ERA start: first pass
MARKOV_LENGTH_MAX = 2000   # and at most, for slowly decaying modes (cost ~ m^3)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# ============================================================================================
# the request and the estimation data


def _check_request(data, order, validation, frequency_hint):
    """(validation experiment or None, held-out fraction, hints [Hz]) of a request to
    :func:`identify`; every problem with it raised together."""
    p = Problems("identify")
    if not isinstance(data, ExperimentData):
        raise InputError([f"data: must be an ExperimentData, got {type(data).__name__}"],
                         where="identify")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 2 <= order <= 8:
        p.add("order", f"must be a whole number of poles from 2 to 8, got {order!r}")
    val_data, frac = _validation_split(p, validation)
    hints = _hint_values(p, frequency_hint)
    p.raise_if_any()
    return val_data, frac, hints


def _longest_stretch(data: ExperimentData) -> tuple[ExperimentData, str | None]:
    """The data, or with resets in them the longest stretch between two (from rest, as the
    model starts) and what it is: the device's state jumps to rest at a reset, which no
    linear model of the record as one experiment follows."""
    parts = data.stretches()
    if len(parts) == 1:
        return data, None
    a, b = max(parts, key=lambda p: p[1] - p[0])
    said = (f"the longest stretch between the device's {len(parts) - 1} reset(s): "
            f"{float(data.t[a]):.6g} to {float(data.t[b - 1]):.6g} s, {b - a} of {data.n} "
            "samples, from rest")
    if b - a < 2:
        raise InputError([f"data: nothing to identify in {said}"], where="identify")
    part = data.stretch(a, b)
    prov = dict(part.provenance)
    prov["stretch"] = {"first_slot": a, "slots": b - a, "of": data.n,
                       "from": float(data.t[a]), "to": float(data.t[b - 1])}
    part = replace(part, provenance=prov)
    return part, said


def _validation_split(p: Problems, validation):
    """(a second experiment or None, the fraction of the record held out) of ``validation``."""
    if isinstance(validation, ExperimentData):
        return validation, 0.0
    try:
        frac = float(validation if validation is not None else 0.0)
    except (TypeError, ValueError, OverflowError):
        frac = float("nan")
    if not (0.0 <= frac < 0.9):
        p.add("validation", f"must be a fraction in [0, 0.9) of the record, or "
                            f"ExperimentData, got {validation!r}")
        frac = 0.0
    return None, frac


def _hint_values(p: Problems, frequency_hint) -> list:
    """The frequency hints [Hz] of ``frequency_hint`` (a frequency or a list; none if None)."""
    hints = []
    if frequency_hint is None:
        return hints
    for h in np.atleast_1d(np.asarray(frequency_hint, dtype=object)).tolist():
        hv = _frequency(h)
        if hv is None:
            p.add("frequency_hint", f"must be frequencies > 0 [Hz], got {frequency_hint!r}")
            break
        hints.append(hv)
    return hints


def _estimation(data: ExperimentData, frac: float, order, feedthrough: bool) -> _Estimation:
    """The first 1 - frac of the record, checked to hold enough varying samples to fit."""
    n_est = data.n - int(round(frac * data.n))
    u = seen_input(data, data.u - data.rest_force)
    ue, ye = u[:n_est], data.y[:n_est]
    valid = np.isfinite(ye)
    if valid.sum() < 10 * order + 20:
        raise InputError([f"data: {int(valid.sum())} usable estimation samples; need at "
                          f"least {10 * order + 20}"], where="identify")
    scale = float(np.std(ye[valid]))
    if not scale > 0 or not np.any(ue != 0):
        raise InputError(["data: the output (or the force) does not vary: nothing to "
                          "identify"], where="identify")
    return _Estimation(u, ue, ye, valid, scale, n_est, data.dt, feedthrough)


# ============================================================================================
# steps 1 and 2: Markov parameters, ERA and the starts


def _markov(est: _Estimation, order, markov_length):
    """(Markov parameters, how many) for the ERA start: ``markov_length``, or by default
    min(500, N/4) lengthened (up to 2000) until the slowest decaying complex pair found has
    decayed by e^-3 within them."""
    n_est = est.n_est
    m = int(markov_length) if markov_length is not None else min(MARKOV_LENGTH, n_est // 4)
    if m < 2 * order + 6 or m > n_est // 2:
        raise InputError([f"markov_length: must be from {2 * order + 6} to {n_est // 2} for "
                          f"{n_est} estimation samples, got {m}"], where="identify")
    h = markov_parameters(est.ue, est.ye, m)
    if markov_length is None:
        z, _ = _era_poles(h, int(order), est.dt)
        mag = np.abs(z[(np.abs(z.imag) > 0) & (np.abs(z) < 1)])
        if mag.size:
            want = int(math.ceil(3.0 / -math.log(float(mag.max()))))
            if want > 1.2 * m:
                m = max(m, min(want, MARKOV_LENGTH_MAX, n_est // 4))
                h = markov_parameters(est.ue, est.ye, m)
    return h, m


def _starts(est: _Estimation, h, order) -> list:
    """The starts, best first: ERA of the requested order, and of higher orders reduced to
    the requested one by keeping the poles that carry most of the output (noise and poorly
    excited directions of the Markov estimate make spurious poles; the data say which
    matter)."""
    starts = []
    size = _hankel_rows(h.size)
    for r in sorted({int(order), int(order) + 2, int(order) + 4, 2 * int(order) + 2}):
        if r > size:
            continue
        pr, rl = _continuous_poles(_era_poles(h, r, est.dt)[0], est.dt)
        if r > order:
            pr, rl = _strongest(pr, rl, int(order), est.solve)
            if pr is None:
                continue
        starts.append(_Start(est.cost(pr, rl), pr, rl, r))
    starts.sort(key=lambda s: s.cost)
    return starts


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
# the fit measure, and what the user should know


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


def _score(modal: _Modal, data: ExperimentData, est: _Estimation, val_data, frac) -> Fit:
    """The NRMSE of the model simulated from the start of the record, on the estimation
    samples and on the validation data: a second experiment, the held-out end, or none."""
    ysim = modal.simulate(est.u, data.dt)
    est_fit = nrmse(est.ye, ysim[:est.n_est])
    n_est, y = est.n_est, data.y
    if val_data is not None:
        yv = modal.simulate(seen_input(val_data, val_data.u - val_data.rest_force),
                            val_data.dt)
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
    return Fit(v_fit, est_fit, vdesc, est.samples, n_val)


def _refinement_notes(sol) -> list:
    """Why the refinement stopped, if not by converging."""
    if sol is not None and sol.status == 0:
        return [f"the refinement stopped at its limit of {sol.nfev} evaluations "
                "(poles the data hardly determine: a lower order may do)"]
    if sol is not None and not sol.success:
        return [f"the refinement stopped: {sol.message}"]
    return []


def _alias_notes(modal: _Modal, dt: float) -> list:
    """The modes above the Nyquist frequency: where the samples see them ring."""
    notes = []
    nyq = 0.5 / dt
    for w, zz, _, _ in modal.pairs:
        fd = damped_frequency(w / (2 * math.pi), zz)
        if fd > nyq:
            fa = alias_frequency(fd, 1 / dt)
            notes.append(f"the mode at {w / (2 * math.pi):.6g} Hz is above the Nyquist "
                         f"frequency {nyq:g} Hz: the samples see it ring at {fa:.6g} Hz and "
                         f"fix its frequency only modulo {1 / dt:g} Hz (frequency_hint "
                         "placed it); its decay rate zeta w and gain they fix")
    return notes


def _validation_notes(fit: Fit, data: ExperimentData, est: _Estimation, val_data) -> list:
    """A held-out end that hardly moves, and a model that predicts the validation poorly."""
    notes = []
    if val_data is None and est.n_est < data.n:
        yv_ = data.y[est.n_est:][np.isfinite(data.y[est.n_est:])]
        if yv_.size > 1 and np.std(yv_) < 0.05 * est.scale:
            notes.append("the held-out end of the record hardly moves (a settled step?): "
                         "its NRMSE says little; validate on a second experiment")
    v_fit = fit.validation_nrmse
    if v_fit is not None and math.isfinite(v_fit) and v_fit < 50.0:
        notes.append(f"WARNING: the model predicts the validation data poorly (NRMSE "
                     f"{v_fit:.4g} %; 100 % is exact, 0 % no better than its mean): do not "
                     f"design from it without a better experiment")
    return notes


def _coincidence_notes(pairs) -> list:
    """Modes (w, zeta, ...) closer than their bandwidths: more order than the data support."""
    notes = []
    for i in range(len(pairs)):
        for j in range(i + 1, len(pairs)):
            (w1, z1, *_), (w2, z2, *_) = pairs[i], pairs[j]
            if abs(w1 - w2) < 2 * max(z1, z2, 1e-3) * max(w1, w2):
                notes.append(f"two modes nearly coincide ({w1 / 2 / math.pi:.6g} and "
                             f"{w2 / 2 / math.pi:.6g} Hz): the order is probably higher than "
                             "the data support")
    return notes


# ============================================================================================
# identify


METHOD = ("Markov parameters by least squares + ERA (python-control eigensys_realization) "
          "-> continuous poles (log z / dt{branch}) -> output-error refinement of the "
          "continuous modal model, exact zero-order hold (scipy least_squares, variable "
          "projection)")


def _method(hints: list, feedthrough: bool, refine: bool) -> str:
    """The method's description: :data:`METHOD` with the branch, the model's form and
    whether it was refined."""
    method = METHOD.format(branch=", the branch nearest frequency_hint" if hints else
                           ", principal branch: below the Nyquist frequency")
    method += "; feedthrough" if feedthrough else "; strictly proper"
    if not refine:
        method += " (refinement off)"
    return method


def _provenance(data: ExperimentData, val_data, order, feedthrough, m: int, hints: list,
                era_order: int, samples: int) -> dict:
    """The data's provenance with the identification's settings, date and software added
    (and the validation experiment's)."""
    prov = dict(data.provenance)
    prov["identification"] = {
        "date": _now(), "order": int(order), "feedthrough": bool(feedthrough),
        "markov_length": m, "frequency_hint": hints or None,
        "start": f"the {order} poles of an order-{era_order} ERA realization"
                 + (" that carry most of the output" if era_order > order else ""),
        "estimation_samples": samples,
        "software": _software()}
    if val_data is not None:
        prov["validation_data"] = plain(val_data.provenance)
    return prov


def _signals(data: ExperimentData):
    """(input, output) of the result: name, quantity and unit of the force and the output."""
    volts = data.input_unit == "V"
    return ({"name": data.input_name, "quantity": "voltage" if volts else "force",
             "unit": data.input_unit},
            {"name": data.output_name, "quantity": "displacement" if data.output_unit == "m"
             else "rotation", "unit": data.output_unit})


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

    val_data, frac, hints = _check_request(data, order, validation, frequency_hint)
    data, stretch = _longest_stretch(data)
    if val_data is not None:                # (scored the same way)
        val_data = _longest_stretch(val_data)[0]
    try:
        est = _estimation(data, frac, order, feedthrough)
    except InputError as exc:
        if stretch is None:
            raise
        raise InputError([f"{p}, in {stretch}" for p in exc.problems], where=exc.where) \
            from None
    h, m = _markov(est, order, markov_length)
    pairs, reals, sol, era_order = _best(est, _starts(est, h, order), hints, refine)
    modal = _modal(est, pairs, reals)
    fit = _score(modal, data, est, val_data, frac)
    intervals, iv_notes = (parameter_intervals(est, pairs, reals, data.origin_samples)
                           if refine else ({}, ()))
    notes = (([f"identified on {stretch}"] if stretch else []) + _refinement_notes(sol)
             + list(iv_notes) + _alias_notes(modal, data.dt)
             + _validation_notes(fit, data, est, val_data) + _coincidence_notes(modal.pairs))
    num, den = modal.polynomials()
    poles = _by_frequency(Pole.of(s) for s in modal.poles() if s.imag >= 0)
    prov = _provenance(data, val_data, order, feedthrough, m, hints, era_order, est.samples)
    return IdentificationResult(
        control.tf(num, den), int(order), modal.dc_gain, poles, fit,
        _method(hints, feedthrough, refine), data.dt, *_signals(data), prov,
        tuple(dict.fromkeys(notes)), data, val_data, modal, intervals, LEVEL)
