"""The sensors of a device (``sensors:`` in the mechanism file), with datasheet defaults.

::

    sensors:
      displacement:                   # at the controlled output point, along its axis
        range: 500e-6                 # [m] span, centred on the rest position
        noise_density: 0.16e-9        # [m/sqrt(Hz)], white, one-sided
        bandwidth: 5000.0             # [Hz], first order
        adc_bits: 16                  # over the range; 0: not quantised
        latency: 0                    # [samples]
        bias: 0.0                     # [m]
        drift: 0.0                    # [m/s]
      strain_gauges:                  # on chosen hinges, at the neck, through a bridge
        - {hinge: pivot_r, bridge: half}

Without a ``sensors:`` section a device has the displacement sensor with the defaults and no
strain gauges. The defaults, and what they are typical of:

- displacement: a capacitive sensor with a 500 um range whose datasheet gives a resolution
  of 0.004 % of its range (RMS) at 15 kHz bandwidth: 20 nm over the noise bandwidth
  pi/2 x 15 kHz, 0.16 nm/sqrt(Hz); run at its 5 kHz bandwidth setting, read by a 16-bit ADC
  (7.6 nm a count);
- strain gauges: foil gauges of gauge factor 2.0 in a half bridge across the hinge's neck
  (one gauge on each face: bending only), excited with 2.5 V, an instrumentation amplifier
  of 10 nV/sqrt(Hz) input noise (the bridge's 350 ohm add 2.4 nV/sqrt(Hz)), 1 kHz bandwidth
  and a 24-bit ADC over +-5e-3 strain (about the aluminium's yield strain).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from ..errors import Problems
from ..validate import shown

__all__ = ["DisplacementSpec", "GaugeSpec", "SensorsSpec", "parse_sensors", "read_fields",
           "BRIDGE_ARMS", "BITS_RULE"]

#: active arms of each bridge: V_out / V_exc = gauge_factor * strain * arms / 4
BRIDGE_ARMS = {"quarter": 1, "half": 2, "full": 4}
_BOLTZMANN_350_OHM = math.sqrt(4 * 1.380649e-23 * 295.0 * 350.0)   # [V/sqrt(Hz)]


@dataclass(frozen=True)
class DisplacementSpec:
    """A displacement sensor at the controlled point, along the controlled axis [SI]."""

    range: float = 500e-6
    noise_density: float = 0.16e-9
    bandwidth: float = 5000.0
    adc_bits: int = 16
    latency: int = 0
    bias: float = 0.0
    drift: float = 0.0


@dataclass(frozen=True)
class GaugeSpec:
    """Strain gauges at one hinge's neck through a Wheatstone bridge [SI]."""

    hinge: str
    bridge: str = "half"
    gauge_factor: float = 2.0
    excitation: float = 2.5                 # [V]
    amplifier_noise: float = 10e-9          # [V/sqrt(Hz)], input-referred
    range: float = 10e-3                    # strain span [-], centred on 0
    bandwidth: float = 1000.0               # [Hz]
    adc_bits: int = 24
    latency: int = 0
    bias: float = 0.0                       # [-]
    drift: float = 0.0                      # [1/s]

    @property
    def arms(self) -> int:
        return BRIDGE_ARMS[self.bridge]

    @property
    def volts_per_strain(self) -> float:
        """The bridge's output per unit strain [V]."""
        return self.gauge_factor * self.excitation * self.arms / 4.0

    @property
    def noise_density(self) -> float:
        """The amplifier's and the bridge resistors' noise, in strain [1/sqrt(Hz)]."""
        return math.hypot(self.amplifier_noise, _BOLTZMANN_350_OHM) / self.volts_per_strain


@dataclass(frozen=True)
class SensorsSpec:
    displacement: DisplacementSpec = field(default_factory=DisplacementSpec)
    strain_gauges: tuple = ()

    def to_dict(self) -> dict:
        """Plain values, as a recording stores them."""
        return {"displacement": asdict(self.displacement),
                "strain_gauges": [asdict(g) for g in self.strain_gauges]}


#: a converter's bits: (type, test, what it must be)
BITS_RULE = (int, lambda v: 0 <= v <= 32, "a whole number of bits in [0, 32] (0: none)")

_RULES = {   # field -> (type, test, what it must be)
    "range": (float, lambda v: 0 < v < math.inf, "a finite span > 0"),
    "noise_density": (float, lambda v: 0 <= v < math.inf, "a finite density >= 0"),
    "amplifier_noise": (float, lambda v: 0 <= v < math.inf, "a finite density >= 0 "
                                                             "[V/sqrt(Hz)]"),
    "bandwidth": (float, lambda v: 0 < v < math.inf, "a finite frequency > 0 [Hz]"),
    "adc_bits": BITS_RULE,
    "latency": (int, lambda v: 0 <= v <= 1000, "a whole number of samples in [0, 1000]"),
    "bias": (float, math.isfinite, "finite"),
    "drift": (float, math.isfinite, "finite"),
    "gauge_factor": (float, lambda v: v > 0 and math.isfinite(v), "> 0"),
    "excitation": (float, lambda v: v > 0 and math.isfinite(v), "a voltage > 0 [V]"),
}


def read_fields(p: Problems, path: str, raw, cls, fixed: dict, rules: dict | None = None):
    """An instance of the dataclass ``cls`` from the mapping ``raw`` (its defaults for what
    is missing; ``fixed`` values given), each field checked by ``rules`` (field -> (type,
    test, what it must be); default the sensors'), each problem named by its path."""
    rules = _RULES if rules is None else rules
    if not isinstance(raw, dict):
        p.add(path, f"must be a mapping of fields, got {shown(raw)}")
        return None
    names = [f for f in cls.__dataclass_fields__ if f not in fixed]
    values = dict(fixed)
    for key, v in raw.items():
        if key not in names:
            if key not in fixed:
                p.add(f"{path}.{key}", f"is not a field (fields: {', '.join(names)})")
            continue
        if key == "bridge":
            if not isinstance(v, str) or v not in BRIDGE_ARMS:
                p.add(f"{path}.bridge", f"must be one of {', '.join(BRIDGE_ARMS)}, got {shown(v)}")
            else:
                values[key] = v
            continue
        if v is None and cls.__dataclass_fields__[key].default is None:
            continue                # null: the field's default, none (a driver's bandwidth)
        kind, ok, what = rules[key]
        if kind is float and not isinstance(v, bool):
            try:                    # (YAML 1.1 reads 500e-6 as a string, as number() does)
                v = float(v)
            except (TypeError, ValueError, OverflowError):
                pass
        if not isinstance(v, kind) or isinstance(v, bool) or \
                (kind is float and math.isnan(v)) or not ok(v):
            p.add(f"{path}.{key}", f"must be {what}, got {shown(v)}")
            continue
        values[key] = v
    return cls(**values)


def parse_sensors(p: Problems, raw, hinges) -> SensorsSpec:
    """The ``sensors:`` section (None: the defaults); ``hinges``: the mechanism's names."""
    if raw is None:
        return SensorsSpec()
    if not isinstance(raw, dict):
        p.add("sensors", f"must be a mapping (displacement, strain_gauges), got {shown(raw)}")
        return SensorsSpec()
    for key in raw:
        if key not in ("displacement", "strain_gauges"):
            p.add(f"sensors.{key}", "is not a field (fields: displacement, strain_gauges)")
    disp = raw.get("displacement")
    disp = DisplacementSpec() if disp is None else \
        read_fields(p, "sensors.displacement", disp, DisplacementSpec, {})
    items = raw.get("strain_gauges") or []
    if not isinstance(items, list):
        p.add("sensors.strain_gauges", f"must be a list of gauges, got {shown(items)}")
        items = []
    gauges, seen = [], set()
    for i, g in enumerate(items):
        path = f"sensors.strain_gauges[{i}]"
        h = g.get("hinge") if isinstance(g, dict) else None
        if isinstance(g, dict) and h not in hinges:
            p.add(f"{path}.hinge", f"no hinge named {shown(h)} (hinges: {', '.join(hinges)})")
            continue
        if h in seen:
            p.add(f"{path}.hinge", f"{shown(h)} has gauges already")
            continue
        spec = read_fields(p, path, g, GaugeSpec, {"hinge": h})
        if spec is not None:
            seen.add(h)
            gauges.append(spec)
    return SensorsSpec(disp or DisplacementSpec(), tuple(gauges))
