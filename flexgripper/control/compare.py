"""An identified transfer function against the mechanism model: the model's own frequency
response (:func:`model_frequency_response`), and the identified poles and DC gain beside the
model's first modes and static gain, aliases of modes above the Nyquist frequency named
(:func:`compare_with_model` -> :class:`Comparison` of :class:`ComparisonRow`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..mechanism.description import AXES
from .aliasing import alias_frequency, damped_frequency
from .identified import IdentificationResult, Pole

__all__ = ["model_frequency_response", "ComparisonRow", "Comparison", "compare_with_model"]


def model_frequency_response(model, omega, actuator: int = 0) -> np.ndarray:
    """The model's own frequency response from actuator force to the controlled output at
    omega [rad/s] (complex, output unit per N), every mode included:
    sum_i (c phi_i)(phi_i^T b) / (w_i^2 - w^2 + 2 j zeta_i w_i w), exact for the model's
    proportional (Rayleigh or modal) damping."""
    w = np.asarray(omega, dtype=float)
    c = model.controlled @ model.modes
    b = model.modes.T @ model.input_matrix[:, actuator]
    wi = model.omegas
    zi = model.damping_ratios
    den = wi[None, :] ** 2 - w[:, None] ** 2 + 2j * zi[None, :] * wi[None, :] * w[:, None]
    return (c * b / den).sum(axis=1)


@dataclass(frozen=True)
class ComparisonRow:
    """An identified pole beside the model mode nearest to it (None if no mode is)."""

    identified: Pole
    mode: object                   # flexgripper.mechanism.ModeRow or None
    frequency_error: float | None  # relative: identified / model - 1
    damping_error: float | None
    aliased: bool                  # the model mode is above the data's Nyquist frequency


@dataclass(frozen=True)
class Comparison:
    """Identified poles and DC gain beside the model's first modes and static gain."""

    rows: tuple
    dc_gain: float
    static_gain: float
    dc_gain_error: float           # relative
    modes: tuple                   # the model's first modes (ModeRow), with participation
    nyquist: float
    mechanism: str
    output: str
    notes: tuple = ()

    @property
    def first_mode(self) -> ComparisonRow | None:
        """The row of the model's first mode that carries point C's gain, if matched."""
        rows = [r for r in self.rows if r.mode is not None]
        return min(rows, key=lambda r: r.mode.number) if rows else None

    def describe(self) -> str:
        unit = "m/N" if not self.output.endswith("theta") else "rad/N"
        lines = [f"against the model {self.mechanism} ({self.output}):",
                 f"  DC gain  identified {self.dc_gain:.6e} {unit}   model static "
                 f"{self.static_gain:.6e} {unit}   error {100 * self.dc_gain_error:+.4f} %"]
        for r in self.rows:
            p = r.identified
            if r.mode is None:
                lines.append(f"  pole {p.frequency:12.6f} Hz  zeta {p.damping_ratio:.6f}   "
                             "(no model mode near it)")
                continue
            m = r.mode
            lines.append(
                f"  pole {p.frequency:12.6f} Hz  zeta {p.damping_ratio:.6f}   model mode "
                f"{m.number}: {m.frequency:12.6f} Hz  zeta {m.damping_ratio:.6f}   error "
                f"f {100 * r.frequency_error:+.4f} %  zeta {100 * r.damping_error:+.3f} %"
                + ("  (above Nyquist)" if r.aliased else ""))
        lines.append("  model's first modes (share of the static gain at the output):")
        for m in self.modes:
            above = "  above Nyquist" if m.frequency > self.nyquist else ""
            lines.append(f"    {m.number:3d}  {m.frequency:14.6f} Hz  zeta "
                         f"{m.damping_ratio:.4f}  share {100 * m.participation:9.5f} %{above}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"mechanism": self.mechanism, "output": self.output,
                "dc_gain": self.dc_gain, "static_gain": self.static_gain,
                "dc_gain_error": self.dc_gain_error,
                "poles": [{"frequency": r.identified.frequency,
                           "damping_ratio": r.identified.damping_ratio,
                           "model_mode": None if r.mode is None else r.mode.number,
                           "model_frequency": None if r.mode is None else r.mode.frequency,
                           "model_damping_ratio": (None if r.mode is None
                                                   else r.mode.damping_ratio),
                           "frequency_error": r.frequency_error,
                           "damping_error": r.damping_error, "above_nyquist": r.aliased}
                          for r in self.rows],
                "model_modes": [{"number": m.number, "frequency": m.frequency,
                                 "damping_ratio": m.damping_ratio,
                                 "participation": m.participation} for m in self.modes],
                "nyquist": self.nyquist, "notes": list(self.notes)}


def compare_with_model(result: IdentificationResult, model, *, count: int = 6,
                       actuator: int = 0, min_share: float = 1e-4) -> Comparison:
    """The identified poles and DC gain beside ``model``'s first ``count`` modes and its
    static gain (``unit_gains``) from actuator ``actuator`` to its controlled output.

    Each identified complex pair is matched to the nearest (in frequency ratio, within a
    factor 1.5) of the model's modes that carry at least ``min_share`` of the output's
    static gain (a mode the actuator does not excite cannot be identified from its data);
    a model mode is used once. Real poles (quasi-static parts) are listed unmatched.
    """
    from ..mechanism import modal_table, unit_gains

    name, axis = model.spec.controlled_output
    static = float(unit_gains(model)[name][axis, actuator])
    modes = tuple(modal_table(model, count=min(count, model.ndof), actuator=actuator))
    cands = [m for m in modal_table(model, count=model.ndof, actuator=actuator)
             if abs(m.participation) >= min_share]
    out_name = f"{name}.{AXES[axis]}"
    nyq = result.nyquist
    match = _match(result.poles, cands)
    rows = [_row(p, match.get(i), nyq) for i, p in enumerate(result.poles)]
    notes = (_output_notes(result, out_name) + _unplaced_alias_notes(rows, cands, nyq)
             + _unseen_mode_notes(rows, cands, nyq))
    dc = float(result.dc_gain)
    return Comparison(tuple(rows), dc, static, dc / static - 1.0 if static else math.nan,
                      modes, nyq, model.spec.name, out_name, tuple(notes))


def _match(poles, cands) -> dict:
    """{index of an identified pair: the model mode matched to it}: nearest frequency ratio
    first, within a factor 1.5, each mode used once."""
    scored = sorted(((abs(math.log(p.frequency / m.frequency)), i, j)
                     for i, p in enumerate(poles) for j, m in enumerate(cands) if p.is_pair),
                    key=lambda t: t[0])
    match, used = {}, set()
    for d, i, j in scored:
        if i in match or j in used or d > math.log(1.5):
            continue
        match[i] = cands[j]
        used.add(j)
    return match


def _row(p: Pole, m, nyq: float) -> ComparisonRow:
    """The row of identified pole p beside model mode m (None: unmatched)."""
    if m is None:
        return ComparisonRow(p, None, None, None, False)
    return ComparisonRow(p, m, p.frequency / m.frequency - 1.0,
                         p.damping_ratio / m.damping_ratio - 1.0
                         if m.damping_ratio > 0 else None, m.frequency > nyq)


def _output_notes(result: IdentificationResult, out_name: str) -> list:
    """A note if the identified output is not the model's controlled output."""
    if result.output.get("name") in (None, out_name):
        return []
    return [f"the identified output is {result.output.get('name')}, the model's "
            f"controlled output is {out_name}"]


def _mode_alias(m, fs: float) -> float:
    """Where the samples (at fs [Hz]) see model mode m ring [Hz]."""
    return alias_frequency(damped_frequency(m.frequency, m.damping_ratio), fs)


def _unplaced_alias_notes(rows, cands, nyq: float) -> list:
    """For each unmatched identified pair that rings and decays like an unmatched model mode
    above the Nyquist frequency: that it is that mode's alias (what the data do tell)."""
    notes = []
    fs = 2 * nyq
    for r in rows:
        if r.mode is not None or not r.identified.is_pair:
            continue
        q = r.identified
        for m in cands:
            if m.frequency <= nyq or any(rr.mode is m for rr in rows):
                continue
            fa = _mode_alias(m, fs)
            sig_m = m.damping_ratio * 2 * math.pi * m.frequency
            if abs(q.s.imag / (2 * math.pi) - fa) < 0.05 * fs and 0.5 < -q.s.real / sig_m < 2:
                notes.append(
                    f"the pole at {q.frequency:.6g} Hz is the alias of model mode {m.number} "
                    f"({m.frequency:.6g} Hz, above the Nyquist frequency {nyq:g} Hz): damped "
                    f"frequency {q.s.imag / (2 * math.pi):.6g} Hz vs {fa:.6g} Hz, decay rate "
                    f"zeta w {-q.s.real:.6g} 1/s vs {sig_m:.6g} 1/s "
                    f"({100 * (-q.s.real / sig_m - 1):+.3f} %); give a frequency hint to "
                    "place it")
                break
    return notes


def _unseen_mode_notes(rows, cands, nyq: float) -> list:
    """The unmatched model modes above the Nyquist frequency that carry >= 1 % of the gain,
    and where the samples see them ring."""
    return [f"model mode {m.number} ({m.frequency:.6g} Hz, "
            f"{100 * m.participation:.4g} % of the gain) is above the Nyquist "
            f"frequency {nyq:g} Hz; sampled, it rings at {_mode_alias(m, 2 * nyq):.6g} Hz"
            for m in cands
            if m.frequency > nyq and abs(m.participation) >= 0.01
            and all(r.mode is not m for r in rows)]
