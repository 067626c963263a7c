"""``flexgripper run --open-loop``: a force step, no controller, recorded and reported."""

from __future__ import annotations

import math
import sys

import numpy as np

from ..analysis.metrics import step_metrics
from ..errors import InputError
from ..mechanism import unit_gains
from ..progress import Progress
from ..standalone import RunLog, Standalone
from .run import FINE_WINDOW as WINDOW    # point C kept after the step for the metrics [s]
from .run import mechanism_spec
from .run_plots import plot_open_loop
from .run_report import print_logs, real_time_factor
from .jsonout import print_json

__all__ = ["open_loop"]


def open_loop(args, params, record) -> int:
    """A force step at --step-time and no controller: simulated, recorded and reported."""
    duration = 0.1 if args.duration is None else args.duration
    if not (math.isfinite(args.step_time) and 0 <= args.step_time < duration):
        raise InputError([f"--step-time: must be in [0, duration = {duration:g}) s, got "
                          f"{args.step_time}"])
    _check_force_count(args, params)                # before a bag is begun (or replaced)
    _check_samples(args, params, duration)
    s = _open_loop_standalone(args, params, record, duration)
    f = _step_forces(args, s)
    log = _simulate_step(s, f, args.step_time, duration, record)
    if log is None:
        return 130
    report = _open_loop_report(s, log, f, args.step_time, duration)
    name, axis = s.model.spec.controlled_output
    if args.plot:
        plot_open_loop(args.plot, log, report["static_target"], args.step_time,
                       s.model.spec.name, name)
        report["plot"] = args.plot
    if args.json:
        print_json(report)
    else:
        _print_open_loop(report, args.step_time, s.wall_time, name, "m" if axis < 2 else "rad")
    return 0


def _open_loop_standalone(args, params, record, duration) -> Standalone:
    """The device and the recorder without a controller, keeping point C for the metrics'
    window: WINDOW after the step (an open-loop step settles in ms)."""
    keep = [(0.0, min(duration, args.step_time + WINDOW))]
    return Standalone(args.mechanism, params, record=record, overwrite=args.overwrite,
                      extra_metadata={"experiment": {"kind": "open_loop_step",
                                                     "force": args.force_step,
                                                     "step_time": args.step_time}},
                      log=RunLog(keep=keep))


def _check_force_count(args, params) -> None:
    """Refuse --force-step values of another count than the mechanism's actuators, from
    its file alone (no model assembled, no bag touched)."""
    if args.force_step is None:
        return
    spec = mechanism_spec(args, params)
    if spec is not None and len(args.force_step) != len(spec.actuators):
        raise InputError([f"--force-step: the mechanism has {len(spec.actuators)} "
                          f"actuator(s), got {len(args.force_step)} value(s)"])


def _samples_in(rate: float, start: float, end: float) -> int:
    """Device samples (at k / rate [s]) strictly between start and end (one at either end
    may fall on its side of it by round-off)."""
    first = math.floor(start * rate + 1e-6) + 1
    last = math.ceil(end * rate - 1e-6) - 1
    return max(0, last - first + 1)


def _check_samples(args, params, duration) -> None:
    """Refuse, before the run, a device too slow to give the step's metrics the 3 samples
    they need between the step and the end of its window (the run, at most WINDOW)."""
    rate, step = params["publish_rate"], args.step_time
    end = min(duration, step + WINDOW)
    n = _samples_in(rate, step, end)
    if n >= 3:
        return
    need = (math.floor(step * rate + 1e-6) + 3.5) / rate   # half a period past the third
    fix = (f"lengthen --duration to at least {need:g} s, or " if need <= step + WINDOW
           else "")
    raise InputError([f"publish_rate: {rate:g} Hz gives {n} point-C sample(s) from the step "
                      f"at {step:g} s (--step-time) to the end of its window at {end:g} s; "
                      f"the step's metrics need at least 3: {fix}raise publish_rate (--rate "
                      f"HZ) to at least {_rate_for(step, end):d} Hz"])


def _rate_for(start: float, end: float) -> int:
    """A whole rate [Hz] from which on every rate gives at least 3 samples strictly between
    start and end: 4 periods fit in the window (3 only may give 2, by where they fall)."""
    rate = math.ceil(4.0 / (end - start))
    while _samples_in(rate, start, end) < 3:         # (round-off at the window's ends)
        rate += 1
    return rate


def _step_forces(args, s) -> np.ndarray:
    """The forces after the step [N], one per actuator (default 0.05 N; a piezo stack's
    voltages [V], default 10 V); the run is closed when their number does not match the
    mechanism's."""
    default = [10.0 if u == "V" else 0.05 for u in s.model.units]
    f = np.asarray(args.force_step if args.force_step is not None else default, dtype=float)
    n = len(s.model.actuator_names)
    if f.size != n:
        s.close()
        raise InputError([f"--force-step: the mechanism has {n} actuator(s), got {f.size} "
                          f"value(s)"])
    return f


def _simulate_step(s, f, step_time, duration, record) -> RunLog | None:
    """Run the step from zero force to ``f`` at ``step_time``; the run's log, or None when
    interrupted (Ctrl-C or SIGTERM: the bag is finished up to there, and it says so)."""
    s.command_at(0.0, np.zeros_like(f))
    s.command_at(step_time, f)
    try:
        with Progress("simulating", duration) as bar:
            return s.run(duration, progress=bar)
    except KeyboardInterrupt:
        print(f"flexgripper run: interrupted at simulated t = {s.bus.now_ns * 1e-9:.4g} s"
              + (f"; the bag {record} is complete up to there" if record else ""),
              file=sys.stderr)
        return None
    finally:
        s.close()


def _open_loop_report(s, log, f, step_time, duration) -> dict:
    """The step's report: the forces requested and applied (within the actuator limits),
    point C's static target, its step metrics, the peak stress and the run's figures."""
    model = s.model
    a = log.arrays()
    name, axis = model.spec.controlled_output
    limits = model.force_limits
    applied = np.clip(f, limits[:, 0], limits[:, 1])
    target = float(unit_gains(model)[name][axis] @ applied)
    m = step_metrics(a["t"], a["y"], step_time, target, start=0.0)
    return {
        "mode": "open_loop", "mechanism": model.spec.name, "duration": duration,
        "force_step": f.tolist(), "applied": applied.tolist(), "unit": s.model.units[0],
        "static_target": target, "metrics": m.as_dict(),
        "peak_stress_ratio": s.device.sim.peak_stress_ratio, "yielded": s.device.sim.yielded,
        "real_time_factor": real_time_factor(duration, s.wall_time),
        "messages": dict(s.bus.published),
        "bag": str(s.bag_path) if s.bag_path else None,
        "logs": [list(x) for x in log.logs],
    }


def _print_open_loop(r, step_time, wall_time, point, unit) -> None:
    """The open-loop report as text; point C's figures in ``unit``."""
    m = r["metrics"]
    u = r.get("unit", "N")
    print(f"{r['mechanism']}: open-loop {'voltage' if u == 'V' else 'force'} step to "
          f"{r['applied']} {u} at "
          f"{step_time:g} s, {r['duration']:g} s simulated in {wall_time:.3f} s "
          f"({r['real_time_factor']:.1f} x real time)")
    if r["applied"] != r["force_step"]:
        print(f"  requested {r['force_step']} {u}: saturated to the actuator limits")
    print(f"  point {point}: static target {r['static_target']:.4e} {unit}, final "
          f"{m['final']:.4e} {unit}, peak {m['peak']:.4e} {unit}")
    print(f"  rise time {_fmt_s(m['rise_time'])}, overshoot {m['overshoot']:.1f} %, 2 % "
          f"settling {_fmt_s(m['settling_time'])}, steady-state error "
          f"{m['steady_state_error']:.2f} %")
    print(f"  peak stress ratio {r['peak_stress_ratio']:.3f}"
          + ("  ** past yield: outside the linear model **" if r["yielded"] else ""))
    print_logs(r["logs"])
    if r["bag"]:
        print(f"  recorded {sum(r['messages'].values())} messages to {r['bag']}")
    if r.get("plot"):
        print(f"  wrote {r['plot']}")


def _fmt_s(v):
    return "not within the run" if v is None else f"{v * 1e3:.3f} ms"
