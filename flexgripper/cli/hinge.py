"""``flexgripper hinge TYPE``: compliance, stiffness, load range and segments of one hinge."""

from __future__ import annotations

import argparse
import math

import numpy as np

from ..errors import InputError
from ..hinge import METHODS, PROFILE_PARAMETERS, hinge_model, make_profile
from ..hinge.compare import ENTRIES, entry_errors, table1
from ..materials import MATERIALS, material
from ..progress import Progress
from ..validate import MAX_SEGMENTS
from .jsonout import print_json

HELP = "compliance of one flexure hinge (paper eq. 2), its load range and segments"

DESCRIPTION = """\
Compliance matrix of one flexure hinge: the free-end centre's (ux, uy, theta_z) per unit
(Fx, Fy, Mz) relative to the fixed end (paper eq. 2), the stiffness matrix, the loads that
bring it to its yield strength, and its segments (paper eq. 3-4).

Geometry by type (all in m):
  right_circular   --radius --thickness               (length 2 radius)
  corner_filleted  --length --radius --thickness      (length includes both fillets)
  elliptical       --semi-axis-x --semi-axis-y --thickness
  parabolic        --length --thickness --end-thickness
  leaf             --length --thickness
  tabulated        --table FILE  (two columns x, t [m]; x from 0 to the hinge length)

Methods: default (2-D FEM on a fast graded mesh, within a few 0.1 % of the converged FEM,
cached), fem (converged reference, Richardson-extrapolated, shows its convergence),
integrated (Timoshenko beam integrals), closed_form (Lobontiu's closed forms).
Plane stress is the default: linear bending of a bar gives E I whatever its width (the
anticlastic curvature is free); use --plane strain for a hinge whose width is held.
"""


def add_parser(sub) -> None:
    p = sub.add_parser("hinge", help=HELP, description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("type", choices=list(PROFILE_PARAMETERS) + ["tabulated"],
                   metavar="TYPE", help="hinge type: " + ", ".join(PROFILE_PARAMETERS)
                   + ", tabulated")
    g = p.add_argument_group("geometry [m]")
    g.add_argument("--radius", type=float, help="notch or fillet radius r")
    g.add_argument("--thickness", type=float, help="minimum (neck) thickness t")
    g.add_argument("--length", type=float, help="hinge length l")
    g.add_argument("--semi-axis-x", type=float, help="ellipse semi-axis along the hinge")
    g.add_argument("--semi-axis-y", type=float, help="ellipse semi-axis across (notch depth)")
    g.add_argument("--end-thickness", type=float, help="parabolic hinge: thickness at the ends")
    g.add_argument("--table", metavar="FILE", help="tabulated profile: file of x, t rows [m]")
    g.add_argument("--width", type=float, default=0.5e-3,
                   help="out-of-plane width w (plate thickness) [m] (default 0.5e-3, the "
                        "paper's plate)")
    m = p.add_argument_group("material")
    m.add_argument("--material", default="aluminium",
                   help=f"named material ({', '.join(MATERIALS)}; default aluminium, the "
                        f"paper's) or a new name with all four values below")
    m.add_argument("--youngs-modulus", type=float, help="E [Pa]")
    m.add_argument("--poisson-ratio", type=float, help="nu [-]")
    m.add_argument("--density", type=float, help="rho [kg/m^3]")
    m.add_argument("--yield-strength", type=float, help="sigma_y [Pa]")
    p.add_argument("--plane", choices=("stress", "strain"), default="stress",
                   help="2-D model (default stress, see above)")
    p.add_argument("--method", choices=METHODS, default="default",
                   help="compliance model (default: default)")
    p.add_argument("--segments", type=int, default=0, metavar="N",
                   help="also cut the hinge into N segments and list them")
    p.add_argument("--compare", action="store_true",
                   help="the paper's Table 1 for this hinge: every model against the "
                        "converged FEM, beside the paper's errors")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(run=run)


def _read_table(path: str):
    try:
        data = np.loadtxt(path, delimiter=None if not path.endswith(".csv") else ",",
                          ndmin=2, comments="#")
    except (OSError, ValueError) as exc:
        raise InputError([f"--table {path}: cannot read two columns x, t: {exc}"]) from None
    if data.shape[1] != 2:
        raise InputError([f"--table {path}: needs two columns x, t [m], found {data.shape[1]}"])
    return data[:, 0], data[:, 1]


def profile_from_args(args):
    if args.type == "tabulated":
        if not args.table:
            raise InputError(["--table: a tabulated hinge needs a file of x, t rows"])
        x, t = _read_table(args.table)
        return make_profile("tabulated", x=x, t=t)
    given = {name: getattr(args, name) for name in
             ("radius", "thickness", "length", "semi_axis_x", "semi_axis_y", "end_thickness")
             if getattr(args, name) is not None}
    return make_profile(args.type, **given)


def material_from_args(args):
    return material(args.material, youngs_modulus=args.youngs_modulus,
                    poisson_ratio=args.poisson_ratio, density=args.density,
                    yield_strength=args.yield_strength)


def _fmt(v: float) -> str:
    return f"{v: .4e}"


def _matrix_text(A, rows, cols, units) -> list[str]:
    out = ["          " + "".join(f"{c:>24s}" for c in cols)]
    for i, r in enumerate(rows):
        out.append(f"  {r:8s}" + "".join(f"{_fmt(A[i, j]) + ' ' + units[i][j]:>24s}"
                                         for j in range(3)))
    return out


C_UNITS = [["m/N", "m/N", "m/(N m)"], ["m/N", "m/N", "m/(N m)"],
           ["rad/N", "rad/N", "rad/(N m)"]]
K_UNITS = [["N/m", "N/m", "N/rad"], ["N/m", "N/m", "N/rad"], ["N", "N", "N m/rad"]]


def model_summary(h) -> dict:
    allowed = h.allowed_loads()
    kt_b, kt_a = h.stress_concentration()
    out = {
        "profile": {"type": h.profile.kind, **dict(h.profile.params),
                    "length": h.profile.length, "min_thickness": h.profile.min_thickness},
        "width": h.width,
        "material": {"name": h.material.name, "youngs_modulus": h.material.youngs_modulus,
                     "poisson_ratio": h.material.poisson_ratio,
                     "density": h.material.density,
                     "yield_strength": h.material.yield_strength},
        "plane": h.plane,
        "method": h.method,
        "compliance": h.compliance.tolist(),
        "stiffness": h.stiffness.tolist(),
        "units": {"compliance": C_UNITS, "stiffness": K_UNITS,
                  "rows": ["ux", "uy", "theta_z"], "columns": ["Fx", "Fy", "Mz"]},
        "mass": h.mass,
        "stress_source": h.stress_source,
        "stress_concentration": {"bending": kt_b, "axial": kt_a},
        "allowed_loads": {"Fx": allowed[0], "Fy": allowed[1], "Mz": allowed[2],
                          "basis": "each alone brings the peak stress to the yield "
                                   "strength"},
        "deflection_at_allowed": {
            "ux_at_Fx": float(h.compliance[0, 0] * allowed[0]),
            "uy_at_Fy": float(h.compliance[1, 1] * allowed[1]),
            "theta_at_Mz": float(h.compliance[2, 2] * allowed[2])},
    }
    if h.fem is not None and hasattr(h.fem, "history"):
        out["fem_convergence"] = [
            {"layers": s.layers, "elements": s.elements, "dofs": s.dofs,
             **{name: float(s.compliance[i, j]) for (i, j), name in ENTRIES}}
            for s in h.fem.history]
        out["fem_extrapolated_change"] = float(max(h.fem.change[i, j] for (i, j), _ in ENTRIES))
    elif h.fem is not None:
        out["fem_mesh"] = {"layers": h.fem.layers, "elements": h.fem.elements,
                           "dofs": h.fem.dofs}
    return out


def _segments_summary(seg) -> list:
    return [{"x0": float(seg.x_bounds[k]), "x1": float(seg.x_bounds[k + 1]),
             "mass": float(seg.mass[k]), "centroid_x": float(seg.centroid[k]),
             "inertia": float(seg.inertia[k]), "compliance": seg.compliance[k].tolist()}
            for k in range(seg.count)]


def run(args) -> int:
    prof = profile_from_args(args)
    mat = material_from_args(args)
    if not 0 <= args.segments <= MAX_SEGMENTS:
        raise InputError([f"--segments: must be from 0 to {MAX_SEGMENTS} (the dynamics "
                          f"converge by 4-8), got {args.segments}"])
    with Progress("FEM reference", 1) as bar:
        h = hinge_model(prof, args.width, mat, args.method, args.plane,
                        progress=bar if args.method == "fem" else None)
        compare = None
        if args.compare:
            ref = h if args.method == "fem" else None
            compare = table1(prof, args.width, mat, args.plane, reference=ref, progress=bar)
    seg = h.segments(args.segments) if args.segments else None
    summary = model_summary(h)
    if seg is not None:
        summary["segments"] = _segments_summary(seg)
    if compare is not None:
        rows, models, ref, half = compare
        summary["compare"] = {
            "reference": model_summary(ref),
            "loads": {"Fx": half[0], "Fy": half[1], "Mz": half[2]},
            "entry_errors_percent": {m: entry_errors(mod, ref) for m, mod in models.items()},
            "table1": [{"case": r.case, "deformation": r.deformation, "load": r.load.tolist(),
                        "fem": r.reference, "values": r.values, "error_percent": r.errors,
                        "paper_error_percent": r.paper_error} for r in rows]}
    if args.json:
        print_json(summary)
        return 0
    print("\n".join(_text(h, summary, seg, compare)))
    return 0


def _text(h, s, seg, compare) -> list[str]:
    p = h.profile
    mat = h.material
    lines = [f"{p.describe()}, length {p.length:.6g} m, width {h.width:.6g} m",
             f"material {mat.name}: E {mat.youngs_modulus:.4g} Pa, nu {mat.poisson_ratio:g}, "
             f"rho {mat.density:g} kg/m^3, yield {mat.yield_strength:.4g} Pa; plane {h.plane}",
             f"method {h.method}" + (f" (2-D FEM, {h.fem.layers} layers, {h.fem.elements} "
                                     f"quadratic elements)" if "fem_mesh" in s else ""),
             "", "compliance C (eq. 2): (ux, uy, theta_z) per (Fx, Fy, Mz)"]
    rows, cols = ("ux", "uy", "theta_z"), ("Fx", "Fy", "Mz")
    lines += _matrix_text(h.compliance, rows, cols, C_UNITS)
    lines += ["", "stiffness K = C^-1"]
    lines += _matrix_text(h.stiffness, cols, rows, K_UNITS)
    a = s["allowed_loads"]
    d = s["deflection_at_allowed"]
    kt = s["stress_concentration"]
    lines += ["", f"allowed load range (peak stress = yield {mat.yield_strength:.4g} Pa; "
                  f"{h.stress_source}; Kt bending {kt['bending']:.3f}, axial {kt['axial']:.3f}):",
              f"  |Fx| <= {a['Fx']:.4e} N      (ux = {d['ux_at_Fx']:.4e} m)",
              f"  |Fy| <= {a['Fy']:.4e} N      (uy = {d['uy_at_Fy']:.4e} m)",
              f"  |Mz| <= {a['Mz']:.4e} N m    (theta_z = {d['theta_at_Mz']:.4e} rad = "
              f"{math.degrees(d['theta_at_Mz']):.3f} deg)",
              f"mass {s['mass']:.4e} kg"]
    if "fem_convergence" in s:
        lines += ["", "FEM convergence (each level halves every element):",
                  f"  {'layers':>6s} {'elements':>9s} {'dofs':>8s}"
                  + "".join(f"{n:>14s}" for _, n in ENTRIES)]
        for row in s["fem_convergence"]:
            lines.append(f"  {row['layers']:6d} {row['elements']:9d} {row['dofs']:8d}"
                         + "".join(f"{row[n]:14.6e}" for _, n in ENTRIES))
        lines.append("  extrapolated " + " " * 12 + "".join(f"{h.compliance[i, j]:14.6e}"
                                                          for (i, j), _ in ENTRIES)
                     + f"   (finest within {100 * s['fem_extrapolated_change']:.3f} %)")
    if seg is not None:
        lines += ["", f"{seg.count} segments (eq. 3-4); compliance of each end relative to its "
                      "start:",
                  f"  {'x0 [m]':>11s} {'x1 [m]':>11s} {'mass [kg]':>11s} {'I_z [kg m^2]':>12s}"
                  f" {'C_xFx':>11s} {'C_yFy':>11s} {'C_yMz':>11s} {'C_thMz':>11s}"]
        for k in range(seg.count):
            c = seg.compliance[k]
            lines.append(f"  {seg.x_bounds[k]:11.4e} {seg.x_bounds[k + 1]:11.4e} "
                         f"{seg.mass[k]:11.4e} {seg.inertia[k]:12.4e} {c[0, 0]:11.4e} "
                         f"{c[1, 1]:11.4e} {c[1, 2]:11.4e} {c[2, 2]:11.4e}")
    if compare is not None:
        rows_, models, ref, half = compare
        names = list(models)
        lines += ["", "Table 1 (paper section 3.2) for this hinge: Err% = (|u_model| - |u_FEM|)"
                      " / (0.01 |u_FEM|)  (paper eq. 9)",
                  f"  reference: converged 2-D FEM, plane {h.plane} (finest mesh within "
                  f"{100 * float(max(ref.fem.change[i, j] for (i, j), _ in ENTRIES)):.3f} % of "
                  f"the extrapolation)",
                  f"  loads: half of each one's elastic limit: Fx {half[0]:.4e} N, Fy "
                  f"{half[1]:.4e} N, Mz {half[2]:.4e} N m", "",
                  f"  {'load':7s} {'def.':8s} {'FEM':>12s}" + "".join(f"{n:>13s}" for n in names)
                  + f"{'paper (SimMech.)':>18s}"]
        for r in rows_:
            lines.append(f"  {r.case:7s} {r.deformation:8s} {r.reference:12.4e}"
                         + "".join(f"{r.errors[n]:+12.2f}%" for n in names)
                         + f"{r.paper_error:+17.2f}%")
        lines += ["", "  error of every nonzero entry against the FEM [%]:",
                  f"  {'':12s}" + "".join(f"{n:>13s}" for _, n in ENTRIES)]
        for n, mod in models.items():
            e = entry_errors(mod, ref)
            lines.append(f"  {n:12s}" + "".join(f"{e[name]:+12.3f}%" for _, name in ENTRIES))
    return lines
