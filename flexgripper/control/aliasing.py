"""Step 2 of the fit (:func:`flexgripper.control.era.identify`): discrete poles carried to
continuous time (:func:`_continuous_poles`, the principal branch), and the aliasing branch of
each mode -- a sampled mode is known only modulo the sampling frequency: a 902.6 Hz mode
sampled at 1 kHz rings exactly like one at 97.4 Hz, 1097.4 Hz, ... -- picked by a frequency
hint (:func:`_place`; :func:`frequency_hints` reads the option). What the samples see of a
mode: its damped frequency (:func:`damped_frequency`) folded into the band below the Nyquist
frequency (:func:`alias_frequency`).
"""

from __future__ import annotations

import math

from ..errors import InputError

__all__ = ["frequency_hints", "damped_frequency", "alias_frequency"]


def damped_frequency(frequency: float, damping_ratio: float) -> float:
    """f sqrt(1 - zeta^2) [Hz] of a mode of natural frequency f [Hz] (0 when overdamped)."""
    return frequency * math.sqrt(max(1.0 - damping_ratio * damping_ratio, 0.0))


def alias_frequency(frequency: float, fs: float) -> float:
    """|f - k fs| [Hz], k the nearest whole number: where a sampled sine of f [Hz] shows at
    the sampling frequency fs [Hz] (between 0 and fs / 2)."""
    return abs(frequency - round(frequency / fs) * fs)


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
    out = list(pairs)
    used_p, used_h = set(), set()
    for _, i, j, fc, sigma in sorted(_branch_candidates(pairs, hints, dt)):
        if i in used_p or j in used_h:
            continue
        used_p.add(i)
        used_h.add(j)
        w = math.hypot(sigma, 2 * math.pi * fc)
        out[i] = (w, sigma / w)
    return out


def _branch_candidates(pairs, hints, dt) -> list:
    """(distance [Hz], pair i, hint j, branch frequency [Hz], decay rate [1/s]) of the branch
    of each pair nearest to each hint: |k/dt +- f_d| for k next to the hint's."""
    fs = 1.0 / dt
    cand = []
    for i, (w, z) in enumerate(pairs):
        sigma, fa = z * w, w * math.sqrt(max(1.0 - z * z, 0.0)) / (2 * math.pi)
        for j, f in enumerate(hints):
            k = round(f / fs)
            fcs = [kk * fs + sign * fa for kk in (k - 1, k, k + 1) for sign in (1, -1)]
            fc = min((c for c in fcs if c > 0), key=lambda c: abs(c - f))
            cand.append((abs(fc - f), i, j, fc, sigma))
    return cand


def frequency_hints(values, model, dt: float, option: str = "frequency_hint"):
    """(hints [Hz] or None, what they are) for :func:`~flexgripper.control.era.identify` from
    ``values``: ['auto'] (the model's modes above the Nyquist frequency that carry >= 1 % of
    the gain; none without a model), ['none'], or frequencies [Hz]."""
    values = [values] if isinstance(values, (str, int, float)) else list(values)
    words = [str(w).lower() for w in values]
    if words in (["auto"], ["none"]):
        if words == ["none"] or model is None:
            return None, "none"
        return _hints_from_model(model, dt)
    out = []
    for w in values:
        v = _frequency(w)
        if v is None:
            raise InputError([f"{option}: must be frequencies > 0 [Hz], 'auto' or "
                              f"'none', got {w!r}"])
        out.append(v)
    return out, "given: " + ", ".join(f"{v:g} Hz" for v in out)


def _frequency(value) -> float | None:
    """``value`` as a frequency [Hz]: a finite number > 0, else None."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def _hints_from_model(model, dt: float):
    """(the model's modes [Hz] above the Nyquist frequency carrying >= 1 % of the gain, or
    None; what they are): the 'auto' frequency hints."""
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
