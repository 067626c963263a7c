"""A device's resets in the grid work on a recording (``analyze --resimulate``,
``--identify``, ``flexgripper identify RUN``): each reset its diagnostics place starts a
stretch from rest under no force. The re-simulation restarts the model, the sensor, the
driver, a stack, the floor and the drift there as the device restarts them, and so gives
the recording back to round-off; identification takes the longest stretch."""

import numpy as np
import pytest
import yaml

from flexgripper.analysis.replay import analyze
from flexgripper.control.era import identify
from flexgripper.control.experiments import ExperimentData
from flexgripper.control.recorded import load_recording
from flexgripper.errors import InputError
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

RESET = 0.1203                 # [s] between the samples at 0.120 and 0.121: a stretch from 121


def recording(tmp_path, over=None, mechanism=None, closed=True, later=True, tf=None,
              resets=(RESET,), reset=None, first=False, controller=None):
    """A 0.3 s run at 1 kHz, reset at ``resets`` (by ``reset(run)``: the service), and
    before its first sample too with ``first``."""
    bag = tmp_path / "bag"
    ctrl = controller_parameters(overrides={**({"tf_file": tf} if tf else {}),
                                            **(controller or {})}) if closed else None
    run = Standalone(mechanism, params=sim_parameters(overrides={"marker_rate": 0.0,
                                                                 **(over or {})}),
                     controller=ctrl, record=bag)
    if closed:
        run.setpoint_at(0.01, 2e-5)
        run.setpoint_at(0.2, 1e-5)
    else:
        run.command_at(0.01, [0.03])
        if later:
            run.command_at(0.2, [0.02])
    reset = reset or (lambda r: r.bus.call("/gripper/gripper_sim/reset"))
    if first:
        run.bus.call("/gripper/gripper_sim/reset")
    for t in resets:
        run.bus.at(int(round(t * 1e9)), lambda now: reset(run))
    run.run(0.3)
    run.close()
    return bag


def driven_gripper(tmp_path) -> str:
    doc = yaml.safe_load(open(config_path("gripper.yaml")))
    doc["driver"] = {"dac_bits": 12, "latency": 1e-3}
    path = tmp_path / "driven.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.mark.parametrize("case", ["lockstep", "elapsed", "open loop", "floor", "driver",
                                  "piezo stack"])
def test_a_reset_is_re_simulated_from_rest(tmp_path, case):
    """Recorded and re-simulated agree to round-off across a reset (57 % of the peak
    apart when the model ran through it), and the sensor comes back to the bit. A stack's
    creep keeps its own small difference, the same without a reset (4e-6 of the peak)."""
    kw = {"lockstep": dict(over={"step_mode": "lockstep"}), "elapsed": {},
          "open loop": dict(closed=False), "floor": dict(over={"floor": "VC-A"}),
          "driver": dict(mechanism=driven_gripper(tmp_path)),
          "piezo stack": dict(mechanism="gripper_piezo",
                              tf=str(config_path("identified_tf_piezo.yaml")))}[case]
    a = analyze(recording(tmp_path, **kw), resimulate=True)
    r = a.resimulation
    assert a.extras["data"].rest_starts == (121,)
    assert r["stretches"] == 2
    assert r["max_difference_of_peak"] < (1e-5 if case == "piezo stack" else 1e-12)
    assert r["sensor"]["within_a_count"]
    assert r["sensor"]["equal"] >= r["sensor"]["samples"] - (5 if case == "piezo stack" else 0)
    assert any("starts again from rest after each" in n for n in a.notes)
    _, y, y_model = a.extras["resim"]
    assert y[121] == pytest.approx(0.0, abs=1e-15) and y_model[121] == 0.0   # at rest


@pytest.mark.parametrize("later", [True, False])
def test_a_reset_leaves_the_device_under_no_force(tmp_path, later):
    """Open loop: 30 mN from 10 ms, a reset at 120 ms, then (or not) 20 mN at 200 ms.
    After the reset the device holds nothing until the next command, and so does the
    grid; point C stays at rest there."""
    data = load_recording(recording(tmp_path, closed=False, later=later))
    assert data.rest_starts == (121,)
    count = 1e-5                       # (the driver's DAC: 7.6e-6 N a count)
    np.testing.assert_allclose(data.u[11:121], 0.03, atol=count)
    assert np.all(data.u[121:200] == 0.0)
    np.testing.assert_allclose(data.u[200:], 0.02 if later else 0.0, atol=count)
    assert np.max(np.abs(data.y[122:200])) < 1e-15


def test_identification_takes_the_longest_stretch(tmp_path):
    """Two resets cut a lockstep closed-loop run into 121, 80 and 100 samples: the first
    stretch is identified, from rest, and says so; its first mode and DC gain are the
    model's within 0.01 % (through the resets as one record: 0.44 % and 0.58 %, the fit
    NRMSE 61 %)."""
    from flexgripper.control.compare import compare_with_model
    from flexgripper.mechanism import load_model

    bag = recording(tmp_path, over={"step_mode": "lockstep", "sensors": "ideal"},
                    resets=(RESET, 0.2003))
    data = load_recording(bag)
    assert data.rest_starts == (121, 201)
    assert data.stretches() == [(0, 121), (121, 201), (201, data.n)]
    res = identify(data, 2, frequency_hint=888.0)
    st = res.provenance["stretch"]
    assert (st["first_slot"], st["slots"], st["of"]) == (0, 121, data.n)
    assert any("longest stretch between the device's 2 reset(s)" in n for n in res.notes)
    comp = compare_with_model(res, load_model(config_path("gripper.yaml")))
    assert abs(comp.rows[0].frequency_error) < 1e-4
    assert abs(comp.dc_gain_error) < 1e-4
    assert res.fit.estimation_nrmse > 99.9


def test_a_reset_the_diagnostics_do_not_place_is_said(tmp_path):
    """A device whose report does not say after which sample it was reset (no last_reset):
    the grid work runs through it, as one stretch, and says so."""
    def unplaced(run):
        run.device.on_reset()
        run.device.reset_after = None
        run.sim_node.publish_all(run.device.diagnostics(run.bus.now_ns))

    a = analyze(recording(tmp_path, reset=unplaced), resimulate=True)
    assert a.extras["data"].rest_starts == ()
    assert a.resimulation["stretches"] == 1
    assert any("1 reset(s) of the device whose diagnostics do not say after which sample"
               in n for n in a.notes)


@pytest.mark.parametrize("starts", [(0,), (5, 3), (4, 4), (20,), ("3",), (True,), 7])
def test_rest_starts_are_checked(starts):
    n = 20
    with pytest.raises(InputError, match="rest_starts: must be increasing slots from 1 to 19"):
        ExperimentData(np.arange(n) * 1e-3, np.zeros(n), np.zeros(n), 1e-3,
                       rest_starts=starts)


def test_stretches_cut_the_record():
    n = 20
    d = ExperimentData(np.arange(n) * 1e-3, np.arange(n, dtype=float), np.zeros(n), 1e-3,
                       rest_starts=[5, 12])
    assert d.rest_starts == (5, 12) and d.stretches() == [(0, 5), (5, 12), (12, 20)]
    part = d.stretch(5, 12)
    assert part.n == 7 and part.t[0] == 0.0 and part.u[0] == 5.0 and part.rest_starts == ()


def copy_without(src, dst, drop):
    """The bag ``src`` written again to ``dst`` without the messages ``drop(m)`` names."""
    from flexgripper.recording import BagReader
    from flexgripper.recording.bag import BagWriter

    reader = BagReader(src)
    with BagWriter(dst, metadata=reader.run_metadata()) as w:
        added = set()
        for m in reader.messages():
            if drop(m):
                continue
            if m.topic not in added:
                w.add_topic(m.topic, m.type, "reliable")
                added.add(m.topic)
            w.write(m.topic, m.msg, m.log_time_ns)
    return dst


@pytest.mark.parametrize("lost", [(121,), (120, 121), (119, 120, 121, 122)])
def test_samples_lost_around_a_reset_do_not_move_it(tmp_path, lost):
    """The stretch starts at the slot after the report's stamp, whether the samples around
    it were recorded or lost (point C's and the sensor's)."""
    src = recording(tmp_path)
    bag = copy_without(src, tmp_path / "lossy", lambda m: m.topic.endswith(
        ("/point_c", "/point_c_measured")) and m.log_time_ns // 1_000_000 in lost)
    a = analyze(bag, resimulate=True)
    assert a.extras["data"].rest_starts == (121,)
    assert a.resimulation["max_difference_of_peak"] < 1e-12


def test_a_command_logged_just_before_a_reset_is_dropped_by_it(tmp_path):
    """Open loop: 20 mN and then a reset at the same instant, both logged at 0.2 s. The
    file's order says the command came first, so the reset dropped it: nothing is held
    after, and point C stays at rest."""
    bag = recording(tmp_path, closed=False, resets=(0.2,))   # (the command's 0.2 s first)
    a = analyze(bag, resimulate=True)
    data = a.extras["data"]
    assert data.rest_starts == (201,) and np.all(data.u[201:] == 0.0)
    assert a.resimulation["max_difference_of_peak"] < 1e-12


def test_a_reset_before_the_first_sample_cuts_nothing(tmp_path):
    """A fresh device reset before its first sample has no sample to name: the record
    starts from rest anyway, and nothing is said to be missed."""
    bag = recording(tmp_path, resets=(), reset=lambda run: None, first=True)
    a = analyze(bag, resimulate=True)
    assert a.extras["data"].rest_starts == () and a.resimulation["stretches"] == 1
    assert not any("do not say after which sample" in n for n in a.notes)
    assert a.resimulation["max_difference_of_peak"] < 1e-12


def test_a_stretch_too_short_to_identify_says_so(tmp_path):
    """Resets every 40 ms leave no stretch long enough: the error says it is the longest
    stretch between the resets that is too short."""
    data = load_recording(recording(tmp_path, resets=[0.0403 + 0.04 * k for k in range(7)]))
    with pytest.raises(InputError, match=r"usable estimation samples; need at least 40, in "
                                         r"the longest stretch between the device's 7 reset"):
        identify(data, 2)


def test_a_reset_stamp_after_its_report_is_not_taken(tmp_path):
    """A report whose last_reset names a sample long after it (a corrupt report): the step
    table ends the step at the report, and the grid work does not follow the reset."""
    def far(run):
        run.device.on_reset()
        run.device.reset_after = 99_999 * 10**9
        run.sim_node.publish_all(run.device.diagnostics(run.bus.now_ns))

    a = analyze(recording(tmp_path, reset=far), resimulate=True)
    assert a.device["resets"] == 1 and a.extras["data"].rest_starts == ()
    assert a.steps[0].note.startswith("ended by a reset of the device at 0.12")


def test_the_sensor_replay_places_each_reading_on_its_sample(tmp_path):
    """Samples lost from the recording (point C's and the sensor's, 3 of them): the
    sensor, run again at every slot as the device read it, equals every recorded reading
    to the bit; paired by order, all after the first loss were off."""
    bag = copy_without(recording(tmp_path), tmp_path / "lossy", lambda m: m.topic.endswith(
        ("/point_c", "/point_c_measured")) and m.log_time_ns // 1_000_000 in (50, 51, 180))
    sensor = analyze(bag, resimulate=True).resimulation["sensor"]
    assert sensor["samples"] == 298 and sensor["equal"] == 298


def test_a_validation_record_with_resets_is_scored_on_its_longest_stretch(tmp_path):
    """A second recording given as the validation data is cut at its resets too: the
    model of one stretch scores it as well as its own held-out end."""
    est = load_recording(recording(tmp_path / "a", over={"sensors": "ideal"}))
    val = load_recording(recording(tmp_path / "b", over={"sensors": "ideal"},
                                   resets=(0.1003, 0.2103)))
    res = identify(est, 2, validation=val, frequency_hint=888.0)
    assert res.fit.n_validation == 110 and res.fit.validation_nrmse > 99.0


@pytest.mark.parametrize("mode, after", [("elapsed", 0.0), ("elapsed", 2e-4),
                                         ("lockstep", 2e-4)])
def test_a_command_between_a_reset_and_the_next_sample_acts_from_its_arrival(
        tmp_path, mode, after):
    """Open loop: a reset at 120.3 ms and 20 mN ``after`` it, before the next sample.
    The device runs from rest under it from its arrival (on its own clock, lockstep, from
    that sample on, with the force's static share already in it): the stretch starts so
    too, to round-off (the sample at 121 ms is 24-27 um from rest in elapsed time, -11 nm
    in lockstep)."""
    def reset_then_command(run):
        run.bus.call("/gripper/gripper_sim/reset")
        run.command_at(run.bus.now_ns * 1e-9 + after, [0.02])

    bag = recording(tmp_path, over={"step_mode": mode}, closed=False, later=False,
                    reset=reset_then_command)
    a = analyze(bag, resimulate=True)
    leads = a.extras["data"].provenance["grid"]["rest_leads"]
    assert [s for s, _ in leads] == [121] and len(leads[0][1]) == 1
    lead, force = leads[0][1][0]
    assert lead == pytest.approx(1e-3 - 3e-4 - after, abs=1e-9)
    assert force == pytest.approx(0.02, abs=1e-5)             # (on the driver's DAC)
    assert a.resimulation["max_difference_of_peak"] < 1e-12
    assert a.resimulation["sensor"]["equal"] == a.resimulation["sensor"]["samples"]


def test_a_stale_answer_after_a_reset_is_held_at_the_next_sample(tmp_path):
    """Lockstep with stamped commands: the answer to the sample before a reset arrives
    after it. The device applies it (a stale command holds) and its force's static share
    shows in the first sample after the reset; the stretch starts with it held."""
    from flexgripper import msgs

    def reset_then_stale(run):
        run.bus.call("/gripper/gripper_sim/reset")
        m = msgs.JointState()
        msgs.time_from_ns(run.device.reset_after, out=m.header.stamp)
        m.name, m.effort = ["piezo"], [0.03]
        run.command_node.publish("joint_command", m)

    bag = tmp_path / "bag"
    run = Standalone(params=sim_parameters(overrides={"marker_rate": 0.0,
                                                      "step_mode": "lockstep"}),
                     controller=controller_parameters(
                         overrides={"command_topic": "joint_command"}), record=bag)
    run.setpoint_at(0.01, 2e-5)
    run.bus.at(int(RESET * 1e9), lambda now: reset_then_stale(run))
    run.run(0.2)
    run.close()
    a = analyze(bag, resimulate=True)
    _, y, y_model = a.extras["resim"]
    assert a.extras["data"].rest_starts == (121,) and y[121] != 0.0    # (its static share)
    assert a.resimulation["max_difference_of_peak"] < 1e-12


@pytest.mark.parametrize("lost", [False, True])
def test_commands_between_a_reset_and_the_next_sample_each_act_from_their_arrival(
        tmp_path, lost):
    """Two commands (20 mN, then 40 mN 0.4 ms later) between a reset and the next sample,
    whether that sample was recorded or lost: each acts from its arrival (holding the last
    for the whole time put it 63 % of the peak off; the lost sample dropped both, 58 %)."""
    def reset_then_two(run):
        run.bus.call("/gripper/gripper_sim/reset")
        t = run.bus.now_ns * 1e-9
        run.command_at(t + 1e-4, [0.02])
        run.command_at(t + 5e-4, [0.04])

    bag = recording(tmp_path, closed=False, later=False, reset=reset_then_two)
    if lost:
        bag = copy_without(bag, tmp_path / "lossy", lambda m: m.topic.endswith(
            ("/point_c", "/point_c_measured")) and m.log_time_ns // 1_000_000 == 121)
    a = analyze(bag, resimulate=True)
    (slot, held), = a.extras["data"].provenance["grid"]["rest_leads"]
    assert slot == 121 and [round(t, 9) for t, _ in held] == [6e-4, 2e-4]
    assert a.resimulation["max_difference_of_peak"] < 1e-12
    assert a.resimulation["sensor"]["equal"] == a.resimulation["sensor"]["samples"]


def test_a_pose_on_the_command_topic_is_refused(tmp_path):
    """A recording whose force_command topic holds poses: refused by name, as before the
    fast decoders (which made each pose's stamp a force of 1e17 N)."""
    src = recording(tmp_path, closed=False, later=False)
    from flexgripper.recording import BagReader
    from flexgripper.recording.bag import BagWriter

    reader, dst = BagReader(src), tmp_path / "poses"
    with BagWriter(dst, metadata=reader.run_metadata()) as w:
        w.add_topic("/gripper/force_command", "geometry_msgs/msg/PoseStamped", "reliable")
        w.add_topic("/gripper/point_c", "geometry_msgs/msg/PoseStamped", "reliable")
        for m in reader.messages(["/gripper/point_c"]):
            w.write("/gripper/point_c", m.msg, m.log_time_ns)
            w.write("/gripper/force_command", m.msg, m.log_time_ns)
    with pytest.raises(InputError, match="force_command: message 0 is not a "
                                         "Float64MultiArray or a JointState"):
        load_recording(dst)


def test_a_reset_stamp_long_before_its_report_is_not_taken(tmp_path):
    """A report whose last_reset names the first sample, 120 samples before it (a corrupt
    report): neither the step table nor the grid takes it (one rule, the timeline's
    REPORT_LAG); the step ends at the report."""
    def early(run):
        run.device.on_reset()
        run.device.reset_after = 0
        run.sim_node.publish_all(run.device.diagnostics(run.bus.now_ns))

    a = analyze(recording(tmp_path, reset=early), resimulate=True)
    assert a.extras["data"].rest_starts == ()
    assert any("do not say after which sample" in n for n in a.notes)
    assert a.steps[0].note.startswith("ended by a reset of the device at 0.12")


def test_samples_the_recorder_files_after_the_reset_report_still_place_it(tmp_path):
    """The recorder's queues can file the reset's report before the last samples from
    before the reset (seen under ROS, in lockstep with stamped commands, as here): the
    reset is still after the sample its report names, for the grid (to round-off) and for
    the step table, whose step from rest does not take those samples in."""
    from flexgripper.recording import BagReader
    from flexgripper.recording.bag import BagWriter

    src = recording(tmp_path, over={"step_mode": "lockstep"},
                    controller={"command_topic": "joint_command"})
    reader, dst = BagReader(src), tmp_path / "reordered"
    held, report_seen = [], False
    with BagWriter(dst, metadata=reader.run_metadata()) as w:
        added = set()
        for m in reader.messages():
            if m.topic not in added:
                w.add_topic(m.topic, m.type, "reliable")
                added.add(m.topic)
            late = m.log_time_ns // 1_000_000 in (119, 120) and not report_seen
            if late and m.topic.endswith(("/point_c", "/point_c_measured", "/joint_states",
                                          "/strain")):
                held.append(m)                       # (filed after the report)
                continue
            w.write(m.topic, m.msg, m.log_time_ns)
            if m.topic.endswith("/diagnostics") and 120e6 < m.log_time_ns < 121e6:
                report_seen = True
                for h in held:
                    w.write(h.topic, h.msg, m.log_time_ns)
    plain, a = analyze(src, resimulate=True), analyze(dst, resimulate=True)
    assert a.extras["data"].rest_starts == (121,)
    assert a.resimulation["max_difference_of_peak"] < 1e-12
    assert [(r.time, r.samples) for r in a.steps] == [(r.time, r.samples) for r in plain.steps]
    assert a.steps[1].metrics.rise_time == plain.steps[1].metrics.rise_time
