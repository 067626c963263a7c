"""A recording identified and re-simulated on its uniform grid (``flexgripper analyze
--identify --resimulate``): the model and the engine its run metadata hold, the transfer
function from what the sensor read, and the model driven by the recorded commands as the
device held them (its driver, its stacks, the lag, the floor and the drift it superposed),
with its sensor replayed on the result."""

from __future__ import annotations

import math
from array import array

import numpy as np

from ..errors import InputError
from ..mechanism.description import AXES
from ..nodes.pose import ControlledAxis
from ..recording.description import recorded_parameters

__all__ = ["grid_work", "recorded_model", "recorded_engine"]


def recorded_model(meta: dict | None, where: str = "recording"):
    """(Model or None, note): the mechanism stored in a recording's run metadata."""
    from ..control.recorded import recorded_spec
    from ..mechanism import assemble

    spec, note = recorded_spec(meta, where)
    if spec is None:
        return None, note
    try:
        model = assemble(spec)
    except InputError as exc:
        return None, f"the mechanism in the run metadata does not assemble: {exc}"
    return model, f"{model.spec.name}, from the recording's run metadata"


def _sim_params(meta: dict | None) -> dict:
    """The sim node's parameters a recording's device ran with: the node's defaults under
    those its run metadata hold."""
    from ..nodes.params import SIM_PARAMS

    return {p.name: p.default for p in SIM_PARAMS} | recorded_parameters(meta)


def recorded_engine(model, meta: dict | None):
    """The engine the recording's device ran (its ``full_model`` and ``max_frequency``
    parameters from the run metadata; the node's defaults otherwise), and a note."""
    from ..dynamics import Engine

    params = _sim_params(meta)
    full, fmax = bool(params["full_model"]), float(params["max_frequency"])
    eng = Engine.build(model, full=True) if full else Engine.build(model, max_frequency=fmax)
    src = ("the recording's parameters" if "full_model" in recorded_parameters(meta) else
           "the node's defaults")
    return eng, (f"{'full' if full else f'reduced (modes <= {fmax:g} Hz)'} model, as "
                 f"{src} say")


def grid_work(result, path, model, meta, identify, order, hint, resim) -> None:
    from ..control.compare import compare_with_model
    from ..control.era import frequency_hints, nrmse
    from ..control.era import identify as identify_tf
    from ..control.recorded import load_recording

    topics = result.topics
    if "point_c" not in topics or "force_command" not in topics:
        raise InputError(["--identify/--resimulate need point_c and force_command in the "
                          "recording"], where=str(path))
    data = load_recording(path, force_topic=topics["force_command"],
                          point_topic=topics["point_c"], axis=result.axis.split(".")[1])
    result.extras["data"] = data
    result.notes.extend(_reset_notes(data, result.device.get("resets") or 0))
    if identify:                 # from what the sensor read when it was recorded (as a bench)
        seen = data if "point_c_measured" not in topics else load_recording(
            path, force_topic=topics["force_command"], point_topic=topics["point_c_measured"],
            axis=result.axis.split(".")[1])
        hints, hint_text = frequency_hints(hint, model, data.dt)
        res = identify_tf(seen, order, frequency_hint=hints)
        comp = compare_with_model(res, model) if model is not None else None
        result.identification = {"frequency_hint": hint_text, "result": res.to_dict(),
                                 "comparison": comp.to_dict() if comp is not None else None}
        result.extras["identified"] = res
        result.extras["model"] = model
    if resim:
        if model is None:
            raise InputError(["--resimulate: the recording holds no mechanism in its run "
                              "metadata; give one with --mechanism"], where=str(path))
        eng, eng_note = recorded_engine(model, meta)
        y_model, stress = _resimulated(eng, model, meta, data, result.axis)
        ok = np.isfinite(data.y)
        diff = data.y[ok] - y_model[ok]
        scale = float(np.max(np.abs(data.y[ok]))) if ok.any() else math.nan
        result.resimulation = {
            "engine": eng_note, "samples": int(ok.sum()), "sampling_period": data.dt,
            "rms_difference": float(np.sqrt(np.mean(diff ** 2))) if diff.size else None,
            "max_difference": float(np.max(np.abs(diff))) if diff.size else None,
            "max_difference_of_peak": (float(np.max(np.abs(diff))) / scale
                                       if diff.size and scale > 0 else None),
            "fit_nrmse_percent": nrmse(data.y[ok], y_model[ok]) if diff.size else None,
            "model_peak_stress_ratio": float(np.max(stress)),
            "recorded_peak": scale, "stretches": len(data.stretches())}
        result.extras["resim"] = (data.t, data.y, y_model)
        result.extras["resim_stress"] = stress
        if "point_c_measured" in topics:
            result.resimulation["sensor"] = _replayed_sensor(path, topics, model, meta, data,
                                                             y_model, result.axis)


def _reset_notes(data, resets: int) -> list:
    """What the grid work makes of the device's resets: each starts a stretch from rest;
    those the diagnostics do not place are not followed."""
    from ..control.recorded import unplaced_note

    grid = data.provenance.get("grid", {})
    placed, unplaced = grid.get("resets", len(data.rest_starts)), grid.get("unplaced_resets", 0)
    notes = [unplaced_note(unplaced)] if unplaced else []
    if placed:
        notes.insert(0, f"the device was reset {placed} time(s) during the recording: the "
                        "re-simulation starts again from rest after each, the "
                        "identification takes the longest stretch between them")
    elif resets and not notes:
        notes.append(f"the device was reset {resets} time(s) during the recording, after "
                     "its last point-C sample or before its first: the grid work is not "
                     "cut by it")
    return notes


def _resimulated(eng, model, meta, data, axis: str) -> tuple[np.ndarray, np.ndarray]:
    """(controlled output, peak stress ratio) of the model at the grid's samples, driven by
    the recorded commands as the device held them: each stretch between the device's
    resets from rest, with what the device superposed (nodes.superposed) and a stack's
    volts through its hysteresis and creep, each starting again at a reset as the
    device's do."""
    F = np.zeros((data.n, eng.modal_input.shape[1]))
    F[:, 0] = data.u - data.rest_force     # the recorded actuator (the first)
    stack = model.spec.actuators[0].stack
    params = _sim_params(meta)
    added = _superposer(eng, model, params)
    k_axis = AXES.index(axis.split(".")[1])
    y, stress = np.zeros(data.n), np.zeros(data.n)
    parts, own, leads = data.stretches(), _own_clock(meta, params), _leads(data)
    for j, (a, b) in enumerate(parts):
        Fj = F[a:b]
        if stack is not None:
            from ..piezo import effective_voltages

            Fj[:, 0] = effective_voltages(stack, Fj[:, 0], data.dt,
                                          params["actuators"] == "ideal")
        sim, lead = eng.new(), _lead(data, a, own)
        if stack is None:                  # the commands since the reset, from their arrival
            _held_since_reset(sim, leads.get(a, ()), data.rest_force, own)
        traj = sim.run(Fj, data.dt)
        y[a:b], stress[a:b] = traj.outputs[0][:b - a], traj.stress[:b - a]
        if added is not None:             # the lag, the floor and the drift (seeded)
            if j:
                added.reset(_elapsed(data, own, a, parts[j - 1][0]))
            y[a:b] += added.replay(Fj, data.t[a:b] - data.t[a] + lead, data.dt, k_axis)
    return y, stress


def _leads(data) -> dict:
    """Start slot -> [(s before that sample, force [N])] of the commands the device took
    after the reset and before it (load_recording's ``rest_leads``)."""
    return {int(s): [(float(t), float(f)) for t, f in held]
            for s, held in data.provenance.get("grid", {}).get("rest_leads", ())}


def _held_since_reset(sim, held, rest_force: float, own_clock: bool) -> None:
    """``sim`` from rest through the commands ``held`` (each from its arrival, the lead
    before the stretch's first sample; on the device's own clock only the last holds, as
    it steps only at its samples)."""
    na = sim.command.size
    for k, (t, f) in enumerate(held):
        sim.set_force([f - rest_force] + [0.0] * (na - 1))
        until = held[k + 1][0] if k + 1 < len(held) else 0.0
        if not own_clock and t > until:
            sim.step(t - until)


def _lead(data, start: int, own_clock: bool) -> float:
    """The device's time at the first sample of the stretch from ``start``: 0, or on the
    transport's clock the time since the first command after the reset arrived (a device
    on its own clock steps only at its samples)."""
    held = _leads(data).get(start) if start and not own_clock else None
    return held[0][0] if held else 0.0


def _superposer(eng, model, params: dict):
    """The driver's lag, the floor and the drift as the recording's parameters made them
    (None when there are none)."""
    from ..actuation import Driver, DriverSpec
    from ..nodes.superposed import Superposed

    driver = None if params["actuators"] == "ideal" else \
        Driver(model.force_limits, model.spec.driver or DriverSpec())
    added = Superposed(model, eng, params, driver, model.spec.controlled_output[0])
    return None if added.lag is None and not added.disturbed else added


def _own_clock(meta: dict | None, params: dict) -> bool:
    """Whether the recording's device kept its own clock (lockstep; under ROS also /clock:
    a real_time_factor other than 1 or a fixed step), as the sim node decides."""
    ros = (meta or {}).get("mode", "ros") != "standalone"
    return params["step_mode"] == "lockstep" or ros and (
        float(params["real_time_factor"]) != 1.0 or params["step_mode"] != "elapsed")


def _elapsed(data, own_clock: bool, start: int, previous: int) -> float:
    """The device's time at the reset that starts slot ``start`` since the stretch from
    ``previous`` (DeviceNode.on_reset): on its own clock up to the sample after its newest;
    else up to that newest sample."""
    return float(data.t[start if own_clock else start - 1] - data.t[previous])


def _replayed_sensor(path, topics, model, meta, data, y_model, axis) -> dict:
    """The displacement sensor run again on the re-simulated samples with the recording's
    seed and models (its run metadata: noise_seed, sensors; the mechanism's sensors:),
    against what it read (point_c_measured, each reading on its sample's slot): equal to
    the bit but for an ADC count that round-off can flip, when the run is reproduced."""
    from ..recording import BagReader
    from ..recording.decoding import fast_decoders
    from ..sensing import Instruments, SensorsSpec

    params = _sim_params(meta)
    ins = Instruments(model, model.spec.sensors or SensorsSpec(), int(params["noise_seed"]),
                      ideal=params["sensors"] == "ideal")
    ctrl = ControlledAxis.of(model.spec)
    origin = data.provenance["grid"]["origin"] - ctrl.rest       # the model's y: from rest
    read = _on_slots(data, BagReader(path).messages(topics["point_c_measured"],
                                                    fast=fast_decoders()),
                     AXES.index(axis.split(".")[1]))
    # as the device made them, at every slot (a sample lost from the recording was read
    # too): the rest coordinate plus the reading, the sensor starting again at each reset
    # (its time too: the device's, from 0)
    replay = np.empty(data.n)
    own = _own_clock(meta, params)
    for a, b in data.stretches():
        if a:
            ins.reset()
        lead = _lead(data, a, own)
        for k in range(a, b):
            replay[k] = ctrl.rest + ins.displacement.read(lead + (k - a) * data.dt,
                                                          (y_model[k] + origin,))[0]
    diff = np.abs(read - replay)
    ok = np.isfinite(diff)
    diff = diff[ok]
    q = ins.displacement.q[0]
    return {"seed": int(params["noise_seed"]), "model": params["sensors"],
            "samples": int(ok.sum()), "equal": int(np.count_nonzero(diff == 0)),
            "max_difference": float(diff.max()) if diff.size else None,
            "adc_count": q, "within_a_count": bool(diff.size and diff.max() <= q * 1.0001)}


def _on_slots(data, messages, k_axis: int) -> np.ndarray:
    """The ``k_axis`` coordinate of pose messages of point C's samples on the data's grid,
    each on the slot of the sample its stamp names (NaN: none); in file order, the k-th on
    slot k, when the data have no increasing stamps (a device clock that restarted)."""
    from ..nodes.pose import axis_value
    from ..recording.decoding import as_pose

    values, stamps = array("d"), array("q")
    for m in messages:
        p = as_pose(m.msg)
        values.append(axis_value(p.x, p.y, p.qz, p.qw, k_axis))
        stamps.append(p.stamp_ns)
    out = np.full(data.n, np.nan)
    values, stamps = np.frombuffer(values), np.frombuffer(stamps, dtype=np.int64)
    have = np.flatnonzero(data.stamps >= 0) if data.stamps is not None else None
    if have is None or np.any(np.diff(data.stamps[have]) <= 0):
        n = min(values.size, data.n)
        out[:n] = values[:n]
        return out
    known = data.stamps[have]
    i = np.clip(np.searchsorted(known, stamps), 0, known.size - 1)
    hit = known[i] == stamps
    out[have[i[hit]]] = values[hit]
    return out
