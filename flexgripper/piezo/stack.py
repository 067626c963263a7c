"""A piezo stack between the base and the shuttle (``stack:`` on an actuator).

::

    actuators:
      - {name: piezo, body: shuttle, point: [0.0, 0.3e-3], direction: [0, 1],
         reaction_body: base,
         stack: {stiffness: 50.0e6, stroke_per_volt: 65.0e-9, voltage_limits: [0.0, 100.0],
                 hysteresis: 0.12, creep: 0.01}}

The stack is an active element of free extension d e (d the stroke per volt, e its
effective voltage) in series with its stiffness k, between the actuator's point and its
reaction body. Its force on the mechanism is k (d e - delta), delta the actuator point's
travel along the direction; so the assembly gains k along that direction (the modes move:
a stack 4000 times stiffer than the shuttle pins it) and the engine's input is e, a force
of k d per volt. The effective voltage is the voltage through the hysteresis and the creep
(:mod:`.hysteresis`, :mod:`.creep`); without them (``actuators: ideal``) it is the voltage.

Defaults, typical of a 5 x 5 x 9 mm multilayer stack of soft PZT: 6.5 um at 100 V
(65 nm/V) over 0 to 100 V, 50 N/um, a blocking force of 325 N, a pull limit of 30 N
(a preloaded or bonded stack takes little tension), a major loop 12 % of the stroke wide,
1 % creep per decade from 0.1 s to 10^4 s. The stack's own mass (a few grams, its
resonance above 100 kHz) is left out.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from ..errors import Problems
from ..validate import number, shown
from .creep import Creep
from .hysteresis import PIModel

__all__ = ["StackSpec", "Stack", "parse_stack", "effective_voltages"]


@dataclass(frozen=True)
class StackSpec:
    stiffness: float = 50.0e6            # [N/m]
    stroke_per_volt: float = 65.0e-9     # [m/V], t0 after a step
    voltage_min: float = 0.0             # [V]
    voltage_max: float = 100.0           # [V]
    pull_limit: float = 30.0             # [N] of tension the stack takes
    hysteresis: float = 0.12             # major loop's width over its stroke [-]
    operators: int = 8                   # play operators of the PI model
    creep: float = 0.01                  # per decade of time [-]
    creep_from: float = 0.1              # t0 [s]
    creep_to: float = 1.0e4              # t1 [s]

    @property
    def gain(self) -> float:
        """The engine's input per effective volt: the blocked force of one volt [N/V]."""
        return self.stiffness * self.stroke_per_volt

    @property
    def blocking_force(self) -> float:
        """The force of the stack held rigidly at its maximum voltage [N]."""
        return self.gain * self.voltage_max

    def hysteresis_model(self) -> PIModel | None:
        if self.hysteresis == 0.0:
            return None
        return PIModel.from_width(self.hysteresis, self.voltage_min, self.voltage_max,
                                  self.operators)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["voltage_limits"] = [d.pop("voltage_min"), d.pop("voltage_max")]
        return d


_RULES = {
    "stiffness": (float, lambda v: 1e3 <= v <= 1e11, "a stiffness in [1e3, 1e11] N/m"),
    "stroke_per_volt": (float, lambda v: 1e-12 <= v <= 1e-5,
                        "a free stroke per volt in [1e-12, 1e-5] m/V"),
    "pull_limit": (float, lambda v: 0 <= v < float("inf"), "a tension >= 0 [N]"),
    "hysteresis": (float, lambda v: 0 <= v < 0.5, "a width over the stroke in [0, 0.5)"),
    "operators": (int, lambda v: 2 <= v <= 64, "a whole number of play operators, 2 to 64"),
    "creep": (float, lambda v: 0 <= v <= 0.1, "a creep per decade in [0, 0.1]"),
    "creep_from": (float, lambda v: 1e-4 <= v <= 1e6, "a time in [1e-4, 1e6] s"),
    "creep_to": (float, lambda v: 1e-3 <= v <= 1e9, "a time in [1e-3, 1e9] s"),
}


def parse_stack(p: Problems, path: str, raw) -> StackSpec | None:
    """An actuator's ``stack:`` mapping, each problem named by its field (``path``.field)."""
    from ..sensing.spec import read_fields

    if raw is None:
        return None
    if raw == "default":
        return StackSpec()
    if not isinstance(raw, dict):
        p.add(path, f"must be a mapping of fields (or default), got {shown(raw)}")
        return None
    raw, before = dict(raw), len(p.items)
    for key in ("voltage_min", "voltage_max"):
        if key in raw:
            raw.pop(key)
            p.add(f"{path}.{key}", "is not a field: give voltage_limits: [min, max]")
    fixed = {"voltage_min": StackSpec.voltage_min, "voltage_max": StackSpec.voltage_max}
    if "voltage_limits" in raw:
        lim, where = raw.pop("voltage_limits"), f"{path}.voltage_limits"
        v = [number(p, f"{where}[{i}]", x) for i, x in enumerate(lim)] \
            if isinstance(lim, list) and len(lim) == 2 else [None]
        if None in v or not (v[0] < v[1] and v[0] <= 0.0 <= v[1] and max(map(abs, v)) <= 1e4):
            p.add(where, f"must be [min, max] in V, min <= 0 <= max (the stack rests at 0 V), "
                         f"within 10 kV, got {shown(lim)}")
            return None
        fixed = {"voltage_min": v[0], "voltage_max": v[1]}
    spec = read_fields(p, path, raw, StackSpec, fixed, _RULES)
    if spec is None or len(p.items) > before:
        return None
    if not spec.creep_from < spec.creep_to <= spec.creep_from * 1e12:
        p.add(f"{path}.creep_to", f"must be after creep_from ({spec.creep_from:g} s), within "
                                  f"12 decades, got {spec.creep_to:g} s")
        return None
    try:
        spec.hysteresis_model()
    except ValueError as exc:
        p.add(f"{path}.hysteresis", str(exc))
        return None
    return spec


class Stack:
    """One stack's state: the voltage held, the hysteresis' output and the creep's."""

    def __init__(self, spec: StackSpec, ideal: bool = False):
        self.spec = spec
        self.pi = None if ideal else spec.hysteresis_model()
        self.creep = None if ideal or spec.creep == 0.0 else \
            Creep(spec.creep, spec.creep_from, spec.creep_to)
        self.voltage = 0.0
        self.h = 0.0

    def apply(self, volts: float) -> float:
        """Hold ``volts`` (within the limits): the effective voltage from now."""
        self.voltage = volts
        self.h = self.pi(volts) if self.pi is not None else volts
        return self.effective

    @property
    def effective(self) -> float:
        """The voltage a linear stack without creep would need for today's extension [V]."""
        return self.creep.output(self.h) if self.creep is not None else self.h

    def advance(self, dt: float) -> None:
        if self.creep is not None:
            self.creep.advance(self.h, dt)

    def reset(self) -> None:
        self.voltage = self.h = 0.0
        if self.pi is not None:
            self.pi.reset()
        if self.creep is not None:
            self.creep.reset()


def effective_voltages(spec: StackSpec, volts, dt: float, ideal: bool = False):
    """The effective voltage over each step of ``volts`` held for ``dt`` [s] each from rest,
    as a device of this stack makes them (the voltage through the hysteresis at each step's
    start, the creep advanced over the step): a recording's re-simulation."""
    import numpy as np

    s = Stack(spec, ideal)
    out = np.empty(len(volts))
    for k, v in enumerate(volts):
        out[k] = s.apply(float(v))
        s.advance(dt)
    return out
