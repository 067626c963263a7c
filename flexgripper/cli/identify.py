"""``flexgripper identify MECHANISM.yaml|RUN.mcap|BAG_DIR``: a transfer function from an
experiment on the simulated device, or from a recording."""

from __future__ import annotations

import argparse
import math
import shlex
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..validate import time_step
from .paths import output_file
from .jsonout import print_json

DESCRIPTION = """\
Identify the transfer function from actuator force [N] to point C's displacement along the
controlled axis [m], continuous time, with --order poles.

From a mechanism (a YAML file, or 'gripper' / 'fourbar'): a --experiment (step, chirp or
PRBS) is run on the simulated device from rest, the force held between samples of --dt
and point C sampled, with offset and amplitude chosen inside the actuator's limits and
within half the yield (peak force and the simulated peak stress); --noise adds seeded
white sensor noise [m] to point C. The model is validated on a second, independent PRBS
experiment (another register state and noise draw) and compared with the mechanism's own
modes and static gain.

From a recording (an .mcap file or a rosbag2 folder, ours or `ros2 bag record -s mcap`'s):
/gripper/force_command (std_msgs/Float64MultiArray; or /gripper/joint_command,
sensor_msgs/JointState, when the force commands came stamped: each is then placed at the
sample it answers) and /gripper/point_c
(geometry_msgs/PoseStamped) are put on a uniform grid (the force held between commands,
point C sampled; timing jitter up to a quarter period absorbed, gaps left out of the fit)
and the model is validated on the last --validation fraction of the record. It is compared
with --mechanism, or with the mechanism in the recording's run metadata if it has one.

Method: Markov parameters by least squares and ERA (python-control) for a start, then an
output-error fit of the continuous-time modal model simulated exactly with the zero-order
hold. A mode above the Nyquist frequency 1/(2 dt) is seen at its alias: its frequency is
known only modulo 1/dt. --frequency-hint picks the alias (default 'auto': the model's
modes above Nyquist that carry at least 1 % of the gain, when there is a model).
"""


def add_parser(sub) -> None:
    p = sub.add_parser("identify", help="transfer function from an experiment or a recording "
                                        "(YAML, Bode plot)",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="MECHANISM.yaml|RUN.mcap|BAG_DIR",
                   help="mechanism to experiment on ('gripper', 'fourbar' or a file), or a "
                        "recording")
    p.add_argument("--experiment", choices=("step", "chirp", "prbs"), default="prbs",
                   help="excitation for a mechanism (default prbs)")
    p.add_argument("--order", type=int, default=2, help="number of poles, 2..8 (default 2)")
    p.add_argument("--dt", type=float, default=None,
                   help="sampling period [s] (default 1e-4 for a mechanism; a recording's "
                        "point-C period)")
    p.add_argument("--duration", type=float, default=None,
                   help="experiment length [s] (default 2 s and at least 20000 samples; "
                        "0.25 s for a step)")
    p.add_argument("--noise", type=float, default=0.0, metavar="STD",
                   help="sensor noise on point C, standard deviation [m] (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the PRBS and of the noise")
    p.add_argument("--frequency-hint", nargs="+", default=["auto"], metavar="HZ",
                   help="where modes are expected [Hz], to place modes above Nyquist; "
                        "'auto' (default) or 'none'")
    p.add_argument("--feedthrough", action="store_true",
                   help="biproper model (a constant term for the quasi-static higher modes)")
    p.add_argument("--validation", type=float, default=0.3, metavar="FRACTION",
                   help="for a recording: fraction held out at the end (default 0.3)")
    p.add_argument("--mechanism", default=None,
                   help="for a recording: the mechanism to compare with")
    p.add_argument("--force-topic", default="/gripper/force_command",
                   help="for a recording (default /gripper/force_command, or the one "
                        ".../force_command topic in another namespace; a recording without "
                        "force_command messages uses .../joint_command)")
    p.add_argument("--point-topic", default=None,
                   help="for a recording (default /gripper/point_c_measured, what the "
                        "device's sensor read -- its response then part of the model -- "
                        "when recorded, else /gripper/point_c, the ground truth; likewise)")
    p.add_argument("-o", "--output", metavar="TF.yaml", help="identified model to write")
    p.add_argument("--plot", metavar="BODE.png",
                   help="Bode plot of the identified model against the model's own response")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--allow-damaged", action="store_true",
                   help="for a recording with corrupt chunks: identify from what is left "
                        "(the lost stretches are gaps) instead of refusing")
    p.set_defaults(run=run)


def _is_recording(source: str) -> bool:
    path = Path(source)
    return path.is_dir() or path.suffix == ".mcap"


def _hints(args, model, dt):
    from ..control.era import frequency_hints

    return frequency_hints(args.frequency_hint, model, dt, option="--frequency-hint")


def _command_line(args) -> str:
    parts = ["flexgripper", "identify", args.source]
    if not _is_recording(args.source):
        parts += ["--experiment", args.experiment]
    parts += ["--order", str(args.order)]
    for flag, value, default in (("--dt", args.dt, None), ("--duration", args.duration, None),
                                 ("--noise", args.noise, 0.0), ("--seed", args.seed, 0)):
        if value != default:
            parts += [flag, repr(value) if isinstance(value, float) else str(value)]
    if [str(w) for w in args.frequency_hint] != ["auto"]:
        parts += ["--frequency-hint", *map(str, args.frequency_hint)]
    if args.feedthrough:
        parts.append("--feedthrough")
    if _is_recording(args.source):
        if args.validation != 0.3:
            parts += ["--validation", repr(args.validation)]
        if args.mechanism:
            parts += ["--mechanism", args.mechanism]
    if args.output:
        parts += ["-o", args.output]
    return " ".join(shlex.quote(p) for p in parts)


def _describe_experiment(data) -> str:
    prov = data.provenance
    if prov.get("source") == "recording":
        g = prov["grid"]
        return (f"recording {prov['recording']}: {data.n} samples of {data.dt:g} s "
                f"({data.n * data.dt:g} s), {g['missing']} missing, {g['force_commands']} "
                f"{'voltage' if data.input_unit == 'V' else 'force'} commands, timing jitter "
                f"rms {g['jitter_rms']:.3g} s"
                + ("  ** truncated **" if prov.get("truncated") else ""))
    e, u = prov["experiment"], data.input_unit
    what = "voltage" if u == "V" else "force"
    text = (f"{prov['mechanism']}: {e['kind']} experiment, {data.n} samples of {data.dt:g} s "
            f"({data.n * data.dt:g} s), {what} {data.u.min():.4g} .. {data.u.max():.4g} {u} "
            f"(offset {e['offset']:.4g} {u}, amplitude {e['amplitude']:.4g} {u}), peak stress "
            f"{e['peak_stress_ratio']:.3f} of yield")
    if "noise" in prov:
        text += f", sensor noise {prov['noise']['std']:g} m"
    return text


class _Inputs(NamedTuple):
    """The identification's data, what it is validated on, and the model to compare with."""

    data: object                 # the estimation data (IdentificationData)
    validation: object           # a held-out fraction, or the validation data
    validation_data: object      # the validation data when separate, else None
    model: object                # the mechanism's model, or None
    hints: object                # the frequency hints, as identify() takes them
    hint_text: str               # and as the report states them
    notes: list                  # what the report says first


def check_order(order) -> None:
    """Refuse a number of poles outside 2..8."""
    if order is None or not 2 <= order <= 8:
        raise InputError([f"--order: must be from 2 to 8, got {order}"])


def run(args) -> int:
    from ..control.compare import compare_with_model
    from ..control.era import identify

    _check_options(args)
    inputs = _from_recording(args) if _is_recording(args.source) else _from_experiments(args)
    result = identify(inputs.data, args.order, validation=inputs.validation,
                      feedthrough=args.feedthrough, frequency_hint=inputs.hints)
    model = inputs.model
    comparison = compare_with_model(result, model) if model is not None else None
    files = _write_files(args, result, inputs)
    if args.json:
        print_json(_json_report(inputs, result, comparison, files))
    else:
        print(_text_report(inputs, result, comparison, files))
    return 0


def _check_options(args) -> None:
    """The options' numbers, the frequency hint and the output paths, before any work."""
    check_order(args.order)
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise InputError([f"--noise: must be a standard deviation >= 0 [m], got {args.noise}"])
    if args.dt is not None:
        time_step(args.dt, "--dt", "sampling period")
    if args.seed < 0:
        raise InputError([f"--seed: must be >= 0, got {args.seed}"])
    _hints(args, None, 1.0)                    # refuse a bad --frequency-hint before any work
    output_file("-o", args.output, (".yaml", ".yml"))
    output_file("--plot", args.plot, (".png",))


def _point_topic(source) -> str:
    """The measurement when the recording has one, else the ground truth."""
    from ..recording import BagReader

    topics = BagReader(source).summary().topics
    measured = [t for t in topics if t.endswith("/point_c_measured") and topics[t].count]
    return "/gripper/point_c_measured" if "/gripper/point_c_measured" in measured else \
        (measured[0] if len(measured) == 1 else "/gripper/point_c")


def _from_recording(args) -> _Inputs:
    """A recording's force and point C on a uniform grid, validated on its last
    --validation fraction, compared with --mechanism or the mechanism recorded with it."""
    from ..control.recorded import load_recording
    from ..mechanism import load_model
    from ..paths import resolve_mechanism

    if args.noise:
        raise InputError(["--noise: is for simulated experiments; a recording has its own"])
    data = load_recording(args.source, dt=args.dt, force_topic=args.force_topic,
                          point_topic=args.point_topic or _point_topic(args.source))
    damage = data.provenance.get("damage")
    if damage and not args.allow_damaged:
        raise InputError([f"the recording is damaged: {'; '.join(damage)}. The "
                          f"identification would leave those stretches out; add "
                          f"--allow-damaged to accept that"], where=args.source)
    notes = []
    if args.mechanism:
        model = load_model(resolve_mechanism(args.mechanism))
    else:
        model = _recorded_model(args.source)
        if model is not None:
            notes.append(f"model to compare with: {model.spec.name}, from the "
                         "recording's run metadata")
    if data.provenance.get("saturation"):
        notes.append(f"note: {data.provenance['saturation']}")
    hints, hint_text = _hints(args, model, data.dt)
    return _Inputs(data, args.validation, None, model, hints, hint_text, notes)


def _from_experiments(args) -> _Inputs:
    """--experiment on the simulated mechanism, validated on a second, independent PRBS
    experiment (the next seed), compared with the mechanism itself."""
    from ..control.experiments import run_experiment
    from ..dynamics import Engine
    from ..mechanism import load_model
    from ..paths import resolve_mechanism

    model = load_model(resolve_mechanism(args.source))
    dt = 1e-4 if args.dt is None else args.dt
    eng = Engine.build(model)
    data = run_experiment(model, args.experiment, dt=dt, duration=args.duration,
                          noise=args.noise, seed=args.seed, engine=eng)
    val_data = run_experiment(model, "prbs", dt=dt,
                              duration=args.duration if args.experiment != "step" else None,
                              noise=args.noise, seed=args.seed + 1, engine=eng)
    hints, hint_text = _hints(args, model, dt)
    return _Inputs(data, val_data, val_data, model, hints, hint_text, [])


def _write_files(args, result, inputs) -> dict:
    """The identified model (-o, with a header saying where it came from) and the Bode plot
    (--plot), when asked for; returns their paths by option."""
    from ..control.identified import save_identified

    files = {}
    if args.output:
        header = (f"Identified transfer function: {result.input['name']} "
                  f"{result.input['quantity']} [{result.input['unit']}] -> "
                  f"{result.output['name']} [{result.output['unit']}], {result.order} poles, "
                  f"continuous time\n"
                  f"from: {_describe_experiment(inputs.data)}\n"
                  f"regenerate: {_command_line(args)}\n"
                  "read it with flexgripper.control.identification.load_identified(path)")
        save_identified(result, args.output, header=header)
        files["output"] = str(args.output)
    if args.plot:
        plot_bode(args.plot, result, inputs.model)
        files["plot"] = str(args.plot)
    return files


def _json_report(inputs, result, comparison, files) -> dict:
    """The report of ``identify --json``."""
    val_data = inputs.validation_data
    return {"experiment": _describe_experiment(inputs.data),
            "validation_experiment": (_describe_experiment(val_data)
                                      if val_data is not None else None),
            "frequency_hint": inputs.hint_text, "result": result.to_dict(),
            "comparison": comparison.to_dict() if comparison is not None else None,
            "files": files}


def _text_report(inputs, result, comparison, files) -> str:
    """The text report: the data, the hint, the identified model, its comparison with the
    model, and the files written."""
    lines = list(inputs.notes)
    lines.append(_describe_experiment(inputs.data))
    if inputs.validation_data is not None:
        lines.append("validation: " + _describe_experiment(inputs.validation_data))
    lines.append(f"frequency hint: {inputs.hint_text}")
    lines.append(result.describe())
    if comparison is not None:
        lines.append(comparison.describe())
    lines += [f"wrote {path}" for path in files.values()]
    return "\n".join(lines)


def _recorded_model(source):
    """The mechanism stored in a recording's run metadata, or None."""
    from ..analysis.replay import recorded_model
    from ..recording import BagReader

    return recorded_model(BagReader(source).run_metadata(), str(source))[0]


def plot_bode(path, result, model=None, actuator: int = 0) -> None:
    """Bode plot (PNG) of ``result``'s transfer function, and of ``model``'s own frequency
    response (every mode) when given, in Hz, m/N and degrees."""
    import control
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ..control.compare import model_frequency_response

    fpoles = [p.frequency for p in result.poles if p.frequency > 0]
    nyq = result.nyquist
    f_lo = max(0.1, min([10.0] + [f / 20 for f in fpoles]))
    f_hi = min(1e6, max([5e3, 2 * nyq] + [3 * f for f in fpoles if f < 1e5]))
    f = np.geomspace(f_lo, f_hi, 3000)
    f = np.unique(np.concatenate([f, [p for p in fpoles if f_lo < p < f_hi]]))
    w = 2 * np.pi * f
    ident = control.frequency_response(result.tf, w)
    curves = [(f"identified, {result.order} poles", np.abs(ident.complex).ravel(),
               np.unwrap(np.angle(ident.complex).ravel()), "-", "#08519c")]
    if model is not None:
        frd = control.frd(model_frequency_response(model, w, actuator), w)
        mr = control.frequency_response(frd, w)
        curves.insert(0, (f"model {model.spec.name} (all {model.ndof} modes)",
                          np.abs(mr.complex).ravel(), np.unwrap(np.angle(mr.complex).ravel()),
                          "-", "#bdbdbd"))
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 6),
                                 gridspec_kw={"height_ratios": [3, 2]})
    for label, mag, ph, ls, color in curves:
        lw = 3.0 if color == "#bdbdbd" else 1.2
        a1.loglog(f, mag, ls, color=color, lw=lw, label=label)
        a2.semilogx(f, np.degrees(ph), ls, color=color, lw=lw)
    for ax in (a1, a2):
        ax.axvline(nyq, color="k", ls=":", lw=0.8)
        ax.grid(True, which="both", lw=0.3)
    a1.text(nyq, a1.get_ylim()[0], " Nyquist", fontsize=7, va="bottom")
    unit = result.output.get("unit", "m")
    a1.set_ylabel(f"|G| [{unit}/N]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [Hz]")
    a1.legend(loc="lower left", fontsize=8)
    fit = result.fit.validation_nrmse
    a1.set_title(f"{result.input.get('name')} force -> {result.output.get('name')}: "
                 f"validation NRMSE {fit:.2f} %" if fit is not None else
                 f"{result.input.get('name')} force -> {result.output.get('name')}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)
