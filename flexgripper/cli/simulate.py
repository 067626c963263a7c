"""``flexgripper simulate MECHANISM``: a force step on the device, as a trajectory file."""

from __future__ import annotations

import argparse
import math

import numpy as np


from ..dynamics import Engine
from ..errors import InputError
from ..mechanism import load_model
from ..paths import resolve_mechanism
from ..progress import Progress
from .paths import output_file
from ..validate import time_step

DESCRIPTION = """\
Step response of the simulated device: the actuator force steps to --force-step at t = 0 and
is held for --duration, integrated exactly (zero-order hold) in steps of --dt. By default
the modes below 20 kHz are integrated and the others enter through a static correction (the
DC gain stays exact); --full integrates every mode, --modes N the first N.

The CSV has one row per step: time [s], force per actuator [N], point C x, y [m] and
theta [rad], and every hinge's theta [rad] (its end relative to its start).
"""


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="force-step response of the device (CSV, plot)",
                       description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mechanism", help="mechanism YAML file, or 'gripper' / 'fourbar'")
    p.add_argument("--force-step", type=float, nargs="+", required=True, metavar="F",
                   help="force after the step [N], one per actuator")
    p.add_argument("--duration", type=float, default=0.05, help="[s] (default 0.05)")
    p.add_argument("--dt", type=float, default=1e-5, help="time step [s] (default 1e-5)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--full", action="store_true", help="integrate every mode")
    g.add_argument("--modes", type=int, help="integrate the first N modes")
    p.add_argument("-o", "--output", metavar="TRAJ.csv", help="trajectory to write")
    p.add_argument("--plot", metavar="FILE.png", help="plot of the step response")
    p.add_argument("--max-memory", type=float, default=MAX_OUTPUT_BYTES / 2**20, metavar="MB",
                   help=f"refuse responses whose outputs need more memory (default "
                        f"{MAX_OUTPUT_BYTES >> 20} MB)")
    p.set_defaults(run=run)


#: most memory the step response's outputs may take [bytes] (it is written as one CSV)
MAX_OUTPUT_BYTES = 512 << 20


def simulate_step(model, force, duration, dt, full=False, modes=None, progress=None,
                  max_bytes: float = MAX_OUTPUT_BYTES):
    """(Trajectory with every output row, engine) of a force step held for ``duration``."""
    if not (math.isfinite(duration) and duration > 0):
        raise InputError([f"--duration: must be a finite time > 0 [s], got {duration}"])
    time_step(dt, "--dt")
    if not (math.isfinite(max_bytes) and max_bytes > 0):
        raise InputError([f"--max-memory: must be a finite size > 0 [MB], got "
                          f"{max_bytes / 2**20:g}"])
    steps = int(round(duration / dt))
    if steps < 1:
        raise InputError([f"--dt: {dt} s is longer than --duration {duration} s"])
    eng = Engine.build(model, modes=modes, full=full)
    rows = eng.output_matrix.shape[0]
    most = int(max_bytes // (8 * (rows + 2)))
    if steps > most:
        raise InputError([f"--duration / --dt: {steps:.3g} steps would keep "
                          f"{steps * 8 * (rows + 2) / 1e9:.3g} GB of outputs ({rows} rows); "
                          f"at most {most:.3g} steps (--max-memory {max_bytes / 2**20:g} MB): "
                          f"use a larger --dt, a shorter --duration or a larger "
                          f"--max-memory"])
    sim = eng.new()
    f = np.asarray(force, dtype=float)
    chunk = 100_000
    parts, done = [], 0
    while done < steps:
        k = min(chunk, steps - done)
        tr = sim.run(np.tile(f, (k, 1)), dt, record="all")
        parts.append(tr)
        done += k
        if progress is not None:
            progress(done, steps)
    time = np.concatenate([parts[0].time] + [p.time[1:] for p in parts[1:]])
    out = np.hstack([parts[0].outputs] + [p.outputs[:, 1:] for p in parts[1:]])
    stress = np.concatenate([parts[0].stress] + [p.stress[1:] for p in parts[1:]])
    forces = np.vstack([p.force for p in parts])
    return time, forces, out, stress, eng, sim


def run(args) -> int:
    output_file("-o", args.output, (".csv",))
    output_file("--plot", args.plot, (".png",))
    model = load_model(resolve_mechanism(args.mechanism))
    f = np.asarray(args.force_step, dtype=float)
    if f.size != len(model.actuator_names):
        raise InputError([f"--force-step: the mechanism has {len(model.actuator_names)} "
                          f"actuator(s), got {f.size} value(s)"])
    with Progress("simulating", 1) as bar:
        time, forces, out, stress, eng, sim = simulate_step(
            model, f, args.duration, args.dt, args.full, args.modes, progress=bar,
            max_bytes=args.max_memory * 2**20)
    name, axis = model.spec.controlled_output
    rows = eng.output_rows(("pos", name))
    C = out[rows]
    applied = forces[0]
    static = eng.static_outputs(applied)       # what the saturated force holds it at
    Cs = static[rows]
    print(f"{model.spec.name}: {eng.size} of {model.ndof} modes integrated "
          f"({'full' if eng.size == model.ndof else 'static correction for the rest'}), "
          f"{time.size - 1} steps of {args.dt:g} s")
    if np.any(applied != f):
        print(f"force saturated to the actuator limits: {applied.tolist()} N")
    final = C[:, -1]
    print(f"point {name} at t = {time[-1]:g} s: x {final[0]:.6e} m, y {final[1]:.6e} m, "
          f"theta {final[2]:.6e} rad (static: x {Cs[0]:.6e} m)")
    c = C[axis]
    peak = float(np.max(np.abs(c)))
    over = 100.0 * (peak / abs(Cs[axis]) - 1.0) if Cs[axis] != 0 else math.nan
    print(f"peak {peak:.6e} (overshoot {over:.2f} %), peak stress ratio "
          f"{float(stress.max()):.4f}" + ("  ** above yield: outside the linear model's "
                                          "validity **" if stress.max() > 1 else ""))
    if args.output:
        # the force held over the step that starts at each row's time
        cols = [time] + [np.append(forces[:, a], forces[-1, a]) for a in range(forces.shape[1])]
        cols += [C[0], C[1], C[2]]
        heads = ["time"] + [f"force_{a}" for a in model.actuator_names] + \
                [f"{name}_x", f"{name}_y", f"{name}_theta"]
        for h in model.hinges:
            cols.append(out[eng.output_rows(("defl", h.name))][2])
            heads.append(f"{h.name}_theta")
        np.savetxt(args.output, np.column_stack(cols), delimiter=",", header=",".join(heads),
                   comments="", fmt="%.10e")
        print(f"wrote {args.output} ({time.size} rows)")
    if args.plot:
        _plot(args.plot, time, c, Cs[axis], stress, name, model.spec.name, applied)
        print(f"wrote {args.plot}")
    return 0


def _plot(path, t, c, static, stress, name, title, force):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5),
                                 gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(t * 1e3, c * 1e6, lw=1.0, label=f"point {name}")
    a1.axhline(static * 1e6, color="k", ls="--", lw=0.8, label="static solution")
    a1.set_ylabel(f"{name} displacement [um]")
    a1.legend(loc="lower right", fontsize=8)
    a1.set_title(f"{title}: step of {', '.join(f'{x:g}' for x in force)} N", fontsize=9)
    a1.grid(True, lw=0.3)
    a2.plot(t * 1e3, stress, color="#cb181d", lw=1.0)
    a2.axhline(1.0, color="k", ls=":", lw=0.8)
    a2.set_ylabel("stress / yield")
    a2.set_xlabel("time [ms]")
    a2.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)
