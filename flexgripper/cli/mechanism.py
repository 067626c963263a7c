"""``flexgripper static | modes | draw | export MECHANISM.yaml``: a mechanism before simulation."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np


from ..errors import InputError
from ..mechanism import load_model, modal_table, static_response, unit_gains, yield_forces
from ..paths import resolve_mechanism
from ..progress import Progress
from .paths import output_file
from .jsonout import print_json

MECH_HELP = ("mechanism YAML file (see config/gripper.yaml); 'gripper' and 'fourbar' name "
             "the installed examples")


def add_parser(sub) -> None:
    p = sub.add_parser("static", help="point-C displacement per actuator force, hinge "
                                      "deflections, stress ratios, yield force",
                       description="Static response of a mechanism: K u = B f.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mechanism", help=MECH_HELP)
    p.add_argument("--force", type=float, nargs="+", metavar="F",
                   help="actuator force(s) [N], one per actuator, or a piezo stack's "
                        "voltage [V] (default: 1 each, and the figures are per newton or "
                        "volt)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_static)

    p = sub.add_parser("modes", help="natural frequencies and point-C participation",
                       description="Modes of a mechanism: K phi = omega^2 M phi.")
    p.add_argument("mechanism", help=MECH_HELP)
    p.add_argument("--count", type=int, default=10, help="how many modes (default 10)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run_modes)

    p = sub.add_parser("draw", help="drawing of the mechanism, optionally deformed (PNG)",
                       description="Outline, bodies, hinges, actuator and output points; with "
                                   "--force, the deformed shape exaggerated --scale times.")
    p.add_argument("mechanism", help=MECH_HELP)
    p.add_argument("-o", "--output", required=True, metavar="FILE.png", help="PNG to write")
    p.add_argument("--force", type=float, nargs="+", metavar="F",
                   help="actuator force(s) [N] (a piezo stack's voltage [V]) for the "
                        "deformed shape")
    p.add_argument("--scale", type=float, default=None,
                   help="exaggeration of the displacements (default: largest motion = 5 %% "
                        "of the outline)")
    p.set_defaults(run=run_draw)

    p = sub.add_parser("export", help="M, K, B, input and output maps and all names (.npz)",
                       description="Everything needed to check the model with other tools: "
                                   "numpy .npz with M, K, B [SI], input_matrix, output_matrix, "
                                   "dof_names, input_names, output_names, frequencies, modes.")
    p.add_argument("mechanism", help=MECH_HELP)
    p.add_argument("-o", "--output", required=True, metavar="MODEL.npz", help=".npz to write")
    p.set_defaults(run=run_export)


def _model(args):
    path = resolve_mechanism(args.mechanism)
    with Progress("hinge models", 1) as bar:
        return load_model(path, progress=bar)


def _forces(model, given):
    n = len(model.actuator_names)
    if given is None:
        return np.ones(n), True
    f = np.asarray(given, dtype=float)
    if f.size != n:
        raise InputError([f"--force: the mechanism has {n} actuator(s) "
                          f"({', '.join(model.actuator_names)}), got {f.size} value(s)"])
    if not np.all(np.isfinite(f)):
        raise InputError([f"--force: must be finite, got {given}"])
    return f, False


def static_summary(model, force, per_newton: bool) -> dict:
    r = static_response(model, force)
    gains = unit_gains(model)
    yf = yield_forces(model)
    name, axis = model.spec.controlled_output
    return {
        "mechanism": model.spec.name,
        "force": r.force.tolist(),
        "per_newton": per_newton,
        "actuators": list(model.actuator_names),
        "force_limits": model.force_limits.tolist(),
        "controlled_output": {"name": name, "axis": "xy"[axis] if axis < 2 else "theta"},
        "gain": {k: {"ux": v[0].tolist(), "uy": v[1].tolist(), "theta": v[2].tolist()}
                 for k, v in gains.items()},
        "outputs": {k: {"ux": float(v[0]), "uy": float(v[1]), "theta": float(v[2])}
                    for k, v in r.outputs.items()},
        "hinges": {h: {"deflection": r.hinge_deflection[h].tolist(),
                       "load": r.hinge_load[h].tolist(),
                       "stress_ratio": r.stress_ratio[h]} for h in r.stress_ratio},
        "yield_force": [{"actuator": model.actuator_names[a], "force": f, "hinge": hinge}
                        for a, (f, hinge) in enumerate(yf)],
        "body_model": model.spec.body_model,
        "bodies": {k: {"elements": eb.elements, "body_modes": eb.modes,
                       "peak_stress_ratio": r.body_stress_ratio[k]}
                   for k, (eb, _) in model.elastic.items()},
        "units": {"force": ", ".join(sorted(set(model.units))), "ux": "m", "uy": "m",
                  "theta": "rad", "gain": ", ".join(f"m/{u}, rad/{u}"
                                                    for u in sorted(set(model.units))),
                  "load": "N, N, N m (hinge frame)",
                  "deflection": "m, m, rad (hinge frame, end relative to start)"},
    }


def _print_bodies(model, s: dict) -> None:
    if model.spec.body_model == "rigid":
        print("\nbodies: rigid plates (body_model: rigid)")
        return
    print("\nbodies: elastic, a plane-stress FEM of each outline with its hinges' end stubs, "
          f"condensed on its faces (fixed-interface modes below "
          f"{model.spec.body_modes_below:g} Hz):")
    print(f"  {'body':10s} {'elements':>9s} {'modes':>6s} {'peak stress/yield':>18s}")
    for k, v in s["bodies"].items():
        print(f"  {k:10s} {v['elements']:9d} {v['body_modes']:6d} "
              f"{v['peak_stress_ratio']:18.4f}")
    print("  (a body's peak sits at a sharp inside corner of its outline, where the elastic "
          "stress has no bound: it grows with the mesh; give the corner a radius to read it)")


def run_static(args) -> int:
    model = _model(args)
    f, per_newton = _forces(model, args.force)
    s = static_summary(model, f, per_newton)
    if args.json:
        print_json(s)
        return 0
    print(f"{model.spec.name}: {model.ndof} degrees of freedom, {len(model.hinges)} hinges")
    what = ("per volt of" if model.stacks else "per newton of") if per_newton else "at"
    given = zip(model.actuator_names, f, model.units)
    print(f"static response {what} " + ", ".join(f"{a} = {v:g} {u}" for a, v, u in given)
          + ":")
    print(f"  {'point':10s} {'ux [m]':>13s} {'uy [m]':>13s} {'theta [rad]':>13s}")
    for k, v in s["outputs"].items():
        print(f"  {k:10s} {v['ux']:13.4e} {v['uy']:13.4e} {v['theta']:13.4e}")
    print("\nhinges (hinge frame: x along the hinge; deflection of its end relative to its "
          "start, load on its end):")
    print(f"  {'hinge':10s} {'ux [m]':>11s} {'uy [m]':>11s} {'theta [rad]':>11s} "
          f"{'Fx [N]':>11s} {'Fy [N]':>11s} {'Mz [N m]':>11s} {'stress/yield':>12s}")
    for h, v in s["hinges"].items():
        d, L = v["deflection"], v["load"]
        print(f"  {h:10s} {d[0]:11.3e} {d[1]:11.3e} {d[2]:11.3e} {L[0]:11.3e} {L[1]:11.3e} "
              f"{L[2]:11.3e} {v['stress_ratio']:12.4f}")
    _print_bodies(model, s)
    print()
    name, axis = model.spec.controlled_output
    for a, y in enumerate(s["yield_force"]):
        g = unit_gains(model)[name][axis, a]
        lim = model.force_limits[a]
        u = model.units[a]
        what = "voltage" if u == "V" else "force"
        print(f"yield {what} of {y['actuator']}: {y['force']:.4g} {u} (first hinge to yield: "
              f"{y['hinge']}); point {name} moves {g * y['force']:.4e} "
              f"{'m' if axis < 2 else 'rad'} there; actuator limits [{lim[0]:g}, {lim[1]:g}] "
              f"{u}")
    return 0


def run_modes(args) -> int:
    model = _model(args)
    rows = modal_table(model, args.count)
    name, axis = model.spec.controlled_output
    if args.json:
        print_json({"mechanism": model.spec.name, "controlled_output": name,
                    "damping": model.damping_info,
                    "modes": [{"number": r.number, "frequency": r.frequency,
                               "period": 1.0 / r.frequency, "damping_ratio": r.damping_ratio,
                               "participation": r.participation,
                               "effective_mass": r.effective_mass} for r in rows],
                    "units": {"frequency": "Hz", "period": "s", "effective_mass": "kg"}})
        return 0
    info = model.damping_info
    print(f"{model.spec.name}: {model.ndof} degrees of freedom; damping {info['model']}"
          + (f" (alpha {info['alpha']:.4g} 1/s, beta {info['beta']:.4g} s, {info['basis']})"
             if info["model"] == "rayleigh" else ""))
    print(f"  {'mode':>4s} {'f [Hz]':>12s} {'period [s]':>12s} {'zeta':>8s} "
          f"{'share of ' + name + ' static gain':>28s} {'eff. mass [kg]':>15s}")
    for r in rows:
        print(f"  {r.number:4d} {r.frequency:12.2f} {1 / r.frequency:12.4e} {r.damping_ratio:8.4f}"
              f" {100 * r.participation:27.3f}% {r.effective_mass:15.4e}")
    return 0


def run_draw(args) -> int:
    output_file("-o", args.output, (".png",))
    model = _model(args)
    u = None
    scale = 1.0
    title = model.spec.name
    if args.force is not None:
        f, _ = _forces(model, args.force)
        u = static_response(model, f).u
        extent = np.ptp(np.vstack([b.outline for b in model.spec.bodies]), axis=0).max()
        motion = max(np.abs(v @ u)[:2].max() for v in model.outputs.values())
        motion = max(motion, max(np.abs(v @ u)[:2].max() for v in model.body_dofs.values()))
        scale = args.scale if args.scale is not None else (0.05 * extent / motion
                                                           if motion > 0 else 1.0)
        if not math.isfinite(scale) or scale <= 0:
            raise InputError([f"--scale: must be a finite number > 0, got {args.scale}"])
        title = (f"{model.spec.name}: " + ", ".join(f"{a} = {v:g} N" for a, v in
                                                    zip(model.actuator_names, f))
                 + f", displacements x {scale:.3g}")
    from ..mechanism.draw import draw_mechanism
    draw_mechanism(model, args.output, u=u, scale=scale, title=title)
    print(f"wrote {args.output}")
    return 0


def run_export(args) -> int:
    output_file("-o", args.output, (".npz",))
    model = _model(args)
    out_names, out_rows = [], []
    for k, v in model.outputs.items():
        for i, a in enumerate(("x", "y", "theta")):
            out_names.append(f"{k}.{a}")
            out_rows.append(v[i])
    for h in model.hinges:
        for i, a in enumerate(("x", "y", "theta")):
            out_names.append(f"{h.name}.deflection.{a}")
            out_rows.append(h.deflection[i])
    np.savez(args.output, M=model.M, K=model.K, B=model.B, input_matrix=model.input_matrix,
             output_matrix=np.array(out_rows), dof_names=np.array(model.dof_names),
             input_names=np.array(model.actuator_names), output_names=np.array(out_names),
             force_limits=model.force_limits, frequencies=model.frequencies,
             modes=model.modes, damping_ratios=model.damping_ratios,
             damping=json.dumps(model.damping_info), mechanism=model.spec.source_text,
             units=json.dumps({"M": "kg, kg m^2", "K": "N/m, N/rad, N m/rad",
                               "B": "N s/m, N m s/rad", "input_matrix": "N/N, N m/N",
                               "output_matrix": "m/m, rad/rad", "frequencies": "Hz"}))
    print(f"wrote {args.output}: {model.ndof} dofs, {len(model.actuator_names)} input(s), "
          f"{len(out_names)} outputs")
    return 0
