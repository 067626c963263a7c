"""``flexgripper run``: the device, the controller and the recorder, without ROS."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path


from .. import interrupts
from ..analysis.resim import BetweenSamples, between_engine
from ..errors import InputError
from ..nodes.params import IDEAL_CONTROLLER, IDEAL_SIM, check_controller_mechanism
from ..progress import Progress
from ..standalone import RunLog, Standalone, controller_parameters, sim_parameters
from .paths import output_file, output_folder
from .run_plots import plot_closed_loop, plot_measured
from .run_report import closed_loop_report, print_closed_loop
from .jsonout import print_json

DESCRIPTION = """\
Runs the simulated gripper on an in-process bus in simulated time — the same node logic,
topic names (namespace /gripper) and message layouts as the ROS nodes — with the
controller and the recorder, and writes every topic into a rosbag2 bag (MCAP) that ROS
tools open.

Closed loop (the default): the controller, designed at start-up from the identified
transfer function (config/identified_tf.yaml), positions point C through a setpoint
sequence (--setpoints TIME:VALUE ..., displacements of point C along its controlled axis
[m]). For every setpoint change the report gives rise time, overshoot, 2 % settling time
and steady-state error, on the samples the device publishes and between them (the recorded
commands re-simulated every 10 us), the peak force and the peak stress ratio — beside the
same run with a plain PID tuned on the same transfer function (--no-pid to skip it).

--open-loop: the actuator force steps from 0 to --force-step at --step-time instead.
"""

DEFAULT_SETPOINTS = ((0.01, 20e-6), (0.06, 40e-6), (0.11, 20e-6))
#: most device samples one run simulates (duration x rate): 4 h at 1 kHz, a bag of about
#: 1.3 GB (90 kB per simulated second) and an hour or more of wall time
MAX_SAMPLES = 1.44e7


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="the device with its controller and recorder (no ROS): "
                                   "the main job", description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mechanism", default=None,
                   help="mechanism YAML (default: the sim parameters' 'mechanism', else the "
                        "installed config/gripper.yaml)")
    p.add_argument("--params", default=None, metavar="SIM.yaml",
                   help="simulation node parameters (default: the installed config/sim.yaml)")
    p.add_argument("--controller-params", default=None, metavar="CONTROLLER.yaml",
                   help="controller node parameters (default: config/controller.yaml)")
    p.add_argument("--tf", default=None, metavar="TF.yaml",
                   help="identified transfer function (default: the parameters' tf_file, "
                        "else config/identified_tf.yaml)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate and device publishing rate [Hz] (default: the "
                        "parameter files', 1000)")
    p.add_argument("--setpoints", nargs="+", default=None, metavar="TIME:VALUE",
                   help="setpoint changes, time [s] : displacement [m] (default: "
                        + " ".join(f"{t:g}:{v:g}" for t, v in DEFAULT_SETPOINTS) + ")")
    p.add_argument("--scenario", choices=("steps", "grasp"), default="steps",
                   help="steps: point C through the setpoints (default); grasp: open, place "
                        "an object, close to a grip force, hold 50 ms, pull on it, release "
                        "(a 0.2 mm glass bead at 1 mN and a soft cell at 20 uN)")
    p.add_argument("--object", choices=("bead", "cell"), nargs="+", default=None,
                   help="grasp: which objects (default both; the sim parameters' object: "
                        "instead, when they name another than the default bead)")
    p.add_argument("--grip-force", type=float, default=None, metavar="N",
                   help="grasp: the grip force [N] (default: 1 mN bead, 20 uN cell)")
    p.add_argument("--no-pid", action="store_true", help="skip the PID comparison")
    p.add_argument("--estimator", choices=("none", "kalman"), default=None,
                   help="what the controller's law takes: the measurement as it is (none, "
                        "the parameters' default) or a Kalman filter's estimate of point C "
                        "(kalman: finer at rest on the identified device, slower on one "
                        "unlike the model)")
    p.add_argument("--loop-delay", type=float, default=None, metavar="S",
                   help="the longest delay [s] from a sample to its command acting that the "
                        "designed controller's feedback stays stable for (default: the "
                        "parameters', 0: the in-process loop has none; a mechanism's "
                        "driver: {latency: ...} gives it one)")
    p.add_argument("--ideal", action="store_true",
                   help="the exact device: the sensors read the truth and the driver holds "
                        "each command as it comes (sensors, actuators: ideal), and the "
                        "controller takes the measurement as it is (estimator: none)")
    p.add_argument("--open-loop", action="store_true", help="a force step, no controller")
    p.add_argument("--force-step", type=float, nargs="+", metavar="F", default=None,
                   help="open loop: force after the step [N], one per actuator (default "
                        "0.05); a piezo stack's voltage [V] (default 10)")
    p.add_argument("--step-time", type=float, default=0.005, help="open loop: [s] (default "
                                                                  "0.005)")
    p.add_argument("--duration", type=float, default=None,
                   help="[s] (default: 50 ms after the last setpoint; open loop 0.1)")
    p.add_argument("--record", metavar="BAG_DIR", default=None,
                   help="bag folder to write (default: runs/flexgripper_DATE_TIME; an existing "
                        "one must be empty unless --overwrite)")
    p.add_argument("--no-record", action="store_true", help="write no bag")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="plot of the run (default: BAG_DIR.png beside the bag)")
    p.add_argument("--json", action="store_true", help="the report as one JSON object")
    p.add_argument("--max-samples", type=float, default=MAX_SAMPLES, metavar="N",
                   help=f"refuse runs of more device samples (duration x rate; default "
                        f"{MAX_SAMPLES:.3g}, 4 h at 1 kHz: a bag of about 1.3 GB; the "
                        f"run's memory does not grow with its length)")
    p.set_defaults(run=run)


def check_record(path, overwrite: bool) -> None:
    output_folder("--record", path)
    if path and not overwrite and Path(path).exists() and any(Path(path).iterdir()):
        raise InputError([f"--record {path}: the folder exists and is not empty (a bag is "
                          f"already there?); choose a new folder or add --overwrite"])


def _parse_setpoints(items):
    out = []
    for i, item in enumerate(items):
        t, sep, v = str(item).partition(":")
        try:
            t, v = float(t), float(v)
        except ValueError:
            raise InputError([f"--setpoints[{i}]: {item!r} is not TIME:VALUE (e.g. "
                              f"0.01:20e-6)"]) from None
        if not (math.isfinite(t) and t >= 0 and math.isfinite(v)):
            raise InputError([f"--setpoints[{i}]: need a time >= 0 [s] and a finite "
                              f"displacement [m], got {item!r}"])
        out.append((t, v))
    for i in range(1, len(out)):
        if out[i][0] <= out[i - 1][0]:
            raise InputError([f"--setpoints[{i}]: {out[i][0]:g} s is not after the step before "
                              f"it ({out[i - 1][0]:g} s): times must increase"])
    return out


def _check_numbers(args) -> None:
    """The options' numbers and the plot's path, before any work starts."""
    from ..nodes.params import CONTROLLER_PARAMS

    problems = []
    lo, hi = next((p.low, p.high) for p in CONTROLLER_PARAMS if p.name == "control_rate")
    if args.rate is not None and not (math.isfinite(args.rate) and lo <= args.rate <= hi):
        problems.append(f"--rate: must be a rate in [{lo:g}, {hi:g}] Hz, got {args.rate:g}")
    lo, hi = next((p.low, p.high) for p in CONTROLLER_PARAMS if p.name == "loop_delay")
    if args.loop_delay is not None and not (math.isfinite(args.loop_delay)
                                            and lo <= args.loop_delay <= hi):
        problems.append(f"--loop-delay: must be a delay in [{lo:g}, {hi:g}] s, got "
                        f"{args.loop_delay:g}")
    if not args.max_samples > 0:                       # (inf: no limit; nan is refused)
        problems.append(f"--max-samples: must be a count > 0, got {args.max_samples:g}")
    if args.force_step is not None and not all(math.isfinite(f) for f in args.force_step):
        problems.append(f"--force-step: forces must be finite [N], got "
                        f"{' '.join(f'{f:g}' for f in args.force_step)}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        problems.append(f"--duration: must be a finite time > 0 [s], got {args.duration:g}")
    elif args.duration is not None and args.duration * (args.rate or 1000.0) > \
            args.max_samples:
        problems.append(f"--duration: {args.duration:g} s at {args.rate or 1000.0:g} Hz is "
                        f"{args.duration * (args.rate or 1000.0):.3g} samples; at most "
                        f"--max-samples {args.max_samples:.3g} ({args.max_samples / 3.6e6:g} h "
                        f"at 1 kHz, a bag of about 1.3 GB). Raise --max-samples if the disk "
                        f"and the time are there, or split the experiment")
    if problems:
        raise InputError(problems)
    output_file("--plot", args.plot, (".png",))


def run(args) -> int:
    _check_numbers(args)
    if args.no_record:
        record = None
    elif args.record:
        record = args.record
    else:   # a new folder every run, so that the command can be repeated
        from ..nodes.recorder import default_bag_name
        record = None if args.open_loop else f"runs/{default_bag_name()}"
    check_record(record, args.overwrite)
    overrides = {"publish_rate": args.rate} if args.rate is not None else {}
    if args.ideal:
        overrides.update(IDEAL_SIM)
    params = sim_parameters(args.params, overrides)
    if args.scenario == "grasp":
        from .grasp import run_scenario

        cparams = _controller_params(args, params)
        return run_scenario(args, record, check_record, _at_control_rate(params, cparams),
                            cparams)
    if args.open_loop:
        from .run_open import open_loop

        return open_loop(args, params, record)
    return _closed_loop(args, params, record)


# ------------------------------------------------------------------ closed loop
def _controller_params(args, params) -> dict:
    """The controller's parameters: the file's (--controller-params), then the options'; a
    ``mechanism`` among them that is not the device's (of the sim ``params``) is refused."""
    cov = {"control_rate": args.rate} if args.rate is not None else {}
    if args.tf:
        cov["tf_file"] = args.tf
    if args.estimator:
        cov["estimator"] = args.estimator
    if args.loop_delay is not None:
        cov["loop_delay"] = args.loop_delay
    if args.ideal:
        cov.update(IDEAL_CONTROLLER)
    cparams = controller_parameters(args.controller_params, cov)
    check_controller_mechanism(cparams, args.mechanism or params["mechanism"],
                               str(args.controller_params or "controller parameters"))
    if cparams["design"] == "robust":       # (before the mechanism's FEMs are solved)
        from ..control.delays import check_loop_delay

        check_loop_delay(cparams["loop_delay"], 1.0 / cparams["control_rate"],
                         cparams["settling_time"], "--loop-delay" if args.loop_delay
                         is not None else "loop_delay")
    return cparams


def _at_control_rate(params: dict, cparams: dict) -> dict:
    """The device publishes at least at the control rate (the loop runs per sample)."""
    if params["publish_rate"] < cparams["control_rate"]:
        return dict(params, publish_rate=cparams["control_rate"])
    return params


def mechanism_spec(args, params):
    """The mechanism's description, read from its file for the checks before a run (no
    model assembled, no bag touched); None for a pipe, which is read once: by the run."""
    import os

    from ..mechanism import load_mechanism
    from ..paths import resolve_mechanism

    path = resolve_mechanism(args.mechanism or params["mechanism"] or "gripper")
    return load_mechanism(path) if os.path.isfile(path) else None


def _sensor_count(args, params, cparams) -> tuple[float, str] | None:
    """(one count of the displacement sensor's converter [m], what it is) when the loop
    closes on a modelled sensor with a converter, else None."""
    if params["sensors"] != "modelled" or cparams["feedback"] != "point_c_measured":
        return None
    spec = mechanism_spec(args, params)
    if spec is None:
        return None
    sensors = spec.sensors
    if sensors is None:
        from ..sensing import SensorsSpec
        sensors = SensorsSpec()
    d = sensors.displacement
    if d.adc_bits <= 0:
        return None
    return d.range / 2.0 ** d.adc_bits, f"{d.adc_bits} bits over {d.range:g} m"


def _check_setpoints(args, params, cparams, setpoints) -> None:
    """Refuse, before the run, a setpoint that is no step, a step too small for its figures
    to be more than round-off (MIN_STEP), or one too soon after the last; note a step below
    one count of the sensor the loop closes on (resolved only through the sensor's noise)."""
    from ..analysis.metrics import MIN_STEP

    prev, t_prev = cparams["initial_setpoint"], None
    period = 1.0 / cparams["control_rate"]
    count = _sensor_count(args, params, cparams)
    for i, (t, v) in enumerate(setpoints):
        if v == prev:
            raise InputError([f"--setpoints[{i}]: {v:g} m is the setpoint already in force "
                              f"(each entry is a step: give a new value)"])
        if abs(v - prev) < MIN_STEP:
            raise InputError([f"--setpoints[{i}]: a step of {v - prev:.3g} m (from "
                              f"{prev:.12g} to {v:.12g} m) is too small to measure: below "
                              f"{MIN_STEP:g} m its figures are round-off"])
        if count is not None and abs(v - prev) < count[0]:
            print(f"note: --setpoints[{i}]: a step of {v - prev:.3g} m is below one count of "
                  f"the displacement sensor the loop closes on ({count[0]:.3g} m, "
                  f"{count[1]}): the loop resolves it only through the sensor's noise",
                  file=sys.stderr)
        if t_prev is not None and t - t_prev < 3 * period * (1 - 1e-9):   # (step metrics)
            raise InputError([f"--setpoints[{i}]: {t:g} s is less than 3 control periods "
                              f"({3 * period:g} s) after the step before it"])
        prev, t_prev = v, t


def _closed_loop(args, params, record) -> int:
    cparams = _controller_params(args, params)
    params = _at_control_rate(params, cparams)
    setpoints = _parse_setpoints(args.setpoints) if args.setpoints else list(DEFAULT_SETPOINTS)
    _check_setpoints(args, params, cparams, setpoints)
    period = 1.0 / cparams["control_rate"]
    duration = args.duration if args.duration is not None else setpoints[-1][0] + 0.05
    if not (math.isfinite(duration) and
            duration - setpoints[-1][0] >= 3 * period * (1 - 1e-9)):
        raise InputError([f"--duration: must reach 3 control periods past the last setpoint "
                          f"change ({setpoints[-1][0]:g} s), got {duration}"])
    runs, fines = {}, {}
    designs = [("designed", cparams)]
    if not args.no_pid:
        # the plain baseline: on the measurement as it is
        designs.append(("pid", dict(cparams, design="pid", estimator="none")))
    windows = _windows(setpoints, duration)
    interrupted = None
    for label, cp in designs:
        s = Standalone(args.mechanism, params, record=record if label == "designed" else None,
                       overwrite=args.overwrite, controller=cp,
                       extra_metadata={"experiment": {"kind": "closed_loop_setpoints",
                                                      "setpoints": setpoints}},
                       log=RunLog(keep=windows, segments=[t for t, _ in setpoints]))
        for t, v in setpoints:
            s.setpoint_at(t, v)
        _resimulate(s, windows, duration)
        try:
            with Progress(f"simulating ({label})", duration) as bar:
                s.run(duration, progress=bar)
        except KeyboardInterrupt:          # Ctrl-C or SIGTERM: keep what ran, report it
            interrupted, cut = s.bus.now_ns * 1e-9, label
        finally:
            s.close()                      # the bag is finished either way
        if interrupted is not None and label != "designed":
            break
        between = s.between                # (the second process's, if the run had one)
        s.wall_time -= between.wall_time   # the pipeline's speed, not the analysis'
        rest = (interrupted or duration) - between.done
        with interrupts.deferred(), \
                Progress(f"re-simulating between the samples ({label})", rest) as bar:
            fines[label] = between.finish(end=interrupted, progress=bar)   # a signal here
        runs[label] = s                    # waits for the next run's first check, or the end
        if interrupted is not None:
            break
    if interrupted is not None:
        duration = interrupted if cut == "designed" else duration
        setpoints = [(t, v) for t, v in setpoints if t < duration - 0.002]
        if duration < 0.002:               # nothing to report yet
            print(f"flexgripper run: interrupted at simulated t = {interrupted:.4g} s, "
                  f"before anything to report", file=sys.stderr)
            return 130
    with interrupts.deferred():            # the report and plot of what ran, whole
        _report_closed_loop(args, runs, fines, setpoints, duration, params, cparams, record,
                            interrupted)
    try:
        interrupts.check()
    except KeyboardInterrupt:              # a signal after the runs: all is written
        print("flexgripper run: interrupted after the runs; the report and the files are "
              "complete", file=sys.stderr)
        return 130
    return 130 if interrupted is not None else 0


def _report_closed_loop(args, runs, fines, setpoints, duration, params, cparams, record,
                        interrupted) -> None:
    """The closed loop's report (text or JSON) and plot."""
    report = closed_loop_report(runs, fines, setpoints, duration, params, cparams)
    plot = args.plot or (f"{record}.png" if record else None)
    if plot and setpoints:
        plot_closed_loop(plot, runs, report, fines)
        report["plot"] = plot
        if runs["designed"].params["sensors"] == "modelled" and \
                len(runs["designed"].log.tm):
            sensor_plot = str(Path(plot).with_suffix("")) + "_sensor.png"
            plot_measured(sensor_plot, runs["designed"], report)
            report["sensor_plot"] = sensor_plot
    if interrupted is not None:
        report["interrupted_at"] = interrupted
        print(f"flexgripper run: interrupted at simulated t = {interrupted:.4g} s; the report "
              f"covers what ran" + (f", the bag {record} is complete up to there"
                                    if record else ""), file=sys.stderr)
    if args.json:
        print_json(report)
    else:
        print_closed_loop(report)


#: the motion between the samples is re-simulated at this step [s], and kept for at most
#: this long after each setpoint change [s] (the metrics' window; memory stays bounded)
FINE_DT, FINE_WINDOW = 1e-5, 10.0


def _windows(setpoints, duration):
    """Per setpoint change, the stretch its metrics are taken over [s]."""
    ends = [t for t, _ in setpoints[1:]] + [duration]
    return [(t, min(e - 1e-9, t + FINE_WINDOW)) for (t, _), e in zip(setpoints, ends)]


def _resimulate(s, windows, duration) -> None:
    """The motion between the samples, re-simulated while the run goes, from the commands
    as the device received them (see BetweenSamples): ``s.between``."""
    s.resimulate(BetweenSamples(between_engine(s.model, FINE_DT), duration, windows, FINE_DT,
                                max_window=FINE_WINDOW))
