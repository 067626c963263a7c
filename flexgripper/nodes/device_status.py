"""The simulated device's diagnostics and description (see
:class:`flexgripper.nodes.device.DeviceNode`)."""

from __future__ import annotations

import math

import numpy as np
import yaml

from .. import __version__
from ..actuation import DriverSpec
from . import diag
from .topics import SIM_NODE

__all__ = ["diagnostics", "description"]


class _BlockDumper(yaml.SafeDumper):
    """Multi-line strings (the mechanism file) as YAML literal blocks: readable as they are
    in ``ros2 topic echo``."""


_BlockDumper.add_representer(str, lambda d, v: d.represent_scalar(
    "tag:yaml.org,2002:str", v, style="|" if "\n" in v else None))


def description(node, mechanism_path: str = "") -> list:
    """``device_description``: the mechanism file, the node's parameters, the sensors' and
    the driver's models, as YAML."""
    msg = node.msgs.String()
    msg.data = yaml.dump({
        "mechanism": node.model.spec.source_text, "mechanism_path": str(mechanism_path),
        "parameters": dict(node.params), "sensors": node.measured.instruments.describe(),
        "driver": (node.model.spec.driver or DriverSpec()).to_dict(),
        "package_version": __version__},
        Dumper=_BlockDumper, sort_keys=False, allow_unicode=True)
    return [("device_description", msg)]


def diagnostics(node, now_ns: int):
    """The device's diagnostic_msgs/DiagnosticArray: stress, actuator, timing, sensors, and
    the contact's while an object is placed (the values are the node's; its timing window
    restarts)."""
    from .device import _Window

    m = node.msgs
    S = m.DiagnosticStatus
    stamp = node.stamp_ns(now_ns)
    o = node.sim.outputs()
    w = node._window
    wall = node.wall_clock()
    sim_dt = node.sim.time - w.sim0
    rtf = sim_dt / (wall - w.wall0) if wall > w.wall0 else math.nan
    node.last_rtf = rtf
    peak = o.max_stress_ratio
    hw = f"flexgripper/{node.model.spec.name}"

    def status(name, level, message, values):
        return diag.status(m, name, level, message, hw, values)

    if node.sim.yielded:
        lvl, msg = S.ERROR, (f"a hinge went past its yield strength (peak "
                             f"{node.sim.peak_stress_ratio:.3f} of yield since reset): "
                             f"outside the linear model's validity")
    elif peak > 0.8:
        lvl, msg = S.WARN, f"stress at {peak:.3f} of yield"
    else:
        lvl, msg = S.OK, f"stress at {peak:.3f} of yield"
    stress = status(f"{SIM_NODE}: {diag.STRESS}", lvl, msg,
                    [(h + diag.STRESS_RATIO, r) for h, r in o.stress_ratio.items()]
                    + [(diag.PEAK_SINCE_RESET, node.sim.peak_stress_ratio),
                       (diag.YIELDED, diag.flag(node.sim.yielded))]
                    + ([(diag.RESETS, float(node.resets))] if node.resets else [])
                    + ([(diag.LAST_RESET, diag.stamp_text(node.reset_after))]
                       if node.reset_after is not None else []))
    act = status(f"{SIM_NODE}: {diag.ACTUATOR}", *_actuator(node, o, S))
    timing = status(f"{SIM_NODE}: {diag.TIMING}",
                    S.WARN if node.overruns or node._late() else S.OK,
                    _timing_message(node, rtf),
                    [(diag.REAL_TIME_FACTOR, rtf), (diag.OVERRUNS, float(node.overruns)),
                     (diag.STEP_MODE, node.params["step_mode"]),
                     (diag.LATE_COMMANDS, float(node._late())),
                     (diag.STALE_COMMANDS, float(node.gate.stale if node.gate else 0)),
                     (diag.STEPS, float(w.steps)),
                     (diag.MEAN_PERIOD, w.dt_sum / w.steps if w.steps else math.nan),
                     (diag.MAX_PERIOD, w.dt_max),
                     (diag.CPU_PER_STEP, w.cpu / w.steps if w.steps else math.nan),
                     (diag.SIMULATED_TIME, node.sim.time)])
    node._window = _Window(wall, node.sim.time)
    statuses = [stress, act, timing, node.measured.status(
        lambda level, text, values: status(f"{SIM_NODE}: {diag.SENSORS}", level, text,
                                           values))]
    if node.added.disturbed:
        statuses.append(status(f"{SIM_NODE}: {diag.DISTURBANCES}", *_disturbances(node, S)))
    if node.grip is not None:
        obj = node.grip.status(lambda part, level, text, values: status(
            f"{SIM_NODE}: {part}", level, text, values))
        statuses += [obj] if obj is not None else []
    return [("diagnostics", diag.array(m, stamp, statuses))]


def _actuator(node, o, S):
    """(level, message, values) of the actuators: force (a stack's on the mechanism), and a
    stack's voltage, effective voltage and overloads."""
    names = node.model.actuator_names
    sat = bool(o.saturated.any())
    limits = "voltage limits" if node.stacks else "force limits"
    over = node.stacks.overloads if node.stacks else 0
    level = S.WARN if sat or node._bad_burst or over else S.OK
    message = (f"saturated at the {limits}" if sat else
               "refusing malformed commands" if node._bad_burst else
               "a piezo stack's force went beyond its limits" if over else "ok")
    forces = o.force                      # the held forces, plus the lag's share of them
    if node.added.lag is not None and not (node.grip is not None and node.sim.placed):
        forces = list(np.add(o.force, node.added.lag.g))
    values = []
    if node.stacks:
        forces = node.stack_forces() if node.values is not None else [0.0] * len(names)
        for a, s in zip(names, node.stacks):
            values += [(a + diag.VOLTAGE, s.voltage), (a + diag.EFFECTIVE_VOLTAGE, s.effective)]
        values.append((diag.STACK_OVERLOADS, float(over)))
    values = [(a + diag.FORCE, float(f)) for a, f in zip(names, forces)] + values
    values += [(a + diag.SATURATED, diag.flag(s)) for a, s in zip(names, o.saturated)]
    values += [(diag.REFUSED_COMMANDS, float(node.refused)),
               (diag.SATURATION_EVENTS, float(node.saturation_events))]
    return level, message, values


def _disturbances(node, S):
    """(level, message, values) of the floor's vibration and the thermal drift."""
    values, parts = [], []
    f = node.added.floor
    if f is not None:
        parts.append(f"floor {node.params['floor']}, {f.rms_acceleration:.3g} m/s^2 RMS")
        values += [(diag.FLOOR_RMS_ACCELERATION, f.rms_acceleration),
                   (diag.FLOOR_PEAK_STRESS_RATIO, f.sim.peak_stress_ratio)]
        if f.floor.note:
            parts.append(f.floor.note)
        if node.grip is not None and node.sim.placed:
            parts.append("the floor's share does not press on the object")
    th = node.added.thermal
    if th is not None:                    # (on the environment's clock, as the samples)
        t = node.added.clock + node.sim.time
        dT = th.temperature(t)
        dx, dy = th.offset(node.point_name, t)
        parts.append(f"temperature {dT:+.3g} K")
        values += [(diag.TEMPERATURE_CHANGE, dT), (diag.THERMAL_OFFSET_X, dx),
                   (diag.THERMAL_OFFSET_Y, dy)]
    return S.OK, "; ".join(parts), values


def _timing_message(node, rtf: float) -> str:
    text = f"real-time factor {rtf:.3g}"
    if node.gate is None:
        return text
    if not node.gate.started:
        return text + "; lockstep: waiting for a first command"
    return text + f"; lockstep, {node.gate.late} late command(s)"
