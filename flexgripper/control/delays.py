"""Transport delays in the controller design (``loop_delay``): the delays a design is tuned
over, the bound on them, and the longest delay a designed feedback stays stable with. The
delayed plant's sampling is :func:`.plants.discretize`'s."""

from __future__ import annotations

import math

from ..errors import InputError
from .plants import UncertaintySet, _Family, discretize, scaled_plant

__all__ = ["DELAY_SCAN", "TOLERANCE_PERIODS", "MAX_DELAY_PERIODS", "delay_grid",
           "check_loop_delay", "tolerated_delay"]

#: the delays [control periods] a design's tolerance is scanned over, then every half period
#: up to TOLERANCE_PERIODS (or the settling time); a loop_delay is at most MAX_DELAY_PERIODS
#: (each period of delay is one more pole of every plant the feedback is tuned on)
DELAY_SCAN = (0.05, 0.1, 0.25, 0.5)
TOLERANCE_PERIODS, MAX_DELAY_PERIODS = 20, 10


def tolerated_delay(plant, Ts, unc: UncertaintySet, theta, limit: float) -> float:
    """The longest delay [s] from a sample to its command, on DELAY_SCAN and every half
    period after up to ``limit``, to which every plant of the set (stiffness, damping) stays
    stable with the feedback ``theta``, all shorter ones too (0: not even the first)."""
    scaled = [scaled_plant(plant, f, g, z) for f, g, z in unc.scales()]
    steps = sorted(set(DELAY_SCAN) | {0.5 * k for k in range(1, int(2 * limit / Ts) + 1)})
    tolerated = 0.0
    for k in steps:
        tau = k * Ts
        if tau > limit + 1e-12 * Ts or \
                _Family([discretize(p, Ts, tau) for p in scaled]).radii(theta).max() >= 1.0:
            break
        tolerated = tau
    return tolerated


def check_loop_delay(loop_delay, Ts: float, settling_time: float,
                     name: str = "loop_delay") -> None:
    """Refuse, as ``name``, a loop_delay [s] outside [0, MAX_DELAY_PERIODS control periods]
    or beyond the settling time."""
    most = min(settling_time, MAX_DELAY_PERIODS * Ts)
    if not (isinstance(loop_delay, (int, float)) and math.isfinite(loop_delay)
            and 0.0 <= loop_delay <= most * (1 + 1e-12)):
        raise InputError([f"{name}: must be a delay [s] from 0 to {MAX_DELAY_PERIODS} "
                          f"control periods and the settling time ({most:g} s here), got "
                          f"{loop_delay!r}"])


def delay_grid(loop_delay: float, Ts: float, per_period: int = 2) -> tuple:
    """Delays (0, loop_delay] [s] ``per_period`` to a control period, and loop_delay
    itself: the transport delays a design tolerating up to ``loop_delay`` is tuned over."""
    if not loop_delay > 0.0:
        return ()
    step = Ts / per_period
    n = int(math.floor(loop_delay / step + 1e-9))
    grid = [step * k for k in range(1, n + 1)]
    if not grid or loop_delay - grid[-1] > 1e-9 * Ts:
        grid.append(float(loop_delay))
    return tuple(grid)
