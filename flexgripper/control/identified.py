"""An identification's result and its file: :class:`IdentificationResult` (the transfer
function, its :class:`Pole` list, the :class:`Fit`, method, provenance, notes), :func:`plain`
(the YAML/JSON-safe form of provenance and results), and the YAML file format
``flexgripper/identified_tf`` (:data:`FORMAT`, :data:`VERSION`) written by
:func:`save_identified` and read back, every field checked, by :func:`load_identified`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, Problems
from ..validate import number, read_yaml, shown
from .experiments import ExperimentData
from .modal_tf import _Modal, _modal_from

__all__ = ["IdentificationResult", "Pole", "Fit", "plain", "save_identified", "load_identified",
           "against_mechanism", "FORMAT", "VERSION"]

#: the input's name of a TF identified from a recording without a mechanism to name it
UNNAMED_INPUT = "force"

FORMAT = "flexgripper/identified_tf"
VERSION = 1


# ============================================================================================
# results


@dataclass(frozen=True)
class Pole:
    """One pole (a complex pair counts once, by its upper member): natural frequency |s|/2pi
    [Hz], damping ratio -Re(s)/|s| (1 for a real pole), and s [1/s]."""

    frequency: float
    damping_ratio: float
    s: complex

    @property
    def is_pair(self) -> bool:
        return self.s.imag != 0.0

    @classmethod
    def of(cls, s: complex) -> "Pole":
        s = complex(s)
        w = abs(s)
        return cls(w / (2 * math.pi), -s.real / w if w > 0 else 1.0, s)


def _by_frequency(poles) -> tuple:
    """The poles sorted by frequency, then damping ratio: the order of
    :attr:`IdentificationResult.poles`."""
    return tuple(sorted(poles, key=lambda q: (q.frequency, q.damping_ratio)))


@dataclass(frozen=True)
class Fit:
    """NRMSE [%] of the simulated model (100 = perfect, 0 = as good as the mean)."""

    validation_nrmse: float | None
    estimation_nrmse: float
    validation: str
    n_estimation: int
    n_validation: int


@dataclass(frozen=True)
class IdentificationResult:
    """An identified transfer function from actuator force [N] to the controlled output.

    ``tf``: continuous-time ``control.TransferFunction`` (s in 1/s; output unit per N);
    ``poles``: sorted by frequency; ``dc_gain`` [output unit per N]; ``fit``: NRMSE on
    validation and estimation data; ``method``: how; ``provenance``: the data's source and
    the identification's settings and date; ``data`` / ``validation_data``: the experiments
    (None when loaded from a file); ``notes``: what the user should know (aliasing...).
    """

    tf: object
    order: int
    dc_gain: float
    poles: tuple
    fit: Fit
    method: str
    sampling_period: float
    input: dict
    output: dict
    provenance: dict
    notes: tuple = ()
    data: ExperimentData | None = None
    validation_data: ExperimentData | None = None
    modal: _Modal | None = field(default=None, repr=False)
    #: name -> control.uncertainty.Interval (f1, zeta1, ..., dc_gain), at ``level``
    intervals: dict = field(default_factory=dict)
    level: float = 0.95

    @property
    def numerator(self) -> np.ndarray:
        return np.asarray(self.tf.num[0][0], dtype=float)

    @property
    def denominator(self) -> np.ndarray:
        return np.asarray(self.tf.den[0][0], dtype=float)

    @property
    def nyquist(self) -> float:
        return 0.5 / self.sampling_period

    def simulate(self, u, dt: float | None = None) -> np.ndarray:
        """Output at t_k (before u[k] acts) from rest for the force deviation u (held over
        each period dt, default the identification's), exact zero-order hold."""
        h = self.sampling_period if dt is None else float(dt)
        return self.modal.simulate(np.asarray(u, dtype=float), h)

    def describe(self) -> str:
        unit, iu = self.output.get("unit", "m"), self.input.get("unit", "N")
        lines = [f"identified: {self.order} pole(s), {self.input.get('name', 'force')} [{iu}] "
                 f"-> {self.output.get('name', 'output')} [{unit}], sampled every "
                 f"{self.sampling_period:g} s (Nyquist {self.nyquist:g} Hz)",
                 f"  DC gain {self.dc_gain:.6e} {unit}/{iu}"]
        for p in self.poles:
            kind = "pair" if p.is_pair else "real"
            lines.append(f"  pole {kind}: {p.frequency:12.6f} Hz  damping ratio "
                         f"{p.damping_ratio:.6f}")
        if self.intervals:
            lines.append(f"  {self.level:.0%} confidence intervals (from the fit's "
                         f"residuals):")
            for name, iv in self.intervals.items():
                lines.append(f"    {name:9s} {iv.value:.8g}  +- {iv.std:.3g} (1 sigma)  "
                             f"[{iv.low:.8g}, {iv.high:.8g}]")
        f = self.fit
        val = f"{f.validation_nrmse:.3f} %" if f.validation_nrmse is not None else "n/a"
        lines.append(f"  fit (NRMSE): validation {val} ({f.validation}), estimation "
                     f"{f.estimation_nrmse:.3f} %")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Plain (YAML/JSON) form: the file format of :func:`save_identified`."""
        f = self.fit
        return {
            "format": FORMAT, "version": VERSION,
            "input": dict(self.input), "output": dict(self.output),
            "units": {"numerator_denominator": "descending powers of s [1/s]; "
                      f"G(s) in {self.output.get('unit', 'm')}/{self.input.get('unit', 'N')}",
                      "frequency": "Hz",
                      "dc_gain": f"{self.output.get('unit', 'm')}/{self.input.get('unit', 'N')}",
                      "sampling_period": "s"},
            "order": int(self.order),
            "numerator": [float(v) for v in self.numerator],
            "denominator": [float(v) for v in self.denominator],
            "dc_gain": float(self.dc_gain),
            "poles": [{"frequency": float(p.frequency), "damping_ratio": float(p.damping_ratio),
                       "real": float(p.s.real), "imag": float(p.s.imag)} for p in self.poles],
            "fit": {"validation_nrmse_percent": (None if f.validation_nrmse is None
                                                 else float(f.validation_nrmse)),
                    "estimation_nrmse_percent": float(f.estimation_nrmse),
                    "validation": f.validation, "estimation_samples": int(f.n_estimation),
                    "validation_samples": int(f.n_validation)},
            "method": self.method,
            "sampling_period": float(self.sampling_period),
            "provenance": plain(self.provenance),
            "notes": list(self.notes),
            **({"confidence": {"level": float(self.level), "from": "the fit's residuals",
                               **{k: plain(v.to_dict()) for k, v in self.intervals.items()}}}
               if self.intervals else {}),
        }


def plain(x, finite: bool = False):
    """``x`` as YAML/JSON-safe builtins (dicts, lists, numbers, strings); ``finite``: NaN
    and inf become None (JSON has no such numbers)."""
    if isinstance(x, dict):
        return {str(k): plain(v, finite) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v, finite) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist(), finite)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return None if finite and not math.isfinite(v) else v
    if isinstance(x, (np.integer, int)) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if x is None or isinstance(x, str):
        return x
    return str(x)


def _software() -> str:
    import control
    import scipy

    from .. import __version__

    return (f"flexgripper {__version__}, python-control {control.__version__}, scipy "
            f"{scipy.__version__}, numpy {np.__version__}")


def _describe_source(prov: dict) -> str:
    if prov.get("source") == "simulation":
        e = prov.get("experiment", {})
        s = f"simulated {e.get('kind', '?')} on {prov.get('mechanism', '?')}"
        if "seed" in e:
            s += f" (seed {e['seed']})"
        return s
    if prov.get("source") == "recording":
        return f"recording {prov.get('recording')}"
    return "given data"


# ============================================================================================
# YAML


def save_identified(result: IdentificationResult, path, header: str | None = None) -> Path:
    """Write ``result`` as YAML (the fields of :meth:`IdentificationResult.to_dict`), with
    ``header`` as a comment block on top."""
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def lists(dumper, data):       # numbers on one line, mappings as blocks
        flat = all(not isinstance(v, (list, dict)) for v in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)

    Dumper.add_representer(list, lists)
    path = Path(path)
    text = yaml.dump(result.to_dict(), Dumper=Dumper, sort_keys=False,
                     default_flow_style=False, width=100, allow_unicode=True)
    head = ""
    if header:
        head = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    try:
        path.write_text(head + text, encoding="utf-8")
    except OSError as exc:
        raise InputError([f"cannot write the file: {exc.strerror or exc}"], where=str(path)) \
            from None
    return path


_TOP = ("format", "version", "input", "output", "units", "order", "numerator", "denominator",
        "dc_gain", "poles", "fit", "method", "sampling_period", "provenance", "notes",
        "confidence")


def _numbers(p: Problems, key: str, value, nonempty=True):
    if not isinstance(value, list) or (nonempty and not value):
        p.add(key, f"must be a non-empty list of numbers, got {shown(value)}")
        return None
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            p.add(f"{key}[{i}]", f"must be a finite number, got {shown(v)}")
            return None
        out.append(float(v))
    return np.array(out)


def _number(p: Problems, key: str, value, positive=False, allow_none=False):
    if value is None and allow_none:
        return None
    return number(p, key, value, positive=positive)


def load_identified(path) -> IdentificationResult:
    """Read a file written by :func:`save_identified`; every problem is named by its field
    (``denominator[0]: must be nonzero``, ``poles[1]: ... is not a root of the
    denominator``) and raised together as one :class:`InputError`."""
    import control

    where = str(path)
    doc, _ = read_yaml(path)
    p = Problems(where)
    if not isinstance(doc, dict):
        p.add("", "must be a mapping of fields (an identified transfer function)")
        p.raise_if_any()
    inp, out = _check_header(p, doc)
    num, den, order = _read_polynomials(p, doc)
    dc = _read_dc_gain(p, doc.get("dc_gain"), num, den)
    dtv = _number(p, "sampling_period", doc.get("sampling_period"), positive=True)
    poles = _read_poles(p, doc.get("poles"), den, order)
    fit, vn, en = _read_fit(p, doc.get("fit"))
    prov = _read_provenance(p, doc.get("provenance"))
    method = _read_method(p, doc.get("method"))
    p.raise_if_any()
    modal = _modal_from(num, den, poles)
    if modal is None:
        raise InputError(["poles: repeated poles cannot be simulated from this file"],
                         where=where)
    return IdentificationResult(control.tf(num, den), int(order), float(dc),
                                _by_frequency(poles), _fit_of(fit, vn, en), method,
                                float(dtv), dict(inp), dict(out), dict(prov),
                                tuple(str(n) for n in (doc.get("notes") or [])), None, None,
                                modal, *_read_confidence(doc.get("confidence"), where))


def against_mechanism(ident: IdentificationResult, spec) -> tuple[list, list]:
    """(problems, warnings) of the transfer function ``ident`` for the mechanism ``spec``,
    each naming the field: an output in another unit than the controlled axis's (m for x
    and y, rad for theta) is a problem; an output or input name that is not the mechanism's
    (``C.x`` for its controlled output and axis, an actuator's name) is a warning (a
    transfer function identified on another mechanism is a robustness experiment)."""
    from ..mechanism.spec import AXES

    problems, warnings = [], []
    if spec.controlled_output is None:
        return problems, warnings
    name, axis = spec.controlled_output
    want = f"{name}.{AXES[axis]}"
    out, inp = ident.output or {}, ident.input or {}
    unit = "rad" if AXES[axis] == "theta" else "m"
    if out.get("unit", unit) != unit:
        problems.append(f"output.unit: {shown(out.get('unit'))}, but the mechanism's "
                        f"controlled output {want} is in {unit}")
    if out.get("name") is not None and out.get("name") != want:
        warnings.append(f"output.name: {shown(out.get('name'))} is not the mechanism's "
                        f"controlled output {want}")
    actuators = [a.name for a in spec.actuators]
    if inp.get("name") not in (None, UNNAMED_INPUT, *actuators):
        warnings.append(f"input.name: {shown(inp.get('name'))} is not an actuator of the "
                        f"mechanism ({', '.join(actuators)})")
    return problems, warnings


def _read_confidence(conf, where: str):
    """(intervals, level) of the optional ``confidence`` block."""
    from .uncertainty import Interval

    if conf is None:
        return {}, 0.95
    p = Problems(where)
    if not isinstance(conf, dict):
        p.add("confidence", f"must be a mapping, got {shown(conf)}")
        p.raise_if_any()
    level = _number(p, "confidence.level", conf.get("level"), positive=True)
    out = {}
    for k, v in conf.items():
        if k in ("level", "from"):
            continue
        keys = ("value", "std", "low", "high")
        if not isinstance(v, dict) or set(v) != set(keys):
            p.add(f"confidence.{k}", f"must be a mapping of {', '.join(keys)}, got {shown(v)}")
            continue
        vals = [_number(p, f"confidence.{k}.{f}", v[f]) for f in keys]
        if None not in vals:
            if not vals[2] <= vals[0] <= vals[3]:
                p.add(f"confidence.{k}", f"value {vals[0]:g} is not inside [low, high]")
            out[k] = Interval(*vals)
    p.raise_if_any()
    return out, level


def _check_header(p: Problems, doc: dict):
    """(input, output) of the file, with its fields, format, version and units checked."""
    for k in doc:
        if k not in _TOP:
            p.add(str(k), f"is not a field (fields: {', '.join(_TOP)})")
    if doc.get("format") != FORMAT:
        p.add("format", f"must be {FORMAT!r}, got {shown(doc.get('format'))}")
    if doc.get("version") != VERSION:
        p.add("version", f"must be {VERSION}, got {shown(doc.get('version'))}")
    inp, out = doc.get("input"), doc.get("output")
    if not isinstance(inp, dict) or inp.get("unit") not in ("N", "V"):
        p.add("input.unit", f"must be N (a force) or V (a piezo stack's voltage), got "
                            f"{shown(inp.get('unit') if isinstance(inp, dict) else inp)}")
    if not isinstance(out, dict) or out.get("unit") not in ("m", "rad"):
        p.add("output.unit", f"must be m or rad, got "
                             f"{shown(out.get('unit') if isinstance(out, dict) else out)}")
    return inp, out


def _read_polynomials(p: Problems, doc: dict):
    """(numerator, denominator, order) of the file: a proper transfer function whose
    denominator's degree is the order (None for what is wrong)."""
    num = _numbers(p, "numerator", doc.get("numerator"))
    den = _numbers(p, "denominator", doc.get("denominator"))
    order = doc.get("order")
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 8:
        p.add("order", f"must be a whole number of poles from 1 to 8, got {shown(order)}")
        order = None
    if den is not None:
        if den[0] == 0:
            p.add("denominator[0]", "must be nonzero (the leading coefficient)")
            den = None
        elif order is not None and den.size - 1 != order:
            p.add("order", f"is {order} but the denominator has degree {den.size - 1}")
    if num is not None and den is not None and num.size > den.size:
        p.add("numerator", f"has degree {num.size - 1} > the denominator's {den.size - 1} "
                           "(improper)")
        num = None
    return num, den, order


def _read_dc_gain(p: Problems, value, num, den):
    """The file's DC gain [output unit per N], checked against numerator/denominator at 0."""
    dc = _number(p, "dc_gain", value)
    if dc is not None and num is not None and den is not None:
        if den[-1] == 0:
            p.add("denominator", "has a pole at s = 0 (no finite DC gain)")
        else:
            g = num[-1] / den[-1]
            if abs(g - dc) > 1e-6 * max(abs(g), abs(dc), 1e-300):
                p.add("dc_gain", f"{dc!r} does not match numerator/denominator at s = 0 ({g!r})")
    return dc


def _read_poles(p: Problems, raw, den, order) -> list:
    """The file's poles, each consistent in itself and a root of the denominator, as many
    as the order (pairs count twice)."""
    poles = []
    if not isinstance(raw, list) or not raw:
        p.add("poles", "must be a non-empty list of {frequency, damping_ratio, real, imag}")
        return poles
    roots = np.roots(den) if den is not None else None
    count = 0
    for i, item in enumerate(raw):
        s = _read_pole(p, f"poles[{i}]", item, roots)
        if s is None:
            continue
        count += 2 if s.imag > 0 else 1
        poles.append(Pole.of(s))
    if order is not None and poles and count != order:
        p.add("poles", f"list {count} pole(s) (pairs count twice), the order is {order}")
    return poles


def _read_pole(p: Problems, key: str, item, roots) -> complex | None:
    """s of one listed pole {frequency, damping_ratio, real, imag} (None if a field is not a
    number), its frequency and damping ratio those of s, s a root (of ``roots``)."""
    if not isinstance(item, dict):
        p.add(key, "must be a mapping {frequency, damping_ratio, real, imag}")
        return None
    vals = {k: _number(p, f"{key}.{k}", item.get(k))
            for k in ("frequency", "damping_ratio", "real", "imag")}
    if any(v is None for v in vals.values()):
        return None
    s = complex(vals["real"], vals["imag"])
    ref = Pole.of(s)
    if abs(ref.frequency - vals["frequency"]) > 1e-9 * max(ref.frequency, 1e-300) or \
            abs(ref.damping_ratio - vals["damping_ratio"]) > 1e-9:
        p.add(key, f"frequency {vals['frequency']!r} Hz / damping_ratio "
                   f"{vals['damping_ratio']!r} do not match s = {s} "
                   f"({ref.frequency!r} Hz, {ref.damping_ratio!r})")
    if roots is not None:
        dist = np.abs(roots - s).min()
        if dist > 1e-6 * max(abs(s), 1.0):
            p.add(key, f"s = {s} is not a root of the denominator (nearest root "
                       f"{roots[np.argmin(np.abs(roots - s))]})")
    if vals["imag"] < 0:
        p.add(f"{key}.imag", "must be >= 0 (a pair is listed by its upper pole)")
    return s


def _read_fit(p: Problems, fit):
    """(the fit mapping, validation NRMSE, estimation NRMSE) of the file's ``fit``."""
    if not isinstance(fit, dict):
        p.add("fit", "must be a mapping {validation_nrmse_percent, estimation_nrmse_percent, "
                     "validation, ...}")
        return {}, None, None
    vn = _number(p, "fit.validation_nrmse_percent", fit.get("validation_nrmse_percent"),
                 allow_none=True)
    en = _number(p, "fit.estimation_nrmse_percent", fit.get("estimation_nrmse_percent"))
    return fit, vn, en


def _fit_of(fit: dict, vn, en) -> Fit:
    """The :class:`Fit` of a checked file's ``fit`` mapping and its NRMSE values."""
    return Fit(vn, en if en is not None else float("nan"), str(fit.get("validation", "")),
               int(fit.get("estimation_samples", 0) or 0),
               int(fit.get("validation_samples", 0) or 0))


def _read_provenance(p: Problems, prov):
    """The file's provenance, checked to be a mapping."""
    if not isinstance(prov, dict):
        p.add("provenance", "must be a mapping (mechanism, experiment, sampling period, date)")
    return prov


def _read_method(p: Problems, method):
    """The file's method, checked to be a text."""
    if not isinstance(method, str) or not method:
        p.add("method", f"must be a text, got {shown(method)}")
    return method
