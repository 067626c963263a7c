"""``flexgripper analyze RUN.mcap|BAG_DIR``: metrics, identification and re-simulation of a
recorded run."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from .jsonout import print_json

DESCRIPTION = """\
Analyse a recorded run: an .mcap file or a rosbag2 folder, written by flexgripper (the
recorder node, `flexgripper run`) or by `ros2 bag record -s mcap`. No ROS needed.

It lists the topics (type, count, rate) and, from the topics of the gripper namespace
(.../point_c, .../force_command or the stamped .../joint_command, .../setpoint,
.../diagnostics), reports for every setpoint
change the rise time (10-90 %), overshoot, 2 % settling time and steady-state error of
point C along the controlled axis (displacement from its rest position); over the run the
tracking error, the control effort, the peak stress ratio, saturations and refused
commands the device reported, its real-time factor and the timing jitter of its samples.

  --identify      the transfer function force -> point C from the recorded data (as
                  `flexgripper identify RUN`), compared with the model
  --resimulate    the recorded force commands fed to the model (the mechanism stored in
                  the recording, or --mechanism): how far the recorded response is from
                  the model's
  --plot DIR      PNG figures: response with the metrics marked, force and stress,
                  recorded vs re-simulated, identified Bode plot against the model's

The file is streamed (one chunk in memory at a time); --identify and --resimulate keep
point C and the force as arrays (24 bytes per sample). A recording cut short (recorder
killed) is analysed up to its last complete chunk, and the report says so.

example (the main job's recording):
  flexgripper run
  flexgripper analyze runs/flexgripper_<date>_<time> --identify --resimulate --plot runs/plots
"""


def add_parser(sub) -> None:
    p = sub.add_parser("analyze", help="metrics, identification and re-simulation of a "
                                       "recorded run (MCAP or rosbag2 folder)",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("recording", metavar="RUN.mcap|BAG_DIR", help="the recording")
    p.add_argument("--identify", action="store_true",
                   help="identify the transfer function from the recorded data")
    p.add_argument("--order", type=int, default=2, help="poles of the identified model, "
                                                        "2..8 (default 2)")
    p.add_argument("--frequency-hint", nargs="+", default=["auto"], metavar="HZ",
                   help="for --identify: where modes are expected [Hz] ('auto': the "
                        "model's modes above Nyquist; 'none')")
    p.add_argument("--resimulate", action="store_true",
                   help="feed the recorded force commands to the model and compare")
    p.add_argument("--mechanism", default=None,
                   help="the model to compare with (default: the mechanism stored in the "
                        "recording)")
    p.add_argument("--namespace", default=None,
                   help="the device's namespace when the recording holds several "
                        "(default: the one there is, /gripper preferred)")
    p.add_argument("--step-window", type=float, default=10.0, metavar="S",
                   help="longest window after a setpoint change for its metrics [s] "
                        "(default 10)")
    p.add_argument("--band", type=float, default=0.02,
                   help="settling band, fraction of the step (default 0.02)")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--allow-damaged", action="store_true",
                   help="accept a recording with corrupt chunks: report what is left and "
                        "exit 0 (without it the report is printed, then the command exits "
                        "with status 2 naming the damage)")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..analysis.replay import analyze
    from ..errors import InputError
    from ..progress import Progress
    from .identify import check_order
    from .paths import output_folder

    check_order(args.order)
    if not (math.isfinite(args.step_window) and args.step_window > 0):
        raise InputError([f"--step-window: must be a time > 0 [s], got {args.step_window}"])
    if not 0 < args.band < 1:
        raise InputError([f"--band: must be a fraction in (0, 1), got {args.band}"])
    from ..control.era import frequency_hints

    frequency_hints(args.frequency_hint, None, 1.0, option="--frequency-hint")  # early refusal
    output_folder("--plot", args.plot)
    with Progress("reading", 1.0) as bar:
        a = analyze(args.recording, identify=args.identify, order=args.order,
                    frequency_hint=args.frequency_hint, resimulate=args.resimulate,
                    mechanism=args.mechanism, namespace=args.namespace,
                    step_window=args.step_window, band=args.band, progress=bar)
    files = plot_analysis(a, args.plot) if args.plot else []
    if args.json:
        out = a.to_dict()
        out["files"] = files
        print_json(out)
    else:
        print(describe(a))
        for f in files:
            print(f"wrote {f}")
    if a.damaged and not args.allow_damaged:
        lost = sum(a.lost_messages.values())
        what = (f"{lost} message(s) of the analysed topics lost in corrupt chunks, left out "
                f"of the figures" if lost else
                "its run metadata is damaged: the mechanism and parameters stored in it are "
                "not used")
        raise InputError([f"the recording is damaged ({what}; see the problems above). Add "
                          f"--allow-damaged to accept that"], where=args.recording)
    return 0


# ------------------------------------------------------------------------------- text

def _g(v, scale=1.0, fmt="{:.4g}", none="--"):
    """``v * scale`` in ``fmt``, or ``none`` when it is missing or not finite."""
    return none if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        fmt.format(v * scale)


def _count(v) -> str:
    """A count reported by the device or the controller, '--' when it never reported it."""
    return _g(v, fmt="{:.0f}")


def describe(a) -> str:
    """The analysis as the text report of ``flexgripper analyze``."""
    lines = (_recording_lines(a) + _response_lines(a) + _device_lines(a) + _timing_lines(a)
             + _identification_lines(a) + _resimulation_lines(a) + _grasp_lines(a))
    lines += [f"note: {n}" for n in a.notes]
    return "\n".join(lines)


def _recording_lines(a) -> list[str]:
    """The recording: its files, messages, metadata, topics and the problems found in it."""
    s = a.summary
    lines = [f"recording: {a.path}  ({', '.join(Path(f).name for f in s['files'])})",
             f"  {s['messages']} messages over {s['duration']:.6g} s"
             + (f", ROS {s['ros_distro']}" if s.get("ros_distro") else "")
             + (", flexgripper run metadata: " + ", ".join(s["run_metadata"])
                if s.get("run_metadata") else ", no flexgripper run metadata")]
    if a.truncated:
        lines.append("  CUT SHORT: " + "; ".join(a.problems[:1]))
    width = max([len(n) for n in s["topics"]] + [5])
    for name, t in s["topics"].items():
        rate = f"{t['rate_hz']:10.3f} Hz" if t["rate_hz"] else " " * 13
        lines.append(f"  {name:<{width}} {t['count']:>9}  {rate}  {t['type']}")
    for p in a.problems[1:] if a.truncated else a.problems:
        lines.append(f"  problem: {p}")
    return lines


def _response_lines(a) -> list[str]:
    """Point C's response: the setpoint changes' metrics, the tracking error and the force."""
    lines = [f"\npoint {a.axis} as displacement from {a.origin['source']}"]
    if a.steps:
        lines.append("  setpoint change [um]      t [s] |  rise ms  overshoot  settle ms"
                     "    ss error")
        lines += [_step_line(r) for r in a.steps]
    else:
        lines.append("  no setpoint change recorded")
    t = a.tracking
    if t["samples"]:
        lines.append(f"  tracking error (setpoint - point C) over {t['samples']} samples: "
                     f"RMS {_g(t['rms_error'], 1e6)} um, peak {_g(t['max_error'], 1e6)} um")
    e = a.effort
    volts = a.topics.get("force_command", "").endswith("/voltage_command")
    what, u = ("voltage", "V") if volts else ("force", "N")
    for act in e["actuators"]:
        rms = _g(act["rms"], none="-- (the squares pass a float's range)")
        lines.append(f"  {what} {act['name']}: {e['commands']} commands, RMS {rms} {u}, "
                     f"peak {act['peak']:.4g} {u}, range "
                     f"[{act['min']:.4g}, {act['max']:.4g}] {u}, variation "
                     f"{_g(act['variation_per_second'])} {u}/s")
    if e["non_finite_commands"]:
        lines.append(f"  {e['non_finite_commands']} non-finite {what} command(s) in the "
                     "recording (the device refuses them)")
    return lines


def _step_line(r) -> str:
    """One setpoint change's row: from, to [um], time [s] and its metrics when it has any."""
    line = f"  {r['from'] * 1e6:9.3f} -> {r['to'] * 1e6:9.3f}  {r['time']:9.4f} |"
    if "overshoot" in r:
        line += (f" {_g(r['rise_time'], 1e3, '{:8.2f}'):>8} "
                 f"{_pct(r['overshoot'], 9, 2)} "
                 f"{_g(r['settling_time'], 1e3, '{:10.2f}'):>10}"
                 f"  {_pct(r['steady_state_error'], 9, 4)}")
    if r.get("note"):
        line += f"  ({r['note']})"
    return line


def _pct(v: float, width: int, digits: int) -> str:
    """A percentage ``width`` wide: fixed point, or 3 significant digits when that would
    not fit."""
    text = f"{v:{width}.{digits}f}%"
    return text if len(text) <= width + 1 else f"{v:{width}.3g}%"


def _device_lines(a) -> list[str]:
    """What the device and the controller reported: stress, saturations, refusals."""
    d = a.device
    lines = [f"\ndevice ({d['diagnostics_messages']} diagnostics reports): peak stress "
             f"ratio {_g(d['peak_stress_ratio'], fmt='{:.3f}')} of yield"
             + (" -- YIELDED" if d["yielded"] else "")
             + f", saturation events {_count(d['saturation_events'])}, refused "
             f"commands {_count(d['refused_commands'])}"
             + (f", reset {d['resets']} time(s) (the peak is the largest between resets)"
                if d.get("resets") else "")]
    if d["hinge_peak_stress_ratio"]:
        lines.append("  per hinge (at the reports): " + ", ".join(
            f"{h} {v:.3f}" for h, v in d["hinge_peak_stress_ratio"].items()))
    c = a.controller
    if c["last_report"]:
        lines.append(f"controller: refused setpoints {_count(c['refused_setpoints'])}, "
                     f"saturation events {_count(c['saturation_events'])}")
    return lines


def _timing_lines(a) -> list[str]:
    """The timing of point C's samples and the real-time factor the device reported."""
    tm = a.timing
    if not tm["point_c_samples"]:
        return []
    rtf = tm["real_time_factor_reported"]
    if tm.get("stamps_problem"):
        lines = [f"timing: {tm['point_c_samples']} point-C samples; their header stamps are "
                 f"not usable, so no period, jitter or gap figures: {tm['stamps_problem']}; "
                 f"arrival jitter {_g(tm['arrival_jitter_std'], 1e6)} us RMS (log times)"]
    else:
        lines = _period_lines(tm)
    lines.append("  real-time factor reported by the device: "
                 + (f"mean {rtf['mean']:.3g}, min {rtf['min']:.3g} over {rtf['reports']} "
                    "report(s)" if rtf else "--")
                 + f"; overruns {_count(tm['overruns'])}"
                 + (f"; lockstep, late commands {_count(tm['late_commands'])}"
                    if tm.get("step_mode") == "lockstep" else ""))
    return lines


def _period_lines(tm) -> list[str]:
    """The sample period, its jitter, gaps and percentiles from the header stamps."""
    lines = [f"timing: {tm['point_c_samples']} point-C samples ({tm['sample_clock']}), "
             f"period {_g(tm['period_mean'], 1e3)} ms (mean), jitter "
             f"{_g(tm['period_jitter_std'], 1e6)} us RMS, range "
             f"[{_g(tm['period_min'], 1e3)}, {_g(tm['period_max'], 1e3)}] ms, "
             f"{tm['gaps']} gap(s); arrival jitter {_g(tm['arrival_jitter_std'], 1e6)} "
             "us RMS"]
    qs = tm.get("period_quantiles")
    if qs:
        lines.append("  sample intervals: " + ", ".join(
            f"{k} {_g(v, 1e3)} ms" for k, v in qs.items()) + " (within 1 %)")
    return lines


def _identification_lines(a) -> list[str]:
    """The identified model and its errors against the mechanism's, with --identify."""
    if not a.identification:
        return []
    r = a.identification["result"]
    lines = [f"\nidentified ({r['order']} poles, frequency hint: "
             f"{a.identification['frequency_hint']}): DC gain {r['dc_gain']:.6g} "
             f"{r['output'].get('unit', 'm')}/{r['input'].get('unit', 'N')}, "
             "poles " + ", ".join(f"{p['frequency']:.6g} Hz zeta {p['damping_ratio']:.4g}"
                                  for p in r["poles"])
             + f"; validation NRMSE {r['fit']['validation_nrmse_percent']:.3f} %"]
    comp = a.identification["comparison"]
    if comp:
        frequency = _g(_first(comp, "frequency_error"), 100, "{:+.4f}")
        damping = _g(_first(comp, "damping_error"), 100, "{:+.3f}")
        lines.append(f"  against the model: first mode {frequency} % in frequency, "
                     f"{damping} % in damping; "
                     f"DC gain {_g(comp.get('dc_gain_error'), 100, '{:+.4f}')} %")
    conf = r.get("confidence")
    if conf:
        def iv(name, unit, scale=1.0):
            c = conf[name]
            return (f"{name} {c['value'] * scale:.6g}{' ' + unit if unit else ''} +- "
                    f"{c['std'] * scale:.2g} "
                    f"[{c['low'] * scale:.6g}, {c['high'] * scale:.6g}]")
        parts = [iv(k, "Hz") for k in conf if k[0] == "f" and k[1:].isdigit()] + \
            [iv(k, "") for k in conf if k.startswith("zeta")] + \
            [iv("dc_gain", f"{r['output'].get('unit', 'm')}/{r['input'].get('unit', 'N')}")]
        lines.append(f"  {conf['level']:.0%} intervals (1 sigma after +-): " + "; ".join(parts))
    st = r.get("provenance", {}).get("stretch")
    if st:
        lines.append(f"  from the longest stretch between the device's resets: "
                     f"{st['from']:.6g} to {st['to']:.6g} s, {st['slots']} of {st['of']} "
                     "samples")
    lines += [f"  note: {n}" for n in r.get("notes", []) if "residuals" in n]
    return lines


def _resimulation_lines(a) -> list[str]:
    """How far the recorded response is from the model's, with --resimulate."""
    r = a.resimulation
    if not r:
        return []
    return [f"\nre-simulated ({r['engine']}): {r['samples']} samples; recorded - "
            f"model: RMS {_g(r['rms_difference'], 1e6)} um, max "
            f"{_g(r['max_difference'], 1e6)} um ({_g(r['max_difference_of_peak'], 100)} "
            f"% of the peak), fit {_g(r['fit_nrmse_percent'], fmt='{:.4f}')} %; "
            f"model's peak stress ratio {r['model_peak_stress_ratio']:.3f} (between "
            "samples included)"] + _sensor_lines(r.get("sensor"))


def _sensor_lines(s) -> list[str]:
    """The displacement sensor replayed with the recorded seed and models."""
    if not s:
        return []
    head = f"  the sensor replayed ({s['model']}, noise seed {s['seed']}): "
    if s["equal"] == s["samples"]:
        return [head + f"all {s['samples']} readings of point_c_measured equal to the bit"]
    return [head + f"{s['equal']} of {s['samples']} readings equal to the bit, the others "
            f"within {_g(s['max_difference'], 1e9)} nm (an ADC count is "
            f"{_g(s['adc_count'], 1e9)} nm)"]


def _grasp_lines(a) -> list[str]:
    """The grasp, when the recording holds the jaws' contact wrenches."""
    g = a.grasp
    if not g:
        return []
    if not g["contact"]:
        return [f"\ngrasp: {len(g['jaws'])} contact topic(s), no contact"]
    lines = [f"\ngrasp ({', '.join(j.rsplit('/', 1)[-1] for j in g['jaws'])}): first touch "
             f"at {g['first_touch']:.4f} s; impact peak {g['impact_peak'] * 1e3:.4g} mN; "
             f"grip force {g['grip_force'] * 1e3:.4g} mN held {g['held_for'] * 1e3:.0f} ms "
             f"(spread {g['grip_force_spread'] * 1e6:.3g} uN); overshoot "
             f"{100 * g['overshoot']:.2f} %, 2 % settling {g['settling'] * 1e3:.1f} ms "
             f"after the touch; contacts made {g['contacts_made']}, lost "
             f"{g['contacts_lost']}"]
    if g.get("note"):
        lines.append(f"note: {g['note']}")
    return lines


def _first(comp: dict, key: str):
    """A figure of the comparison's first identified pole (nearest the model's mode)."""
    poles = comp.get("poles") or []
    return poles[0].get(key) if poles else None


# ------------------------------------------------------------------------------- plots

def plot_analysis(a, folder) -> list[str]:
    """PNG figures of an analysis into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    files = [_save(plt, _response_figure(plt, a), out / "response.png")]
    if "resim" in a.extras:
        files.append(_save(plt, _resimulation_figure(plt, a), out / "resimulation.png"))
    if "identified" in a.extras:
        from .identify import plot_bode

        path = out / "bode.png"
        plot_bode(str(path), a.extras["identified"], a.extras.get("model"))
        files.append(str(path))
    return files


def _save(plt, fig, path) -> str:
    """Write ``fig`` as a PNG at ``path``, close it, and return the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return str(path)


def _response_figure(plt, a):
    """Point C against the setpoint with the settling marked (top), the force command and
    the stress ratio (bottom), over the recording's time from point C's first sample."""
    y = a.series["y"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    if y["t"].size:
        t0 = y["t"][0]
        _plot_point_c(axes[0], a, t0)
        _plot_force_and_stress(axes[1], a, t0)
    return fig


def _plot_point_c(ax, a, t0) -> None:
    """Point C [um] (the min-max band when samples were binned), the setpoint steps and,
    per setpoint change, its 2 % settling time and overshoot."""
    y, sp = a.series["y"], a.series["setpoint"]
    binned = a.series["y_bin_width"] > 1
    if binned:
        ax.fill_between(y["t"] - t0, y["min"] * 1e6, y["max"] * 1e6, color="C0",
                        alpha=0.3, lw=0, label="point C (min-max per bin)")
    ax.plot(y["t"] - t0, y["mean"] * 1e6, color="C0", lw=1.0,
            label=f"point {a.axis}" + (" (bin mean)" if binned else ""))
    if sp.size:
        tt = np.r_[sp[:, 0], y["t"][-1]] - t0
        vv = np.r_[sp[:, 1], sp[-1, 1]]
        ax.step(tt, vv * 1e6, where="post", color="k", ls="--", lw=0.9, label="setpoint")
    for r in a.steps:
        if r.get("settling_time") is not None:
            ts = r["time"] + r["settling_time"] - t0
            ax.axvline(ts, color="C2", lw=0.6, alpha=0.7)
            ax.annotate(f"{r['overshoot']:.2f} %\n{r['settling_time'] * 1e3:.1f} ms",
                        (ts, r["to"] * 1e6), fontsize=7, color="C2",
                        xytext=(3, 3), textcoords="offset points")
    ax.set_ylabel("displacement [um]")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{Path(a.path).name}: point C and setpoint (green: 2 % settling, "
                 "overshoot)", fontsize=9)


def _plot_force_and_stress(ax, a, t0) -> None:
    """The force command [N] and, on a second axis, the stress ratio: per step of the
    re-simulation (with --resimulate) and at the device's reports."""
    f, st = a.series["force"], a.series["stress"]
    if f["t"].size:
        ax.step(f["t"] - t0, f["mean"], where="post", color="C1", lw=0.9,
                label="force command [N]")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("time [s]")
    resimulated = "resim_stress" in a.extras
    if st.size or resimulated:
        ax2 = ax.twinx()
        if resimulated:
            ax2.plot(a.extras["data"].t, a.extras["resim_stress"], color="C3", lw=0.8,
                     alpha=0.8, label="peak stress ratio per step (re-simulated)")
        if st.size:
            ax2.plot(st[:, 0] - t0, st[:, 1], "o", color="C3", ms=4,
                     label="stress ratio at the device's reports")
        ax2.set_ylabel("stress / yield", color="C3")
        ax2.legend(fontsize=8, loc="upper right")
    ax.legend(fontsize=8, loc="upper left")


def _resimulation_figure(plt, a):
    """Recorded and re-simulated point C [um] (top) and their difference (bottom), at most
    20000 points of each."""
    t, yr, ym = a.extras["resim"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    step = max(1, t.size // 20000)
    axes[0].plot(t[::step], yr[::step] * 1e6, ".", ms=2, label="recorded")
    axes[0].plot(t[::step], ym[::step] * 1e6, lw=0.8, label="re-simulated (model)")
    axes[0].set_ylabel("point C [um]")
    axes[0].legend(fontsize=8)
    axes[0].set_title(f"recorded vs re-simulated: {a.resimulation['engine']}", fontsize=9)
    axes[1].plot(t[::step], (yr - ym)[::step] * 1e6, lw=0.8, color="C3")
    axes[1].set_ylabel("recorded - model [um]")
    axes[1].set_xlabel("time [s]")
    return fig
