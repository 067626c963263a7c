"""``flexgripper validate MECHANISM``: the rigid and the elastic model against the FEM of
the whole one-piece plate (``fem2d.whole``), figure by figure, with acceptance bounds.

The comparison itself is :mod:`flexgripper.validation` (data); this module parses the
options, checks them before the minutes of FEM, prints the tables or the JSON and draws the
fields (``--plot``).
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import InputError, Problems
from ..paths import resolve_mechanism
from ..progress import Progress
from .jsonout import print_json
from .mechanism import MECH_HELP
from .paths import output_folder

#: finest refinement level accepted: level 8 is ~1.5 M dofs; 16 would need tens of GB
MAX_LEVEL = 16
#: most modes compared (each is an eigenpair of the FEM at every level)
MAX_MODES = 50
CORNER_NOTE = ("a body's peak stress: at sharp re-entrant outline corners neither the model "
               "nor the FEM converges; it says where the body is loaded, not a strength figure")
SMALL_NOTE = "round-off next to its point's motion or the gain (zero by symmetry): its % is noise"


def add_parser(sub) -> None:
    """The ``validate`` subcommand and its options."""
    p = sub.add_parser(
        "validate", help="the rigid and the elastic model against the whole-plate FEM",
        description="Compare the rigid-body and the elastic-body model of a mechanism with the "
                    "FEM of its whole one-piece plate, refined over --levels: static gains, "
                    "input compliance and stiffness, amplification, modes, first-yield "
                    "forces, body stresses; then the FEM's convergence and a PASS/FAIL line "
                    "per acceptance bound on the elastic model.",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mechanism", help=MECH_HELP)
    p.add_argument("--levels", default="1,2,4", metavar="L1,L2,...",
                   help="FEM refinement levels, coarse to fine (each doubling halves the "
                        "elements; default 1,2,4); while a bounded figure still changes by "
                        "more than a tenth of its bound (at least 0.1 %%) over the last level, "
                        "the next level is added (up to 8)")
    p.add_argument("--modes", type=int, default=4, help="modes compared (default 4)")
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    p.add_argument("--plot", metavar="DIR", help="write PNGs of the FEM's fields beside the "
                                                 "elastic model's shapes into DIR")
    p.add_argument("--strict", action="store_true",
                   help="exit status 1 when a bound fails (default: print it, exit 0)")
    p.set_defaults(run=run_validate)


def parse_levels(text: str) -> tuple:
    """``--levels`` as increasing positive numbers, or an InputError naming the option."""
    levels = []
    for item in str(text).split(","):
        try:
            v = float(item)
        except ValueError:
            raise InputError([f"--levels {text}: {item.strip()!r} is not a number (give "
                              f"levels like 1,2,4)"]) from None
        if not (math.isfinite(v) and 0 < v <= MAX_LEVEL):
            raise InputError([f"--levels {text}: each level must be > 0 and <= {MAX_LEVEL} "
                              f"(1 is the coarse mesh, 2 halves its elements), got {item.strip()}"])
        levels.append(v)
    if any(b <= a for a, b in zip(levels, levels[1:])):
        raise InputError([f"--levels {text}: must increase, coarse to fine"])
    return tuple(int(v) if v.is_integer() else v for v in levels)


def check_modes(count: int) -> int:
    """``--modes`` within 1..MAX_MODES: each is an eigenpair at every FEM level."""
    if not 1 <= count <= MAX_MODES:
        raise InputError([f"--modes: must be from 1 to {MAX_MODES}, got {count}"])
    return count


def load_spec(name):
    """The mechanism, checked for the FEM: with ``body_model: rigid`` a file's faces are
    not checked when it is read, but the elastic model and the FEM push on them. Piezo
    stacks are taken out (the FEM is the plate's, and a stack is a lumped spring in series
    whose static solve has its own test): the plate is compared per newton of each."""
    from dataclasses import replace

    from ..mechanism import load_mechanism
    from ..mechanism.faces import check_faces

    path = resolve_mechanism(name)
    spec = load_mechanism(path)
    if any(a.stack is not None for a in spec.actuators):
        print(f"{spec.name}: its piezo stacks are taken out: the plate is compared with the "
              f"FEM per newton of force where each stack pushes", file=sys.stderr)
        spec = replace(spec, actuators=tuple(
            replace(a, stack=None, force_min=-a.stack.blocking_force,
                    force_max=a.stack.blocking_force) for a in spec.actuators))
    if spec.body_model != "elastic":
        p = Problems(path)
        check_faces(p, spec.bodies, spec.hinges, spec.actuators)
        if p:
            p.items = [f"{i} (validate compares with the elastic bodies)" for i in p.items]
            p.raise_if_any()
    return spec


def solve(spec, levels, modes):
    """The rigid and the elastic model and the FEM's refinement sequence, with progress
    bars on stderr (the FEM's advances at each level, weighted by its cost ~ level^2)."""
    from ..fem2d import whole
    from ..mechanism import assemble

    models = {}
    with Progress("hinge and body models", 2) as bar:
        for k, kind in enumerate(("rigid", "elastic")):
            models[kind] = assemble(replace(spec, body_model=kind))
            bar(k + 1)
    while True:
        cost = np.cumsum([v * v for v in levels])
        label = "whole-plate FEM, levels " + ",".join(f"{v:g}" for v in levels)
        with Progress(label, float(cost[-1])) as bar:
            bar(0.0)
            conv = whole.converged(spec, levels,
                                   progress=lambda k, n: bar(float(cost[k - 1])),
                                   modes=max(modes, whole.MODES))
        worst = _unsettled(conv, spec)
        if worst is None or len(levels) < 2 or levels[-1] >= MAX_LEVEL:
            return models["rigid"], models["elastic"], conv
        print(f"whole-plate FEM: {worst[0]} changed {100 * worst[1]:.3g} % at level "
              f"{levels[-1]:g} (settled below {100 * worst[2]:.2g} %); refining to level "
              f"{2 * levels[-1]:g}", file=sys.stderr)
        levels = tuple(levels) + (2 * levels[-1],)


#: the FEM is refined until every bounded figure changes over a level by less than a tenth
#: of its bound, and at least by less than this...
SETTLED = 1e-3
#: ... or up to this level (about 370 000 elements and 10 GB on the gripper)
MAX_LEVEL = 8


def _unsettled(conv, spec):
    """(figure, change, allowed) of the bounded figure (``validation.bound_keys``) that
    changed most beyond what it may over the last level, or None."""
    from ..validation import bound_keys

    worst = None
    for key, limit in bound_keys(spec, conv.finest.actuators):
        change = conv.change.get(key, math.nan)
        allowed = max(SETTLED, 0.1 * limit)
        if math.isfinite(change) and change > allowed and (
                worst is None or change - allowed > worst[1] - worst[2]):
            worst = (key, change, allowed)
    return worst


def run_validate(args) -> int:
    """Check every option and the file first (a typo must not wait for the FEM), then
    compare, plot and print; exit status 1 only with --strict and a failed bound."""
    from ..validation import compare

    levels = parse_levels(args.levels)
    modes = check_modes(args.modes)
    output_folder("--plot", args.plot)
    spec = load_spec(args.mechanism)
    rigid, elastic, conv = solve(spec, levels, modes)
    v = compare(rigid, elastic, conv, modes)
    if args.plot:
        for path in write_plots(spec, elastic, conv.finest.level, Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    if args.json:
        print_json(to_json(v, spec))
    else:
        print_report(v, spec)
    return 1 if args.strict and not v.passed else 0


def _clean(x):
    """JSON has no nan or inf: None."""
    return float(x) if isinstance(x, (int, float)) and math.isfinite(x) else None


def label(key: str, spec) -> str:
    """What a figure is, in words."""
    head = key.split("/")[0]
    name, axis = spec.controlled_output
    if head.endswith((".ux", ".uy")):
        point, comp = head.rsplit(".", 1)
        ctrl = " (controlled)" if point == name and axis < 2 and comp == ("ux", "uy")[axis] else ""
        return f"{point} {comp[1]}{ctrl}"
    if head.startswith("yield_force."):
        return f"first-yield force, {head[12:]}"
    if head.startswith("stress."):
        return f"peak stress, {head[7:]} (+)"
    if head.startswith("share"):
        return f"mode {head[5:]} share of gain"
    return {"input": "input displacement", "stiffness": "input stiffness"}.get(head, head)


def to_json(v, spec) -> dict:
    """Everything of the comparison as one JSON-ready document (SI, % where named so)."""
    conv = v.convergence
    name, axis = v.controlled
    return {
        "mechanism": v.mechanism, "source": spec.source_path, "actuators": list(v.actuators),
        "controlled_output": {"name": name, "axis": ("x", "y", "theta")[axis]},
        "levels": list(conv.levels), "modes": v.modes,
        "columns": ["rigid", "elastic", "fem"],
        "figures": [{"key": r.key, "label": label(r.key, spec), "unit": r.unit,
                     "rigid": _clean(r.rigid), "elastic": _clean(r.elastic),
                     "fem": _clean(r.fem), "rigid_vs_fem_percent": _clean(r.rigid_vs_fem),
                     "elastic_vs_fem_percent": _clean(r.elastic_vs_fem),
                     "fem_change_percent": _clean(100.0 * r.change),
                     "fem_extrapolated": _clean(r.extrapolated), "round_off": r.small}
                    for r in v.rows],
        "history": [{**{k: h[k] for k in ("level", "elements", "dofs", "seconds", "cached")},
                     "figures": {k: _clean(x) for k, x in h["figures"].items()}}
                    for h in v.history()],
        "bounds": [{"figure": b.key, "limit_percent": 100.0 * b.limit,
                    "error_percent": _clean(100.0 * b.error), "passed": b.passed}
                   for b in v.bounds],
        "passed": v.passed,
        "notes": {"fem": "the finest level", "percent": "(model - fem) / fem x 100",
                  "fem_change_percent": "change over the last level, relative to the figure "
                                        "(a component: to its point's whole motion)",
                  "stress": CORNER_NOTE, "round_off": SMALL_NOTE},
    }


def _num(x: float) -> str:
    """A table value: plain where that is short, else 5 significant digits, '-' if none."""
    if not math.isfinite(x):
        return "-"
    return f"{x:.6g}" if 1e-2 <= abs(x) < 1e6 else f"{x:.4e}"


def _pct(x: float, small: bool = False) -> str:
    """A signed percent, starred when it compares round-off."""
    return "-" if not math.isfinite(x) else f"{x:+.3f}" + ("*" if small else " ")


def _chg(x: float) -> str:
    """A relative change as a percent ('-' with a single level)."""
    return "-" if not math.isfinite(x) else f"{100 * x:.4f}"


def print_report(v, spec) -> None:
    """The figures table, the FEM's convergence table and the verdicts, as text."""
    fin = v.convergence.finest
    print(f"{v.mechanism}: rigid and elastic model against the whole-plate FEM (levels "
          + ", ".join(f"{x:g}" for x in v.convergence.levels)
          + f"; finest: {fin.elements} elements, {fin.dofs} dofs)")
    print(f"per unit force [N] of each actuator; modes and their shares under "
          f"{v.actuators[0]}\n")
    head = (f"  {'figure':30s} {'unit':>5s} {'rigid':>12s} {'elastic':>12s} {'FEM':>12s} "
            f"{'rigid/FEM %':>12s} {'elast/FEM %':>12s} {'FEM chg %':>10s}")
    print(head)
    act = None
    for r in v.rows:
        this = r.key.partition("/")[2] or "modes"
        if this != act:
            act = this
            print(f"  -- {'modes' if this == 'modes' else 'per newton of ' + this}")
        print(f"  {label(r.key, spec):30s} {r.unit:>5s} {_num(r.rigid):>12s} "
              f"{_num(r.elastic):>12s} {_num(r.fem):>12s} {_pct(r.rigid_vs_fem, r.small):>12s} "
              f"{_pct(r.elastic_vs_fem, r.small):>12s} {_chg(r.change):>10s}")
    print(f"  (*) {SMALL_NOTE}")
    print("  (+) " + textwrap.fill(CORNER_NOTE, 92, subsequent_indent="      ") + "\n")
    print_convergence(v)
    print_bounds(v, spec)


def print_convergence(v) -> None:
    """Per level: size, time and the main figures of actuator 0."""
    a = v.actuators[0]
    name = v.controlled[0]
    main = [f"{name}.ux/{a}", f"{name}.uy/{a}", f"input/{a}", f"amplification/{a}",
            "f1", "f2", "f3"]
    hist = v.history()
    main = [k for k in main if k in hist[-1]["figures"]]
    print(f"FEM convergence (per newton of {a}; the first-yield force is the lowest hinge's):")
    short = {"input": "input", "amplification": "amplif."}
    print(f"  {'level':>5s} {'elements':>9s} {'dofs':>8s} {'seconds':>8s} "
          + " ".join(f"{short.get(k.split('/')[0], k.split('/')[0]):>11s}" for k in main)
          + f" {'1st yield N':>11s}")
    for h in hist:
        f = h["figures"]
        yf = min(x for k, x in f.items() if k.startswith("yield_force.") and k.endswith(f"/{a}"))
        print(f"  {h['level']:5g} {h['elements']:9d} {h['dofs']:8d} {h['seconds']:8.1f} "
              + " ".join(f"{_num(f[k]):>11s}" for k in main) + f" {_num(yf):>11s}")
    print()


def print_bounds(v, spec) -> None:
    """One PASS/FAIL line per bound, then the overall verdict."""
    print("acceptance bounds (elastic model against the FEM's finest level):")
    for b in v.bounds:
        print(f"  {label(b.key, spec):28s} {b.key:28s} |error| "
              f"{100 * b.error:7.3f} % <= {100 * b.limit:g} %  {'PASS' if b.passed else 'FAIL'}")
    n = sum(b.passed for b in v.bounds)
    print(f"{n} of {len(v.bounds)} bounds pass: {'PASS' if v.passed else 'FAIL'}")


# --- pictures ------------------------------------------------------------------------------

def write_plots(spec, elastic, level, folder: Path) -> list:
    """The FEM's displacement and stress fields and its first 3 modes at ``level``, each
    beside the elastic model's; returns the PNGs written."""
    import matplotlib

    matplotlib.use("Agg")
    from ..fem2d.fields import whole_fields

    with Progress(f"FEM fields, level {level:g}", 1) as bar:
        fields = whole_fields(spec, level, modes=3)
        bar(1)
    folder.mkdir(parents=True, exist_ok=True)
    out = [folder / n for n in ("displacement.png", "stress.png", "modes.png")]
    plot_displacement(fields, elastic, out[0])
    plot_stress(fields, spec, out[1])
    plot_modes(fields, elastic, out[2])
    return out


def _extent(spec) -> float:
    """The outline's largest dimension [m]: exaggerations are set against it."""
    return float(np.ptp(np.vstack([b.outline for b in spec.bodies]), axis=0).max())


def _fem_shape(ax, fields, u, scale, title, cmap="viridis"):
    """The mesh displaced by ``scale`` x u (2, nv), coloured by |u|, and its rest outline."""
    from matplotlib.tri import Triangulation

    from ..fem2d.mesher import boundary_edges

    mm = 1e3
    p, t = fields.p, fields.t
    edges = boundary_edges(t)
    ax.plot(p[0, edges] * mm, p[1, edges] * mm, color="#999999", lw=0.4)
    q = p + scale * u
    size = np.hypot(u[0], u[1])
    # exaggerated, a part can cross a narrow slot: the more it moves, the later it is drawn
    tri = Triangulation(q[0] * mm, q[1] * mm, t[:, np.argsort(size[t].mean(axis=0))].T)
    im = ax.tripcolor(tri, size, shading="gouraud", cmap=cmap)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(title, fontsize=9)
    return im


def plot_displacement(fields, elastic, path) -> None:
    """The FEM's displacement under a unit force of actuator 0 beside the elastic model's
    deformed shape, exaggerated alike (largest motion 5 % of the outline)."""
    import matplotlib.pyplot as plt

    from ..mechanism import static_response
    from ..mechanism.draw import draw_mechanism

    u = fields.u[..., 0]
    scale = 0.05 * _extent(elastic.spec) / np.hypot(u[0], u[1]).max()
    fig, axes = plt.subplots(1, 2, figsize=(10, 8))
    title = f"displacements x {scale:.3g}, per N of {fields.actuators[0]}"
    im = _fem_shape(axes[0], fields, u * 1e6, scale * 1e-6, f"FEM level {fields.level:g}: "
                    + title)
    fig.colorbar(im, ax=axes[0], label="|u| [um/N]", shrink=0.7)
    f = np.zeros(len(elastic.actuator_names))
    f[0] = 1.0
    draw_mechanism(elastic, u=static_response(elastic, f).u, scale=scale, ax=axes[1],
                   title="elastic model: " + title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_stress(fields, spec, path) -> None:
    """The FEM's von Mises stress per newton of actuator 0 on the rest mesh, log scale."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.tri import Triangulation

    vm = fields.von_mises[:, 0] / 1e6                      # MPa/N
    top = float(vm.max())
    vm = np.clip(vm, top * 1e-4, None)
    fig, ax = plt.subplots(figsize=(6, 8))
    tri = Triangulation(fields.p[0] * 1e3, fields.p[1] * 1e3, fields.t.T)
    im = ax.tripcolor(tri, vm, shading="gouraud", cmap="inferno",
                      norm=LogNorm(vmin=top * 1e-4, vmax=top))
    fig.colorbar(im, ax=ax, label=f"von Mises [MPa per N of {fields.actuators[0]}]", shrink=0.7)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"{spec.name}: FEM level {fields.level:g}, von Mises stress (peaks at sharp "
                 "corners do not converge)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_modes(fields, elastic, path) -> None:
    """The FEM's first 3 mode shapes (top) above the elastic model's (bottom), each sign
    matched to the model's by the output points' motion."""
    import matplotlib.pyplot as plt

    from ..mechanism.draw import draw_mechanism

    k = min(3, fields.modes.shape[2], elastic.ndof)
    fig, axes = plt.subplots(2, k, figsize=(4.5 * k, 10), squeeze=False)
    span = _extent(elastic.spec)
    for i in range(k):
        phi = elastic.modes[:, i]
        mine = np.concatenate([S[:2] @ phi for S in elastic.outputs.values()])
        theirs = np.concatenate([fields.mode_outputs[o][:2, i] for o in elastic.outputs])
        u = fields.modes[..., i] * (-1.0 if mine @ theirs < 0 else 1.0)
        scale = 0.05 * span / np.hypot(u[0], u[1]).max()
        _fem_shape(axes[0, i], fields, u, scale,
                   f"FEM mode {i + 1}: {fields.frequencies[i]:.5g} Hz", cmap="plasma")
        motion = max(np.abs(S @ phi)[:2].max() for S in elastic.body_dofs.values())
        motion = max(motion, max(np.abs(S @ phi)[:2].max() for S in elastic.outputs.values()))
        draw_mechanism(elastic, u=phi, scale=0.05 * span / motion, ax=axes[1, i],
                       annotate=False,
                       title=f"elastic model mode {i + 1}: {elastic.frequencies[i]:.5g} Hz")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
