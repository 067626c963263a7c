"""The force driver between the controller's command and the actuator (``driver:`` in the
mechanism file)::

    driver: {dac_bits: 16, latency: 0.0, bandwidth: 5000.0}

- **DAC**: each actuator's force, once within its limits, is rounded to one of the
  2^dac_bits levels that span them (16 bits over the gripper's [0, 0.5] N: 7.6 uN a count,
  5.5 nm of point C at rest): the resolution a digital loop commands with. 0: none.
- **Latency** [s]: a command acts this long after it arrives (a computation or transport
  delay the loop does not see). The device steps to that instant and changes the force
  there, so every step stays exact; a command that arrives while the one before it waits
  follows it in order.
- **Bandwidth** [Hz, default none]: the force follows each command along a first order of
  this bandwidth (a power amplifier's), exactly (:mod:`flexgripper.dynamics.lag`: its
  response adds to the held force's, free of contact; while an object is placed the force
  acts at once). For a piezo stack it acts on the effective voltage: the hysteresis sees
  the voltage held.

The defaults are a 16-bit analog output (a typical DAQ card's) that updates with no delay
and no lag. The sim parameter ``actuators: ideal`` holds each command as it comes, to the
bit.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

from .errors import Problems

__all__ = ["DriverSpec", "Driver", "parse_driver"]


@dataclass(frozen=True)
class DriverSpec:
    dac_bits: int = 16
    latency: float = 0.0
    bandwidth: float | None = None       # [Hz], first order; None: the force at once

    @property
    def tau(self) -> float | None:
        """The first-order time constant [s] (None: no lag)."""
        return None if self.bandwidth is None else 1.0 / (2.0 * math.pi * self.bandwidth)

    def to_dict(self) -> dict:
        return asdict(self)


def parse_driver(p: Problems, raw) -> DriverSpec:
    """The ``driver:`` section (None: the defaults), each problem named by its field."""
    from .sensing.spec import BITS_RULE, read_fields

    if raw is None:
        return DriverSpec()
    rules = {"dac_bits": BITS_RULE,
             "latency": (float, lambda v: 0.0 <= v <= 1.0, "a delay in [0, 1] s"),
             "bandwidth": (float, lambda v: 0.1 <= v <= 1e9, "a bandwidth in [0.1, 1e9] Hz")}
    return read_fields(p, "driver", raw, DriverSpec, {}, rules) or DriverSpec()


class Driver:
    """The driver of one device: :meth:`level` rounds checked forces to the DAC's levels,
    :meth:`send` queues them for their instant, :meth:`due` gives those due before a time."""

    def __init__(self, limits, spec: DriverSpec):
        self.spec = spec
        self.latency = float(spec.latency)
        bits = spec.dac_bits
        self._levels = [(float(lo), (float(hi) - float(lo)) / (2 ** bits - 1))
                        if bits > 0 and hi > lo else (float(lo), 0.0) for lo, hi in limits]
        self.pending = deque()            # (instant [s], forces, saturated)

    @property
    def counts(self) -> list:
        """The force of one DAC count per actuator [N]."""
        return [q for _, q in self._levels]

    def level(self, applied) -> list:
        """Forces within the limits [N], rounded to the DAC's levels."""
        return [lo + round((f - lo) / q) * q if q else float(f)
                for f, (lo, q) in zip(applied, self._levels)]

    def send(self, t: float, forces: list, saturated) -> None:
        self.pending.append((t + self.latency, forces, saturated))

    def due(self, end: float):
        """The queued changes due before ``end`` [s], oldest first (removed from the queue)."""
        while self.pending and self.pending[0][0] < end:
            yield self.pending.popleft()

    def reset(self) -> None:
        self.pending.clear()
