"""``flexgripper run --scenario grasp``: open, place the object, close to a grip force, hold,
pull on it, release — for a glass bead and for a soft cell.

The controller node takes GripperCommand goals (here called in-process, as the action
server calls them): it closes in position control at ``approach_speed``, detects the
contact from its own measurement and command, and holds the grip force. The device's true
contact forces (``contact_<jaw>``) give the metrics; the controller's estimate is compared
with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..contact.law import YIELD_ONSET
from ..errors import InputError
from .jsonout import print_json

__all__ = ["GRASP_OBJECTS", "run_grasp", "print_grasp", "run_scenario"]

#: object -> grip force of its grasp [N]: the bead's lies in what this normally-closed
#: gripper can hold (2.2 mN with the actuator released), the cell's well below its crush
GRASP_OBJECTS = {"bead": 1e-3, "cell": 20e-6}
OPEN_GAP = 0.22e-3               # [m]: 20 um of clearance on the 0.2 mm objects
HOLD, PULL = 0.05, 0.03          # [s]: after the grip has settled (the goal stalled)
DURATION = 0.6                   # [s]
PULL_FRACTION = 0.5              # of the friction limit 2 mu N


@dataclass
class GraspTrace:
    t: list = field(default_factory=list)
    force: list = field(default_factory=list)        # true grip force (mean of the jaws) [N]
    estimate: list = field(default_factory=list)     # the controller's [N]
    reference: list = field(default_factory=list)
    gap: list = field(default_factory=list)
    object_y: list = field(default_factory=list)
    phase: list = field(default_factory=list)


def _schedule(run, obj_name: str, grip: float, trace: GraspTrace, marks: dict):
    """The scenario as a 1 kHz script on the bus: goals and services as time goes on."""
    c, dev = run.controller, run.device
    g = c.grasp
    sim = dev.sim
    state = {"stage": "open"}

    def tick(now):
        t = now * 1e-9
        st = sim.contact_state()
        trace.t.append(t)
        trace.force.append(st.grip_force if st else 0.0)
        trace.estimate.append(g.estimate)
        trace.reference.append(g.f_ref if g.phase == "force" else 0.0)
        trace.gap.append(g.gap(c.y) if c.y is not None else math.nan)
        trace.object_y.append(st.position[1] if st else math.nan)
        trace.phase.append(g.phase)
        stage = state["stage"]
        if stage == "open" and t >= 0.0005:
            c.on_gripper_goal(OPEN_GAP, 0.0)
            state["stage"] = "opening"
        elif stage == "opening" and t >= 0.025:
            ok, text = run.bus.call(run.sim_node.resolve("~/place_object"))
            if not ok:
                raise InputError([text])
            marks["placed"] = t
            state["goal"] = c.on_gripper_goal(0.1e-3, grip)
            state["stage"] = "closing"
        elif stage == "closing":
            if st is not None and "force" not in marks:      # the impact: every touch's
                marks["impact"] = max(marks.get("impact", 0.0), float(max(sim.impact)))
            if g.phase == "force" and "force" not in marks:
                marks["force"] = t
            goal = state["goal"]
            if goal.done:
                if not goal.stalled:
                    raise InputError([f"grasp of the {obj_name}: {goal.message}"])
                marks["stalled"] = t
                run.bus.call(run.sim_node.resolve("~/release_object"))
                state["stage"] = "holding"
        elif stage in ("holding", "pulling") and st is None:
            raise InputError([f"grasp of the {obj_name}: the object left the jaws while "
                              f"{stage} (at t = {t:.4f} s; {sim.slips} passing(s) of the "
                              f"friction limit)"])
        elif stage == "holding" and t >= marks["stalled"] + HOLD:
            limit = 2.0 * sim.cm.obj.friction * grip
            sim.restart_peak_friction()         # the pull's share, not the impact's
            _pull(run, PULL_FRACTION * limit)
            marks["pull"], marks["pull_force"] = t, PULL_FRACTION * limit
            marks["y_before_pull"] = st.position[1]
            state["stage"] = "pulling"
        elif stage == "pulling" and t >= marks["pull"] + PULL:
            marks["slip"] = abs(st.position[1] - marks["y_before_pull"])
            marks["friction_used"] = sim.peak_friction
            _pull(run, 0.0)
            c.on_gripper_goal(OPEN_GAP, 0.0)
            marks["release"] = t
            state["stage"] = "releasing"
    return tick


def _pull(run, fy: float) -> None:
    """A pull on the object along +y [N], on the object_pull topic (so it is recorded)."""
    from .. import msgs

    m = msgs.WrenchStamped()
    m.header.frame_id = "gripper_base"
    m.wrench.force.y = float(fy)
    run.command_node.publish("object_pull", m)


def run_grasp(obj_name: str, grip: float | None = None, record=None, progress=None,
              ideal: bool = False, mechanism=None, sim=None, controller=None,
              overwrite: bool = False, object_text: str | None = None):
    """One grasp of a preset object (or of ``object_text``, an ``object`` parameter, under
    the name ``obj_name``); returns (metrics dict, trace, the standalone run).
    ``ideal``: the exact device (nodes.params.IDEAL_SIM, IDEAL_CONTROLLER); ``mechanism``,
    ``sim`` and ``controller``: the mechanism and the node parameters (default: the
    installed ones; the object, markers and ideal models are set here)."""
    from ..nodes.params import IDEAL_CONTROLLER, IDEAL_SIM
    from ..standalone import Standalone, controller_parameters, sim_parameters

    grip = GRASP_OBJECTS[obj_name] if grip is None else float(grip)
    sp = dict(sim if sim is not None else sim_parameters(), object=object_text or obj_name,
              marker_rate=0.0, **(IDEAL_SIM if ideal else {}))
    cp = dict(controller if controller is not None else controller_parameters(),
              **(IDEAL_CONTROLLER if ideal else {}))
    _check_jaws(mechanism or sp.get("mechanism") or None)   # before a bag is begun
    run = Standalone(mechanism, params=sp, controller=cp, record=record, contact=True,
                     overwrite=overwrite)
    trace, marks = GraspTrace(), {}
    run.bus.timer(int(1e6), _schedule(run, obj_name, grip, trace, marks))
    run.run(DURATION, progress=progress)
    run.close()
    return _metrics(obj_name, grip, trace, marks, run), trace, run


def _objects(args, params) -> list:
    """[(name, ``object`` parameter text or None, grip force [N] or None: the preset's)] to
    grasp: the sim parameters' object when it is not the default bead (a preset, a preset
    changed, or an object of its own), else the --object presets (both by default)."""
    from ..contact.objects import PRESETS, parse_object_text
    from ..nodes.params import SIM_PARAMS
    from ..validate import shown

    text = (params or {}).get("object")
    default = next(p.default for p in SIM_PARAMS if p.name == "object")
    spec = None if text is None else parse_object_text(text, "object")
    if spec is None or _same(spec, parse_object_text(default)):
        return [(name, None, args.grip_force) for name in args.object or ("bead", "cell")]
    if args.object:
        raise InputError([f"--object {' '.join(args.object)}: the sim parameters name the "
                          f"object too (object: {shown(text)}); give it in one place"])
    preset = _preset_of(text)
    if preset is None and args.grip_force is None:
        raise InputError([f"--grip-force: needed to grasp the sim parameters' object "
                          f"{spec.name!r}, which is no preset (bead, cell) with a grip force "
                          "of its own"])
    grip = args.grip_force if args.grip_force is not None else GRASP_OBJECTS[preset]
    if preset is not None and _same(spec, parse_object_text(preset)):
        name = preset
    elif preset is not None and spec.name == PRESETS[preset]["name"]:
        name = f"{preset}_changed"
    else:
        name = spec.name
    return [(name, text, grip)]


def _preset_of(text) -> str | None:
    """The preset an ``object`` parameter is, or starts from (None: an object of its own)."""
    from ..contact.objects import PRESETS
    from ..validate import parse_yaml

    doc = parse_yaml(str(text), "object")
    name = doc.get("preset") if isinstance(doc, dict) else doc
    return name if isinstance(name, str) and name in PRESETS else None


def _same(a, b) -> bool:
    """Whether two objects (ObjectSpec) are the same in every field."""
    from dataclasses import fields

    return all(np.array_equal(x, y) if isinstance(x, np.ndarray) or isinstance(y, np.ndarray)
               else x == y
               for x, y in ((getattr(a, f.name), getattr(b, f.name)) for f in fields(a)))


def _check_jaws(mechanism) -> None:
    """Refuse a mechanism without jaws, naming it."""
    from ..mechanism import load_mechanism
    from ..paths import resolve_mechanism

    try:
        path = resolve_mechanism(mechanism or "gripper")
    except InputError:
        return                            # (a file not found: the run's to name)
    spec = load_mechanism(path)
    if not spec.jaws:
        raise InputError([f"--scenario grasp: the mechanism {spec.name!r} has no jaws to grip "
                          f"with (jaws: in its file)"])


def _metrics(obj_name, grip, trace: GraspTrace, marks: dict, run) -> dict:
    if "force" not in marks or "release" not in marks:
        raise InputError([f"grasp of the {obj_name}: it did not reach the hold in time "
                          f"(stages reached: {', '.join(marks) or 'none'})"])
    t = np.asarray(trace.t)
    F = np.asarray(trace.force)
    est = np.asarray(trace.estimate)
    hold = (t >= marks["force"]) & (t < marks["pull"])
    th, Fh = t[hold], F[hold]
    band = 0.02 * grip
    outside = np.flatnonzero(np.abs(Fh - grip) > band)
    settle = (th[outside[-1]] - marks["force"] + 1e-3) if outside.size else 0.0
    last = (t >= marks["pull"] - 0.01) & (t < marks["pull"])
    settled = hold & (t >= marks["force"] + settle)
    sim = run.device.sim
    st = sim.contact_state()
    return {
        "object": obj_name, "grip_force": grip,
        "impact_peak": marks["impact"],
        "overshoot": max(0.0, float(Fh.max() - grip) / grip),
        "settling": float(settle),
        "steady_error": float(abs(F[last].mean() - grip) / grip),
        "estimate_error_max": float(np.abs(est[hold] - F[hold]).max() / grip),
        "estimate_error_settled": float(np.abs(est[settled] - F[settled]).max() / grip)
        if settled.any() else math.nan,
        "pull": marks["pull_force"], "slip": marks["slip"],
        "friction_used": marks["friction_used"],
        "peak_stress_ratio": float(sim.peak_stress_ratio),
        "jaw_yield_ratio": float(sim.peak_pressure / (YIELD_ONSET * sim.material.yield_strength)),
        "crushed": bool(st.crushed if st else sim.crushed),
        "compression": float(sim.peak_compression),
        "events": int(st.events if st else 0),
        "wall_time": run.wall_time, "duration": float(t[-1]),
        "bag": str(run.bag_path) if run.bag_path else None,
    }


def print_grasp(r: dict) -> None:
    yes = "yes (past yield!)" if r["peak_stress_ratio"] > 1 or r["jaw_yield_ratio"] > 1 else "no"
    print(f"{r['object']}: grip force {r['grip_force'] * 1e3:.4g} mN "
          f"({r['duration'] / r['wall_time']:.3g} x real time, {r['events']} contact events)")
    print(f"  impact peak {r['impact_peak'] * 1e3:.4g} mN, grip-force overshoot "
          f"{100 * r['overshoot']:.2f} %, settling {1e3 * r['settling']:.1f} ms, steady error "
          f"{100 * r['steady_error']:.3f} %")
    settled = r["estimate_error_settled"]
    print("  grip-force estimate (no force sensor): "
          + (f"within {100 * settled:.2f} % of the true force once settled, "
             if math.isfinite(settled) else "(the force did not settle within 2 %) ")
          + f"{100 * r['estimate_error_max']:.1f} % while it rises")
    print(f"  pull {r['pull'] * 1e3:.4g} mN (half the friction limit): slip "
          f"{r['slip'] * 1e9:.3g} nm, friction used {100 * r['friction_used']:.1f} %")
    print(f"  peak hinge stress {r['peak_stress_ratio']:.3f} of yield, contact pressure "
          f"{r['jaw_yield_ratio']:.3f} of the jaws' yield onset; yield: {yes}; crushed: "
          f"{'yes' if r['crushed'] else 'no'} (compression {100 * r['compression']:.2f} %)")


def run_scenario(args, record, check_record, params=None, cparams=None) -> int:
    """``flexgripper run --scenario grasp``: each object's grasp, its report, bag and plot,
    on --mechanism with the run's sim and controller parameters ``params``, ``cparams``."""

    from ..progress import Progress
    from .run_plots import plot_grasp

    if args.grip_force is not None and not (math.isfinite(args.grip_force)
                                            and args.grip_force > 0):
        raise InputError([f"--grip-force: must be a force > 0 [N], got {args.grip_force:g}"])
    results = []
    for name, text, grip in _objects(args, params):
        bag = None if record is None else f"{record}_{name}"
        check_record(bag, args.overwrite)
        with Progress(f"grasp of the {name}", DURATION) as bar:
            r, trace, _ = run_grasp(name, grip, bag, progress=bar,
                                    ideal=args.ideal, mechanism=args.mechanism, sim=params,
                                    controller=cparams, overwrite=args.overwrite,
                                    object_text=text)
        results.append((r, trace))
        if args.json:
            continue
        print_grasp(r)
        if r["bag"]:
            print(f"  recorded to {r['bag']}")
    if args.json:
        print_json([r for r, _ in results])
    plot = args.plot or (f"{record}_grasp.png" if record else None)
    if plot:
        plot_grasp(plot, results)
        if not args.json:
            print(f"wrote {plot}")
    return 0
