"""``flexgripper stack``: a piezo stack's hysteresis loop and creep, as the device shows them."""

from __future__ import annotations

import argparse
import math

import numpy as np

from ..errors import InputError
from ..mechanism import unit_gains
from ..progress import Progress
from .jsonout import print_json

DESCRIPTION = """\
Drives the simulated device of a mechanism with piezo stacks (actuators[].stack) in volts,
open loop, on the in-process bus, and reads point C along its controlled axis:

1. the loop: a slow triangle over the stack's voltage range (--cycles, each --period long,
   quasi-static against the mechanism's modes), from rest; point C against the voltage,
   beside the stack's Prandtl-Ishlinskii major loop through the static gain;
2. the creep: a step to --step-voltage held for --hold seconds; point C against log time,
   beside the datasheet's law L(t0) (1 + gamma log10(t / t0)); the default step is half the
   maximum voltage.

It prints the loop's width at mid-range and the stroke at C, the creep per decade, and
with --plot draws both. Sensors are ideal (the truth); the DAC and the stack's models are
the mechanism file's (--ideal: a linear stack).
"""


def add_parser(sub) -> None:
    p = sub.add_parser("stack", help="a piezo stack's hysteresis loop and creep at point C",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mechanism", nargs="?", default="gripper_piezo",
                   help="mechanism YAML with piezo stacks (default: the installed "
                        "config/gripper_piezo.yaml, short name gripper_piezo)")
    p.add_argument("--cycles", type=int, default=2, help="triangle cycles (default 2)")
    p.add_argument("--period", type=float, default=2.0,
                   help="one cycle [s] (default 2 s)")
    p.add_argument("--step-voltage", type=float, default=None, metavar="V",
                   help="the creep step [V] (default: half the maximum voltage)")
    p.add_argument("--hold", type=float, default=30.0, metavar="S",
                   help="how long the step is held [s] (default 30)")
    p.add_argument("--ideal", action="store_true", help="a linear stack (actuators: ideal)")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="draw the loop and creep")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_stack)


def run_stack(args) -> int:
    from ..paths import resolve_mechanism
    from ..standalone import Standalone, sim_parameters

    from .paths import output_file

    _check(args)
    output_file("--plot", args.plot, (".png", ".pdf", ".svg"))
    # one sample a millisecond (what _drive's dt is), nothing but the stack moving C
    params = sim_parameters(overrides={"marker_rate": 0.0, "sensors": "ideal",
                                       "actuators": "ideal" if args.ideal else "modelled",
                                       "publish_rate": 1e3, "floor": "none",
                                       "temperature_step": 0.0})
    s = Standalone(resolve_mechanism(args.mechanism), params=params)
    if not s.model.stacks:
        raise InputError([f"{args.mechanism}: no piezo stack (actuators[].stack) to drive"])
    if len(s.model.actuator_names) != 1:
        raise InputError([f"{args.mechanism}: flexgripper stack drives a mechanism of one "
                          f"piezo stack; this one has {len(s.model.actuator_names)}"])
    stack = s.model.spec.actuators[0].stack
    lo, hi = stack.voltage_min, stack.voltage_max
    step = 0.5 * hi if args.step_voltage is None else args.step_voltage
    if not (lo <= step <= hi and abs(step) >= 0.01 * (hi - lo)):
        raise InputError([f"--step-voltage: must be within the stack's voltage limits "
                          f"[{lo:g}, {hi:g}] V and at least 1 % of the range from 0 V (the "
                          f"creep is a fraction of the step), got {step:g}"])
    name, axis = s.model.spec.controlled_output
    gain = float(unit_gains(s.model)[name][axis, 0])
    loop = _loop(s, lo, hi, args.cycles, args.period)
    creep = _creep(resolve_mechanism(args.mechanism), params, step, args.hold)
    report = _report(stack, gain, loop, creep, step)
    if args.plot:
        _plot(args.plot, s.model.spec.name, stack, gain, loop, creep, step,
              report["creep_at_t0"])
        report["plot"] = args.plot
    if args.json:
        print_json(report)
    else:
        print(_text(report, s.model.spec.name))
    return 0


def _check(args) -> None:
    bad = []
    if not 1 <= args.cycles <= 100:
        bad.append(f"--cycles: must be 1 to 100, got {args.cycles}")
    if not (math.isfinite(args.period) and 0.05 <= args.period <= 600):
        bad.append(f"--period: must be in [0.05, 600] s, got {args.period}")
    if not (math.isfinite(args.hold) and 0.2 <= args.hold <= 3600):
        bad.append(f"--hold: must be in [0.2, 3600] s, got {args.hold}")
    if bad:
        raise InputError(bad)


def _drive(s, volts, dt: float, label: str) -> np.ndarray:
    """Point C along the controlled axis from rest, one sample per voltage held dt."""
    for k, v in enumerate(volts):
        s.command_at(k * dt, [float(v)])
    with Progress(label, len(volts) * dt) as bar:
        log = s.run(len(volts) * dt, progress=bar)
    return np.frombuffer(log.y, dtype=float)[1:len(volts) + 1].copy()


def _loop(s, lo, hi, cycles: int, period: float):
    n = int(round(period * 1000 / 2))
    up, down = np.linspace(lo, hi, n), np.linspace(hi, lo, n)
    volts = np.concatenate([[lo] if lo < 0 else []] +
                           [np.concatenate([up, down])] * cycles)
    return volts, _drive(s, volts, 1e-3, "the loop"), 2 * n


def _creep(path, params, step: float, hold: float):
    from ..standalone import Standalone

    s = Standalone(path, params=params)
    dt = 1e-3
    n = int(round(hold / dt))
    c = _drive(s, [step] * n, dt, "the creep")
    return (1 + np.arange(c.size)) * dt, c


def _report(stack, gain, loop, creep, step) -> dict:
    volts, c, cycle = loop
    half = np.arange(volts.size) >= volts.size - cycle       # the last cycle
    last = c[half]
    mid = 0.5 * (stack.voltage_min + stack.voltage_max)
    slope = np.diff(volts, prepend=volts[0])
    up, dn = half & (slope > 0), half & (slope < 0)        # the last cycle's branches
    width = float(np.interp(mid, volts[dn][::-1], c[dn][::-1]) -
                  np.interp(mid, volts[up], c[up])) if up.any() and dn.any() else math.nan
    t, y = creep
    t0 = stack.creep_from
    ref = np.interp(t0, t, y)
    decades = math.log10(t[-1] / t0) if t[-1] > t0 else float("nan")
    stroke = float(np.max(last) - np.min(last))
    per = (y[-1] / ref - 1) / decades if decades > 0 and ref != 0 else math.nan
    return {"stroke_at_c": stroke,
            "loop_width_at_mid": float(width),
            "loop_width_of_stroke": _finite(width / stroke if stroke > 0 else math.nan),
            "linear_stroke_at_c": gain * (stack.voltage_max - stack.voltage_min),
            "creep_step_voltage": step, "creep_at_t0": float(ref),
            "creep_at_end": float(y[-1]), "creep_decades": decades,
            "creep_per_decade": _finite(per),
            "datasheet": {"hysteresis": stack.hysteresis, "creep": stack.creep}}


def _finite(x) -> float | None:
    """A figure, or None (null in JSON) where the measurement cannot give one."""
    return float(x) if math.isfinite(x) else None


def _text(r, name) -> str:
    per = r["creep_per_decade"]
    return "\n".join([
        f"{name}: the stack's loop and creep at point C",
        f"  loop over the voltage range: stroke {r['stroke_at_c'] * 1e6:.3f} um at C (linear "
        f"gain: {r['linear_stroke_at_c'] * 1e6:.3f} um), width at mid-range "
        f"{r['loop_width_at_mid'] * 1e6:.3f} um = "
        + (f"{r['loop_width_of_stroke']:.1%}" if r['loop_width_of_stroke'] is not None
           else "--") + f" of the stroke (datasheet {r['datasheet']['hysteresis']:.0%})",
        f"  creep after a step to {r['creep_step_voltage']:g} V: "
        f"{r['creep_at_t0'] * 1e6:.4f} um at t0, {r['creep_at_end'] * 1e6:.4f} um after "
        f"{r['creep_decades']:.2f} decades: "
        + (f"{per:.2%} a decade (datasheet {r['datasheet']['creep']:.0%})" if per is not None
           else "too short to tell")])


def _plot(path, title, stack, gain, loop, creep, step, ref: float) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    volts, c, _ = loop
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    a1.plot(volts, c * 1e6, lw=1.0, label="point C (the device)")
    pi = stack.hysteresis_model()
    if pi is not None:
        v = np.linspace(stack.voltage_min, stack.voltage_max, 200)
        for up, ls in ((True, "--"), (False, ":")):
            a1.plot(v, [gain * pi.major_loop(x, stack.voltage_min, stack.voltage_max, up) * 1e6
                        for x in v], "k", ls=ls, lw=0.8,
                    label=f"PI major loop, {'up' if up else 'down'}")
    a1.set_xlabel("voltage [V]")
    a1.set_ylabel("C displacement [um]")
    a1.set_title(f"{title}: hysteresis", fontsize=9)
    a1.legend(fontsize=8)
    a1.grid(True, lw=0.3)
    t, y = creep
    ok = t >= 1e-3
    a2.semilogx(t[ok], y[ok] * 1e6, lw=1.0, label="point C (the device)")
    tt = t[t >= stack.creep_from]
    a2.semilogx(tt, ref * (1 + stack.creep * np.log10(tt / stack.creep_from)) * 1e6, "k--",
                lw=0.8, label=f"{stack.creep:.0%} a decade from {stack.creep_from:g} s")
    a2.set_xlabel("time after the step [s]")
    a2.set_ylabel("C displacement [um]")
    a2.set_title(f"creep after a step to {step:g} V", fontsize=9)
    a2.legend(fontsize=8)
    a2.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)
