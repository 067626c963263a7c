"""The in-process run's samples by numbers (flexgripper.standalone_tick) against the
message path: the same bag to the byte, the same run's log and node state to the bit."""

import os

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from conftest import calls_of
from flexgripper.nodes.params import IDEAL_SIM
from flexgripper.paths import config_path
from flexgripper.standalone import RunLog, Standalone, controller_parameters, sim_parameters

CASES = {
    "designed": ({}, {}, None),
    "pid": ({}, {"design": "pid"}, None),
    "kalman": ({}, {"estimator": "kalman"}, None),
    "ideal": (IDEAL_SIM, {}, None),
    "feedback on the truth": ({}, {"feedback": "point_c"}, None),
    "open loop": ({}, None, None),
    "piezo": ({}, {"command_topic": "voltage_command",
                   "tf_file": str(config_path("identified_tf_piezo.yaml"))}, "gripper_piezo"),
}


def _run(tmp_path, name, case, numbers: bool):
    sim, ctrl, mech = case
    bag = os.path.join(tmp_path, f"{name}_{numbers}")
    s = Standalone(mech, params=sim_parameters(overrides=sim), record=bag,
                   controller=None if ctrl is None else controller_parameters(overrides=ctrl),
                   log=RunLog(keep=[(0.012, 0.021), (0.04, 0.1)], segments=[0.005, 0.03]))
    if not numbers:                        # a listener of one's own: the message path
        s.bus.listen(lambda *a: None, topics=["/gripper/nothing"])
    if ctrl is None:
        s.command_at(0.005, [20.0 if mech else 0.02])
        s.command_at(0.03, [float("nan")])     # refused, by either path
    else:
        s.setpoint_at(0.005, 2e-5)
        s.setpoint_at(0.03, 3e-5)
    s.run(0.06)
    s.close()
    return s


def _messages(bag):
    path = next(p for p in os.listdir(bag) if p.endswith(".mcap"))
    with open(os.path.join(bag, path), "rb") as f:
        return [(ch.topic, m.log_time, m.publish_time, m.data)
                for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]


@pytest.mark.parametrize("name", list(CASES))
def test_samples_by_numbers_are_the_message_paths_to_the_byte(tmp_path, name, monkeypatch):
    from flexgripper import standalone_ledger

    monkeypatch.setattr(standalone_ledger, "LOG_STRETCH", 37)   # logged in many stretches
    a = _run(tmp_path, name, CASES[name], True)
    b = _run(tmp_path, name, CASES[name], False)
    assert a.sampler.numeric_ticks > 55 and b.sampler.numeric_ticks == 0
    assert a.sampler.ledger.recorded > 40        # stretches of samples recorded at once
    ma, mb = _messages(a.bag_path), _messages(b.bag_path)
    assert len(ma) == len(mb) > 200
    # the metadata record holds the run's wall time, which differs; every message does not
    assert [m for m in ma if not m[0].endswith("diagnostics")] == \
        [m for m in mb if not m[0].endswith("diagnostics")]
    la, lb = a.log.arrays(), b.log.arrays()
    for key in la:
        assert np.array_equal(la[key], lb[key]), key
    assert la["t"].size and la["cmd_t"].size or la["t"].size and name == "open loop"
    for picture in ("y_picture", "force_picture"):
        pa, pb = (getattr(x.log, picture).arrays() for x in (a, b))
        assert repr({k: v.tolist() for k, v in pa.items()}) == \
            repr({k: v.tolist() for k, v in pb.items()}), picture
    assert (a.log.segment_peak, a.log.peak_force) == (b.log.segment_peak, b.log.peak_force)
    assert a.log.logs == b.log.logs
    assert a.bus.published == b.bus.published
    for attr in ("refused", "saturation_events", "overruns"):
        assert getattr(a.device, attr) == getattr(b.device, attr), attr
    assert np.array_equal(a.device.sim.z, b.device.sim.z)
    assert a.device.sim.peak_stress_ratio == b.device.sim.peak_stress_ratio
    if a.controller is not None:
        assert (a.controller.saturations, a.controller.last_u, a.controller.y) == \
            (b.controller.saturations, b.controller.last_u, b.controller.y)


def test_an_object_placed_takes_the_message_path_and_back(tmp_path):
    """While an object is between the jaws its topics are published: the message path;
    once it is gone, the numbers again."""
    s = Standalone(params=sim_parameters(overrides={"marker_rate": 0.0}),
                   controller=controller_parameters(), contact=True,
                   record=os.path.join(tmp_path, "bag"))
    s.setpoint_at(0.0, 4e-5)               # the jaws open wide enough for the bead
    s.run(0.03)
    before = s.sampler.numeric_ticks
    placed, _ = s.device.grip.on_place()
    assert before > 25 and placed
    s.run(0.04)
    assert s.sampler.numeric_ticks == before
    s.device.grip.on_remove()
    s.run(0.05)
    assert s.sampler.numeric_ticks >= before + 9
    s.close()


def _chunks(bag):
    """Each chunk's messages, as (channel, log time) (the diagnostics' bytes hold the wall
    time's real-time factor, which differs from run to run)."""
    path = next(p for p in os.listdir(bag) if p.endswith(".mcap"))
    with open(os.path.join(bag, path), "rb") as f:
        return [[(m.channel_id, m.log_time) for m in breakup_chunk(r)
                 if isinstance(m, Message)]
                for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]


def test_the_chunks_and_metadata_yaml_are_the_message_paths(tmp_path):
    """Across the chunks a long run fills, the same chunk records, and at every moment the
    same metadata.yaml (what a crash leaves): each message of a sample is written as the
    message path writes it, the chunk ending after the one that fills it."""
    out = {}
    for numbers in (True, False):
        s = Standalone(params=sim_parameters(), controller=controller_parameters(),
                       record=os.path.join(tmp_path, str(numbers), "bag"))
        if not numbers:
            s.bus.listen(lambda *a: None, topics=["/gripper/nothing"])
        s.setpoint_at(0.005, 2e-5)
        yaml_mid = []
        for end in (0.4, 0.8, 1.3):            # (chunks end at 0.61 s and 1.25 s)
            s.run(end)
            yaml_mid.append((s.bag_path / "metadata.yaml").read_text())
        s.close()
        out[numbers] = (yaml_mid, _chunks(s.bag_path), s.sampler.numeric_ticks,
                        s.sampler.ledger.recorded if numbers else 0)
    assert out[True][2] > 1000 and out[False][2] == 0 and out[True][3] > 1000
    assert len(out[True][1]) >= 2 and out[True][1] == out[False][1]
    assert out[True][0] == out[False][0]


def test_without_a_recording_the_markers_are_counted_not_drawn(monkeypatch):
    """By numbers and with no recorder nobody takes the markers: the bus counts them as the
    message path does, and the picture is not drawn (its 60 us at 20 Hz saved); a listener
    of one's own gets them drawn, each the device's picture of its modal state."""
    from flexgripper.nodes.markers import MarkerTemplate

    drawn = calls_of(monkeypatch, MarkerTemplate, "render_state")
    runs = []
    for numbers in (True, False):
        s = Standalone(params=sim_parameters(), controller=controller_parameters())
        got = []
        if not numbers:
            s.bus.listen(lambda topic, msg, now: got.append((now, msg)),
                         topics=["/gripper/markers"])
        s.setpoint_at(0.005, 2e-5)
        s.run(0.3)
        runs.append((s, got))
    (a, _), (b, got) = runs
    assert a.sampler.numeric_ticks == 301 and b.sampler.numeric_ticks == 0
    assert a.bus.published == b.bus.published and a.bus.published["/gripper/markers"] == 7
    assert np.array_equal(a.device.sim.z, b.device.sim.z)
    assert [a[3] for a in drawn] == [now for now, _ in got] and len(got) == 7   # (the listened's)
