"""Mechanism description: one YAML file fully defines one device (SI units throughout).

Loading validates everything and reports every problem at once, each with its path in the
file (``hinges[3].thickness: must be > 0``, ``actuators[0].body: no body named "lever_l"``).

File layout (see config/gripper.yaml and config/fourbar.yaml)::

    name: paper_gripper
    material: aluminium                # a name, or a mapping (name, youngs_modulus, ...)
    plate_thickness: 0.5e-3            # out-of-plane width of every part [m]
    plane: stress                      # 2-D model of the hinges: stress | strain
    hinge_method: default              # default | fem | integrated | closed_form
    segments: 4                        # per hinge, unless a hinge says otherwise
    mass_model: consistent             # consistent | lumped segment masses
    bodies:
      - name: base
        grounded: true
        outline: [[x, y], ...]         # polygon [m]; mass, centroid, inertia follow
        # mass: ..., centroid: [x, y], inertia: ...   (body_model rigid: overrides, kg, m,
        #                                            kg m^2; an elastic body's are its FEM's)
    hinges:
      - name: pivot_r
        type: right_circular           # and its geometry: radius, thickness, ...
        radius: 0.5e-3
        thickness: 0.05e-3
        position: [x, y]               # centre of the hinge [m]
        direction: [0, 1]              # from bodies[0] to bodies[1]
        bodies: [base, lever_r]
    actuators:
      - name: piezo
        body: shuttle                  # where the force acts
        point: [x, y]
        direction: [0, 1]
        reaction_body: base            # optional: where the reaction goes
        force_limits: [0.0, 1.0]       # [N]
        # or a piezo stack in series, driven in volts (flexgripper.piezo.stack):
        # stack: {stiffness: 50e6, stroke_per_volt: 65e-9, voltage_limits: [0, 100]}
    outputs:
      - {name: C, body: lever_r, point: [x, y]}
    controlled_output: {name: C, axis: x}
    damping: {model: rayleigh, ratios: [0.01, 0.01], modes: [1, 2]}
    body_model: elastic                # each body a FEM of its outline (default) | rigid
    body_modes_below: 80e3             # fixed-interface body modes kept [Hz]
    jaws:                              # optional: faces an object can touch (jaws.py)
      - {name: jaw_r, output: C, face: [[x0, y0], [x1, y1]]}
    driver: {dac_bits: 16, latency: 0.0}  # optional: flexgripper.actuation
    sensors:                           # optional: flexgripper.sensing.spec (defaults there)
      displacement: {noise_density: 0.16e-9, bandwidth: 5000.0, adc_bits: 16}
      strain_gauges: [{hinge: pivot_r, bridge: half}]
      # a grounded elastic body is clamped along its longest free edge, or
      # bodies[i].clamp: [[x0, y0], [x1, y1]] (a piece of one of its edges)
      # damping: or {model: rayleigh, ratios: [...], frequencies: [f1, f2]} [Hz]
      # or {model: modal, ratios: 0.01}  (one value for all modes, or a list per mode)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..actuation import parse_driver
from ..errors import InputError, Problems
from ..hinge.model import METHODS
from ..hinge.profiles import PROFILE_PARAMETERS, make_profile
from ..materials import Material, material as make_material
from ..sensing.spec import parse_sensors
from ..validate import MAX_SEGMENTS, number, read_yaml, shown
from .faces import check_faces
from .fields import entries, kind, listed, rigid_only, vec, within_reach
from .jaws import parse_jaws
from .geometry import distance_to_polygon, polygon_properties
from .spec import (AXES, BODY_MODES_BELOW, MAX_BODY_MODES_BELOW, MAX_DAMPING_RATIO,
                   PLATE_THICKNESS_RANGE, RAYLEIGH_FREQUENCY_RANGE, ActuatorSpec, BodySpec,
                   DampingSpec, HingeSpec, MechanismSpec, OutputSpec)

__all__ = ["BodySpec", "HingeSpec", "ActuatorSpec", "OutputSpec", "DampingSpec",
           "MechanismSpec", "AXES", "load_mechanism", "parse_mechanism"]


_TOP_KEYS = {"name", "description", "material", "plate_thickness", "plane", "hinge_method",
             "segments", "mass_model", "bodies", "hinges", "actuators", "outputs",
             "controlled_output", "damping", "body_model", "body_modes_below", "jaws",
             "sensors", "driver"}


_num = number


def _within(p: Problems, path: str, value, lo: float, hi: float, what: str, unit: str = "",
            note: str = "", positive: bool = False):
    """``value`` as a number from ``lo`` to ``hi`` [``unit``], or None with the problem added
    under ``path`` (``what`` it must be, and a ``note`` on why)."""
    v = _num(p, path, value, positive=positive, nonneg=not positive)
    if v is not None and not lo <= v <= hi:
        p.add(path, f"must be {what} from {lo:g} to {hi:g}{unit}, got {v:g}"
                    + (f" ({note})" if note else ""))
        return None
    return v


def _text(p: Problems, path: str, value, empty: bool = False):
    """``value`` as text: a string (not empty, unless ``empty``) or a number (name: 2024);
    null is empty text where ``empty``; else None with the problem, told by its type
    (``kind``: an alias-expanded list is never printed)."""
    if value is None and empty:
        return ""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = str(value)
    if isinstance(value, str) and (empty or value.strip()):
        return value
    p.add(path, f"must be a {'string' if empty else 'non-empty string'}, got {kind(value)}")
    return None


def _material(p: Problems, value) -> Material | None:
    try:
        if value is None:
            return make_material("aluminium")
        if isinstance(value, str):
            return make_material(value)
        if isinstance(value, dict):
            v = dict(value)
            name = v.pop("name", "custom")
            props = {"youngs_modulus", "poisson_ratio", "density", "yield_strength",
                     "thermal_expansion"}
            unknown = {k for k in v if not (isinstance(k, str) and k in props)}
            for k in sorted(map(str, unknown)):
                p.add(f"material.{k}", "is not a material property")
            return make_material(name, **{k: v[k] for k in v if k not in unknown})
        p.add("material", f"must be a name or a mapping, got {shown(value)}")
    except InputError as exc:
        for item in exc.problems:
            p.add("material", item)
    return None


def _bodies(p: Problems, items: list, density: float | None, width: float | None,
            elastic: bool):
    out = []
    for path, b, name in entries(p, "bodies", items, ("name", "grounded", "outline", "mass",
                                                      "centroid", "inertia", "clamp"),
                                 unknown="is not a body field"):
        grounded = b.get("grounded", False)
        if not isinstance(grounded, bool):
            p.add(f"{path}.grounded", f"must be true or false, got {shown(grounded)}")
            grounded = False
        outline = None
        try:
            outline = np.asarray(b.get("outline"), dtype=float)
        except (TypeError, ValueError, OverflowError):
            p.add(f"{path}.outline", "must be a list of [x, y] points [m]")
        if outline is not None:
            if outline.ndim != 2 or outline.shape[1] != 2 or outline.shape[0] < 3:
                p.add(f"{path}.outline", "must be a list of at least 3 [x, y] points [m]")
                outline = None
            elif not np.all(np.isfinite(outline)):
                p.add(f"{path}.outline", "must be finite")
                outline = None
            elif not within_reach(p, f"{path}.outline", outline):
                outline = None
        area, centroid, J = (0.0, np.zeros(2), 0.0)
        if outline is not None:
            area, centroid, J = polygon_properties(outline)
            if area <= 0 or J <= 0:
                p.add(f"{path}.outline", "encloses no area (points collinear or repeated)")
        if elastic:
            b = rigid_only(p, path, b)
        mass = _num(p, f"{path}.mass", b.get("mass"), positive=True, required=False)
        inertia = _num(p, f"{path}.inertia", b.get("inertia"), positive=True, required=False)
        cen = vec(p, f"{path}.centroid", b["centroid"]) if "centroid" in b else None
        clamp = _clamp(p, f"{path}.clamp", b.get("clamp"), grounded)
        if name is None or outline is None:
            continue
        rho_w = (density or 0.0) * (width or 0.0)
        out.append(BodySpec(name, outline, grounded,
                            mass if mass is not None else rho_w * area,
                            cen if cen is not None else centroid,
                            inertia if inertia is not None else rho_w * J, clamp))
    return out


def _clamp(p: Problems, path: str, value, grounded: bool):
    """A grounded body's clamp: two points [[x0, y0], [x1, y1]] [m] on one of its edges."""
    if value is None:
        return None
    if not grounded:
        p.add(path, "only a grounded body is clamped")
        return None
    if not (isinstance(value, list) and len(value) == 2):
        p.add(path, f"must be two points [[x0, y0], [x1, y1]] [m], got {shown(value)}")
        return None
    ends = [vec(p, f"{path}[{k}]", v) for k, v in enumerate(value)]
    if any(e is None for e in ends):
        return None
    if np.array_equal(ends[0], ends[1]):
        p.add(path, "its two points are the same")
        return None
    return np.array(ends)


def _body_model(p: Problems, data: dict):
    """(body_model, body_modes_below [Hz]) of the file; elastic unless it says rigid."""
    model = data.get("body_model", "elastic")
    if model not in ("rigid", "elastic"):
        p.add("body_model", f"must be elastic (each body a FEM of its outline) or rigid (the "
                            f"bodies as rigid plates), got {shown(model)}")
        model = "rigid"
    cut = _within(p, "body_modes_below", data.get("body_modes_below", BODY_MODES_BELOW), 0.0,
                  MAX_BODY_MODES_BELOW, "a frequency", " Hz", "the elastic bodies' modes kept: "
                  "far above the band simulated they add dofs, not accuracy", positive=True)
    return model, cut if cut is not None else BODY_MODES_BELOW


def _hinges(p: Problems, items: list, bodies: dict, default_segments: int):
    out = []
    for path, h, name in entries(p, "hinges", items):
        kind = h.get("type")
        if not isinstance(kind, str) or (kind not in PROFILE_PARAMETERS
                                         and kind != "tabulated"):
            p.add(f"{path}.type", f"must be one of {', '.join(PROFILE_PARAMETERS)}, tabulated; "
                                  f"got {shown(kind)}")
            continue
        geometry = {k: h[k] for k in h if k not in
                    ("name", "type", "position", "direction", "bodies", "segments")}
        profile = None
        try:
            if kind == "tabulated":
                table = geometry.pop("table", None)
                for k in sorted(geometry):
                    p.add(f"{path}.{k}", "is not a field of a tabulated hinge (it takes table)")
                if not isinstance(table, list):
                    p.add(f"{path}.table", "must be a list of [x, t] rows [m]")
                else:
                    arr = np.asarray(table, dtype=float)
                    if arr.ndim != 2 or arr.shape[1] != 2:
                        p.add(f"{path}.table", "must be a list of [x, t] rows [m]")
                    else:
                        profile = make_profile("tabulated", x=arr[:, 0], t=arr[:, 1])
            else:
                profile = make_profile(kind, **geometry)
        except InputError as exc:
            for item in exc.problems:
                field, sep, message = item.partition(":")
                if sep:
                    p.add(f"{path}.{field}", message.strip())
                else:
                    p.add(path, item)
        except (TypeError, ValueError, OverflowError) as exc:
            p.add(path, f"bad geometry: {exc}")
        position = vec(p, f"{path}.position", h.get("position"))
        direction = vec(p, f"{path}.direction", h.get("direction"), unit=True)
        pair = h.get("bodies")
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(b, str) for b in pair)):
            p.add(f"{path}.bodies", f"must name two bodies [first, second], got {shown(pair)}")
            pair = None
        else:
            for k, b in enumerate(pair):
                if b not in bodies:
                    p.add(f"{path}.bodies[{k}]", f"no body named {shown(b)}")
                    pair = None
            if pair is not None and pair[0] == pair[1]:
                p.add(f"{path}.bodies", f"joins {pair[0]!r} to itself")
                pair = None
        seg = h.get("segments", default_segments)
        if isinstance(seg, bool) or not isinstance(seg, int) or not 1 <= seg <= MAX_SEGMENTS:
            p.add(f"{path}.segments", f"must be a whole number from 1 to {MAX_SEGMENTS}, got "
                                      f"{shown(seg)}")
            seg = None
        if any(v is None for v in (name, profile, position, direction, pair, seg)):
            continue
        spec = HingeSpec(name, profile, position, direction, tuple(pair), seg)
        tol = max(0.02 * profile.length, 1e-6)
        for k, (end, label) in enumerate(((spec.start, "start"), (spec.end, "end"))):
            d = distance_to_polygon(end, bodies[pair[k]].outline)
            if d > tol:
                p.add(f"{path}.position",
                      f"the hinge's {label} ({end[0]:.6g}, {end[1]:.6g}) m does not touch body "
                      f"{pair[k]!r} (it is {d:.3g} m away; the hinge is {profile.length:.6g} m "
                      f"long along ({direction[0]:.6g}, {direction[1]:.6g}))")
        out.append(spec)
    return out


def _points(p: Problems, items: list, bodies: dict, kind: str):
    out = []
    for path, a, name in entries(p, kind, items):
        body = a.get("body")
        if not (isinstance(body, str) and body in bodies):
            p.add(f"{path}.body", f"no body named {shown(body)}")
            body = None
        point = vec(p, f"{path}.point", a.get("point"))
        if any(v is None for v in (name, body, point)):
            continue
        if kind == "outputs":
            for k in sorted(set(map(str, a)) - {"name", "body", "point"}):
                p.add(f"{path}.{k}", "is not an output field")
            out.append(OutputSpec(name, body, point))
            continue
        for k in sorted(set(map(str, a)) - {"name", "body", "point", "direction", "force_limits",
                                  "reaction_body", "stack"}):
            p.add(f"{path}.{k}", "is not an actuator field")
        direction = vec(p, f"{path}.direction", a.get("direction"), unit=True)
        lim = a.get("force_limits")
        fmin = fmax = None
        stack = _stack(p, path, a)
        if stack is not None:
            fmin, fmax = stack.voltage_min, stack.voltage_max
        elif a.get("stack") is not None:   # (a stack with problems, named already)
            continue
        elif not (isinstance(lim, list) and len(lim) == 2):
            p.add(f"{path}.force_limits", f"must be [min, max] in N, got {shown(lim)}")
        else:
            fmin = _num(p, f"{path}.force_limits[0]", lim[0])
            fmax = _num(p, f"{path}.force_limits[1]", lim[1])
            if fmin is not None and fmax is not None and not fmin < fmax:
                p.add(f"{path}.force_limits", f"min must be below max, got {shown(lim)}")
                fmin = None
        reaction = a.get("reaction_body")
        if reaction is not None and not (isinstance(reaction, str) and reaction in bodies):
            p.add(f"{path}.reaction_body", f"no body named {shown(reaction)}")
            reaction = None
        if bodies[body].grounded:
            p.add(f"{path}.body", f"{body!r} is grounded: a force on it moves nothing")
        if any(v is None for v in (direction, fmin, fmax)):
            continue
        out.append(ActuatorSpec(name, body, point, direction, fmin, fmax, reaction, stack))
    if kind == "actuators" and len({a.stack is None for a in out}) > 1:
        p.add("actuators", "either every actuator is a piezo stack (driven in volts on "
                           "voltage_command) or none is (forces on force_command)")
    return out


def _stack(p: Problems, path: str, a: dict):
    """A stack actuator's ``stack:`` (its limits are voltages: force_limits is refused)."""
    from ..piezo import parse_stack

    if a.get("stack") is None:            # (stack: null is no stack)
        return None
    if "force_limits" in a:
        p.add(f"{path}.force_limits", "a piezo stack is driven in volts: give "
                                      "stack.voltage_limits instead")
    return parse_stack(p, f"{path}.stack", a["stack"])


def _damping(p: Problems, d) -> DampingSpec | None:
    if d is None:
        return DampingSpec("rayleigh", (0.01, 0.01), None, (1, 2))
    if not isinstance(d, dict):
        p.add("damping", "must be a mapping")
        return None
    model = d.get("model", "rayleigh")
    ratios = d.get("ratios", 0.01)
    rs = ratios if isinstance(ratios, list) else [ratios]
    if not rs:
        p.add("damping.ratios", "must be a ratio, or a list of at least one")
        return None
    vals = [_within(p, f"damping.ratios[{i}]", r, 0.0, MAX_DAMPING_RATIO, "a damping ratio",
                    note="1 is critical damping; a flexure's is about 0.01")
            for i, r in enumerate(rs)]
    if any(v is None for v in vals):
        return None
    for k in sorted(set(map(str, d)) - {"model", "ratios", "frequencies", "modes"}):
        p.add(f"damping.{k}", "is not a damping field")
    if model == "modal":
        return DampingSpec("modal", tuple(vals))
    if model != "rayleigh":
        p.add("damping.model", f"must be rayleigh or modal, got {shown(model)}")
        return None
    if len(vals) != 2:
        p.add("damping.ratios", f"Rayleigh damping takes two ratios (eq. 6), got {len(vals)}")
        return None
    if "frequencies" in d:
        f = d["frequencies"]
        if not (isinstance(f, list) and len(f) == 2):
            p.add("damping.frequencies", f"must be two frequencies [Hz], got {shown(f)}")
            return None
        fs = [_within(p, f"damping.frequencies[{i}]", v, *RAYLEIGH_FREQUENCY_RANGE,
                      "a frequency", " Hz", positive=True) for i, v in enumerate(f)]
        if any(v is None for v in fs):
            return None
        if abs(fs[0] - fs[1]) <= 1e-6 * max(fs):      # (closer: alpha, beta ill-conditioned)
            p.add("damping.frequencies", "must be two different frequencies (by more than "
                                         "1 ppm)")
            return None
        return DampingSpec("rayleigh", tuple(vals), tuple(fs))
    modes = d.get("modes", [1, 2])
    if not (isinstance(modes, list) and len(modes) == 2 and all(
            isinstance(m, int) and not isinstance(m, bool) and m >= 1 for m in modes)
            and modes[0] != modes[1]):
        p.add("damping.modes", f"must be two different mode numbers (1 = first), got "
                               f"{shown(modes)}")
        return None
    return DampingSpec("rayleigh", tuple(vals), None, tuple(modes))


def _connected_to_ground(bodies: list, hinges: list):
    grounded = {b.name for b in bodies if b.grounded}
    reached = set(grounded)
    changed = True
    while changed:
        changed = False
        for h in hinges:
            a, b = h.bodies
            if (a in reached) != (b in reached):
                reached |= {a, b}
                changed = True
    return [b.name for b in bodies if b.name not in reached]


def parse_mechanism(data, source_text: str = "", source_path: str = "") -> MechanismSpec:
    """Validate a mechanism given as parsed YAML (a dict); every problem is reported."""
    where = source_path or "mechanism"
    p = Problems(where)
    if not isinstance(data, dict):
        p.add("", f"must be a mapping of fields at the top level, got {type(data).__name__}")
        p.raise_if_any()
    for k in sorted(set(map(str, data)) - _TOP_KEYS):
        p.add(k, f"is not a mechanism field (fields: {', '.join(sorted(_TOP_KEYS))})")
    name = _text(p, "name", data.get("name", Path(source_path).stem if source_path
                                      else "mechanism"))
    description = _text(p, "description", data.get("description", ""), empty=True)
    mat = _material(p, data.get("material"))
    width = _within(p, "plate_thickness", data.get("plate_thickness"), *PLATE_THICKNESS_RANGE,
                    "a plate thickness", " m", "SI units: 0.5 mm is 5e-4", positive=True)
    plane = data.get("plane", "stress")
    if plane not in ("stress", "strain"):
        p.add("plane", f"must be stress or strain, got {shown(plane)}")
    method = data.get("hinge_method", "default")
    if not isinstance(method, str) or method not in METHODS:
        p.add("hinge_method", f"must be one of {', '.join(METHODS)}, got {shown(method)}")
    mass_model = data.get("mass_model", "consistent")
    if mass_model not in ("consistent", "lumped"):
        p.add("mass_model", f"must be consistent or lumped, got {shown(mass_model)}")
    segments = data.get("segments", 4)
    if isinstance(segments, bool) or not isinstance(segments, int) or not (
            1 <= segments <= MAX_SEGMENTS):
        p.add("segments", f"must be a whole number from 1 to {MAX_SEGMENTS} (the dynamics "
                          f"converge by 4-8), got {shown(segments)}")
        segments = 4
    body_model, modes_below = _body_model(p, data)
    bodies = _bodies(p, listed(p, data, "bodies"), mat.density if mat else None, width,
                     body_model == "elastic")
    by_name = {b.name: b for b in bodies}
    hinges = _hinges(p, listed(p, data, "hinges"), by_name, segments)
    actuators = _points(p, listed(p, data, "actuators"), by_name, "actuators")
    outputs = _points(p, listed(p, data, "outputs"), by_name, "outputs")
    damping = _damping(p, data.get("damping"))
    if body_model == "elastic" and not p:
        check_faces(p, bodies, hinges, actuators)
    if bodies and not any(b.grounded for b in bodies):
        p.add("bodies", "no body is grounded (set grounded: true on the frame)")
    elif bodies and len(hinges) == len(listed(Problems(), data, "hinges", False)):
        for b in _connected_to_ground(bodies, hinges):
            p.add("bodies", f"{b!r} is not connected to a grounded body by hinges")
    if not actuators and not p:
        p.add("actuators", "at least one actuator is needed")
    ctrl = data.get("controlled_output")
    controlled = None
    if ctrl is None:
        if outputs:
            controlled = (outputs[0].name, 0)
    elif not isinstance(ctrl, dict):
        p.add("controlled_output", "must be {name: OUTPUT, axis: x|y|theta}")
    else:
        given = {o.get("name") for o in listed(Problems(), data, "outputs", False)
                 if isinstance(o, dict) and isinstance(o.get("name"), str)}
        if not (isinstance(ctrl.get("name"), str) and ctrl.get("name") in given):
            p.add("controlled_output.name", f"no output named {shown(ctrl.get('name'))}")
        elif not (isinstance(ctrl.get("axis", "x"), str) and ctrl.get("axis", "x") in AXES):
            p.add("controlled_output.axis", f"must be x, y or theta, got {shown(ctrl.get('axis'))}")
        else:
            controlled = (ctrl["name"], AXES.index(ctrl.get("axis", "x")))
    if not outputs and not p:
        p.add("outputs", "at least one output point (point C) is needed")
    jaws = parse_jaws(p, data.get("jaws"), by_name, outputs) if not p else ()
    sensors = parse_sensors(p, data.get("sensors"), [h.name for h in hinges]) if not p else None
    driver = parse_driver(p, data.get("driver"))
    p.raise_if_any()
    return MechanismSpec(name, description, mat, width, plane, method,
                         mass_model, tuple(bodies), tuple(hinges), tuple(actuators),
                         tuple(outputs), damping, controlled, source_text, source_path,
                         body_model, modes_below, jaws, sensors, driver)


def load_mechanism(path) -> MechanismSpec:
    """Read and validate a mechanism YAML file."""
    data, text = read_yaml(path)
    if data is None:
        raise InputError(["the file is empty"], where=str(path))
    return parse_mechanism(data, text, str(path))
