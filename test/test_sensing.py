"""The sensor models: the noise against its density, the response, the ADC, latency, bias
and drift, the seeds, the strain gauges against a static solve, and ideal to the bit."""

import math

import numpy as np
import pytest
import yaml

from flexgripper.errors import InputError
from flexgripper.mechanism import load_model
from flexgripper.mechanism.description import parse_mechanism
from flexgripper.nodes.params import IDEAL_CONTROLLER, IDEAL_SIM
from flexgripper.paths import config_path
from flexgripper.sensing import Chain, Instruments, SensorsSpec, ou_spectrum, reading_rms
from flexgripper.sensing.spec import GaugeSpec
from flexgripper.standalone import Standalone, controller_parameters, sim_parameters


def chain(density=0.0, bandwidth=1e6, span=1.0, bits=0, latency=0, bias=0.0, drift=0.0,
          seed=0, name="test"):
    return Chain(name, seed, [density], [bandwidth], [span], [bits], [latency], [bias],
                 [drift])


def readings(c, t, x):
    return np.array([c.read(tk, [xk])[0] for tk, xk in zip(t, x)])


@pytest.mark.parametrize("bandwidth", [20.0, 200.0, 5000.0])
def test_noise_spectrum_matches_its_density(bandwidth):
    """At rest the readings' one-sided spectrum (Welch) is the sampled first-order noise's:
    n^2 in the band well below f_c and the sample rate, shaped by the lag above, folded
    when f_c is above Nyquist; its variance n^2 pi f_c / 2."""
    from scipy.signal import welch

    n, dt, N = 2e-9, 1e-3, 1 << 17
    c = chain(density=n, bandwidth=bandwidth)
    y = readings(c, np.arange(N) * dt, np.zeros(N))
    f, S = welch(y, fs=1 / dt, nperseg=1024)
    band = (f > 2) & (f < 450)
    ratio = S[band] / ou_spectrum(f[band], n, bandwidth, dt)
    assert np.mean(ratio) == pytest.approx(1.0, abs=0.02)
    assert np.all(np.abs(ratio - 1) < 0.25)          # each bin within its own scatter
    assert np.var(y) == pytest.approx(n * n * math.pi * bandwidth / 2, rel=0.03)
    # with f_c well below the sample rate the spectrum in band (f << f_c) is the datasheet's
    # density n^2; with f_c far above it all the noise folds into a flat n^2 pi f_c dt
    lo = bandwidth / 20
    if bandwidth * dt < 0.05:
        assert ou_spectrum(lo, n, bandwidth, dt) / n ** 2 == pytest.approx(1.0, abs=0.01)
    elif bandwidth * dt > 2:
        assert ou_spectrum(lo, n, bandwidth, dt) / n ** 2 == pytest.approx(
            math.pi * bandwidth * dt, rel=1e-9)


def test_response_is_a_first_order_lag_exact_for_a_ramp_at_any_spacing():
    """With x linear between samples the reading of a ramp is the continuous lag's, exact
    at any sample spacing (jittered here): x(t) - v (1 - exp(-w t)) / w from rest."""
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 400))
    t -= t[0]
    v, fc = 3e-3, 80.0
    w = 2 * math.pi * fc
    y = readings(chain(bandwidth=fc), t, v * t)
    exact = v * t - v * (1 - np.exp(-w * t)) / w
    assert np.max(np.abs(y - exact)) < 1e-15


def test_a_sine_is_attenuated_and_delayed_as_the_lag_says():
    fc, f, dt = 200.0, 50.0, 1e-5
    t = np.arange(40000) * dt
    y = readings(chain(bandwidth=fc, span=4.0), t, np.sin(2 * math.pi * f * t))
    tail = t > 0.1
    z = np.sum(y[tail] * np.exp(-2j * math.pi * f * t[tail])) * 2 / tail.sum()
    H = 1 / (1 + 1j * f / fc)
    assert abs(z / (-1j) - H) < 1e-4                 # sin = Im e^{iwt}: amplitude and phase


def test_adc_counts_range_and_clipping():
    """A two's-complement converter over the span centred on zero: zero reads zero, every
    reading is a whole count, the top code is one count short of half the span, and what
    is beyond the range is clipped and counted."""
    c = chain(span=1.0, bits=4)
    x = np.array([0.0, 0.01, 0.04, -0.3, 0.47, 0.6, -0.7, 0.2])
    y = readings(c, np.arange(x.size) * 1e-3, x)
    q = 1 / 16
    assert y[0] == 0.0
    assert np.allclose(y / q, np.round(y / q), atol=0, rtol=0)
    assert list(y) == [0.0, 0.0, q, -5 * q, 7 * q, 7 * q, -8 * q, 3 * q]
    assert c.out_of_range[0] == 2
    assert reading_rms(0.0, 1.0, 1.0, 4) == pytest.approx(q / math.sqrt(12))


def test_latency_bias_and_drift():
    t = np.arange(50) * 1e-3
    x = np.sin(40 * t)
    undelayed = readings(chain(bias=2e-6, drift=1e-4, span=4.0, bandwidth=1e9), t, x)
    assert np.allclose(undelayed, x + 2e-6 + 1e-4 * t, rtol=0, atol=1e-8)   # (the lag)
    late = readings(chain(bias=2e-6, drift=1e-4, latency=3, span=4.0, bandwidth=1e9), t, x)
    assert np.array_equal(late[3:], undelayed[:-3])
    assert np.all(late[:3] == undelayed[0])          # the first reading, held


def test_a_seed_gives_one_stream_and_each_sensor_its_own():
    t, x = np.arange(300) * 1e-3, np.zeros(300)
    a = readings(chain(1e-9, 5e3, seed=7), t, x)
    assert np.array_equal(a, readings(chain(1e-9, 5e3, seed=7), t, x))
    assert not np.allclose(a, readings(chain(1e-9, 5e3, seed=8), t, x))
    other = readings(chain(1e-9, 5e3, seed=7, name="strain"), t, x)
    assert abs(np.corrcoef(a, other)[0, 1]) < 0.2


def _record_run(tmp_path, sim_over, ctrl_over, feedback="point_c_measured", T=0.08):
    sp = sim_parameters(overrides={"marker_rate": 0.0, **sim_over})
    cp = controller_parameters(overrides={"feedback": feedback, **ctrl_over})
    s = Standalone(params=sp, controller=cp, record=tmp_path / f"bag_{feedback}")
    seen = {"point_c": [], "point_c_measured": [], "force_command": [], "strain": []}
    s.bus.listen(lambda topic, m, now: seen[topic.rsplit("/", 1)[-1]].append(m),
                 topics=[f"/gripper/{k}" for k in seen])
    s.setpoint_at(0.01, 2e-5)
    s.run(T)
    s.close()
    return s, seen


def test_ideal_sensors_read_the_truth_to_the_bit(tmp_path):
    """sensors: ideal and estimator: none: point_c_measured holds point_c's controlled
    coordinate exactly, and the loop closed on it commands exactly what the loop closed on
    point_c does (today's device)."""
    s, seen = _record_run(tmp_path, IDEAL_SIM, IDEAL_CONTROLLER)
    _, truth = _record_run(tmp_path, IDEAL_SIM, IDEAL_CONTROLLER, feedback="point_c")
    pc = [m.pose.position.x for m in seen["point_c"]]
    assert [m.pose.position.x for m in seen["point_c_measured"]] == pc
    assert [list(m.data) for m in seen["force_command"]] == \
        [list(m.data) for m in truth["force_command"]]
    ins = s.device.measured.instruments
    assert list(seen["strain"][-1].data) == list(ins.true_strain(s.device.values))


def test_modelled_readings_are_the_truth_plus_the_sensor_and_are_recorded(tmp_path):
    """The default sensor's readings at rest scatter about the truth by its resolution;
    the bag holds both topics, the seed and the models, read back by rosbags."""
    from flexgripper.recording import BagReader

    s, seen = _record_run(tmp_path, {"noise_seed": 3}, {}, T=0.5)
    t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                  for m in seen["point_c"]])
    err = np.array([a.pose.position.x - b.pose.position.x
                    for a, b in zip(seen["point_c_measured"], seen["point_c"])])
    res = s.device.measured.instruments.displacement.resolution[0]
    assert np.std(err[t > 0.1]) == pytest.approx(res, rel=0.1)
    assert abs(np.mean(err[t > 0.1])) < 4 * res / math.sqrt((t > 0.1).sum())
    r = BagReader(s.bag_path)
    summary = r.summary()
    n = summary.topics["/gripper/point_c"].count
    assert summary.topics["/gripper/point_c_measured"].count == n
    assert summary.topics["/gripper/strain"].count == n
    desc = next(r.messages(["/gripper/device_description"])).msg
    doc = yaml.safe_load(desc.data)
    assert doc["parameters"]["noise_seed"] == 3 and doc["parameters"]["sensors"] == "modelled"
    assert doc["sensors"]["displacement"]["noise_density"] == 0.16e-9
    assert [g["hinge"] for g in doc["sensors"]["strain_gauges"]] == ["pivot_r", "link_r"]
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([s.bag_path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rd:
        conns = [c for c in rd.connections if c.topic in ("/gripper/point_c_measured",
                                                          "/gripper/strain")]
        back = {c.topic: [rd.deserialize(raw, c.msgtype) for _, _, raw in
                          rd.messages(connections=[c])] for c in conns}
    assert [m.pose.position.x for m in back["/gripper/point_c_measured"]] == \
        [m.pose.position.x for m in seen["point_c_measured"]]
    assert [list(m.data) for m in back["/gripper/strain"]] == \
        [list(m.data) for m in seen["strain"]]
    assert back["/gripper/strain"][0].layout.dim[0].label == "pivot_r,link_r"


def test_strain_gauges_at_rest_equal_the_static_solve():
    """A held force: the gauges' readings (ideal) equal the strain at each hinge's neck of
    the direct static solve K u = B f, and a quarter bridge reads the top face while a half
    bridge reads the bending strain (top - bottom) / 2."""
    from flexgripper.sensing.instruments import _neck_rows

    model = load_model(config_path("gripper.yaml"))
    s = Standalone(params=sim_parameters(overrides={"marker_rate": 0.0, **IDEAL_SIM}))
    s.command_at(0.0, [0.05])
    s.run(1.0)                                     # the 1 % damped modes: at rest
    u = np.linalg.solve(model.K, model.input_matrix @ [0.05])
    ins = s.device.measured.instruments
    got = np.array(ins.true_strain(s.device.values))
    hinges = {h.name: h for h in model.hinges}
    for j, name in enumerate(ins.gauge_names):
        h = hinges[name]
        top, bottom = _neck_rows(h.model)
        load = h.load @ u
        assert got[j] == pytest.approx(0.5 * (top - bottom) @ load, rel=1e-6)
        quarter = Instruments(model, SensorsSpec(strain_gauges=(
            GaugeSpec(name, bridge="quarter"),)), 0, ideal=True)
        assert quarter.true_strain(s.device.values)[0] == pytest.approx(top @ load, rel=1e-6)
    assert 1e-5 < abs(got).max() < 6.3e-3            # strained, below the yield strain
    g = GaugeSpec("pivot_r", bridge="full")
    assert g.noise_density == pytest.approx(GaugeSpec("pivot_r").noise_density / 2)


def _gripper_with(sensors):
    text = config_path("gripper.yaml").read_text()
    data = yaml.safe_load(text)
    data["sensors"] = sensors
    return data


@pytest.mark.parametrize("sensors, words", [
    ({"displacement": {"range": -1e-6}}, "sensors.displacement.range: must be a finite span"),
    ({"displacement": {"range": math.inf}}, "sensors.displacement.range: must be a finite"),
    ({"displacement": {"noise_density": math.nan}}, "sensors.displacement.noise_density"),
    ({"displacement": {"adc_bits": 40}}, "sensors.displacement.adc_bits"),
    ({"displacement": {"latency": 1.5}}, "sensors.displacement.latency"),
    ({"displacement": {"bandwidth": math.inf}}, "sensors.displacement.bandwidth"),
    ({"displacement": {"noise": 1e-9}}, "sensors.displacement.noise: is not a field"),
    ({"strain_gauges": [{"hinge": "nope"}]}, "sensors.strain_gauges[0].hinge: no hinge"),
    ({"strain_gauges": [{"hinge": "pivot_r"}, {"hinge": "pivot_r"}]},
     "sensors.strain_gauges[1].hinge: 'pivot_r' has gauges already"),
    ({"strain_gauges": [{"hinge": "pivot_r", "bridge": "double"}]},
     "sensors.strain_gauges[0].bridge: must be one of quarter, half, full"),
    ({"camera": {}}, "sensors.camera: is not a field"),
    ([1, 2], "sensors: must be a mapping"),
])
def test_bad_sensor_fields_are_refused_by_name(sensors, words):
    with pytest.raises(InputError) as e:
        parse_mechanism(_gripper_with(sensors))
    assert words in str(e.value)


def test_a_reading_beyond_the_range_warns_in_diagnostics():
    from flexgripper.nodes import diag

    mech = _gripper_with({"displacement": {"range": 20e-6}})
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "narrow.yaml"
        path.write_text(yaml.safe_dump(mech))
        s = Standalone(str(path), params=sim_parameters(overrides={"marker_rate": 0.0}))
        s.command_at(0.0, [0.05])                  # C moves 36 um: beyond +-10 um
        s.run(0.05)
    (_, msg), = s.device.diagnostics(s.bus.now_ns)
    st = next(x for x in msg.status if x.name.endswith(diag.SENSORS))
    assert st.level == msg.status[0].WARN and "displacement" in st.message
    vals = {kv.key: kv.value for kv in st.values}
    assert int(vals["displacement" + diag.OUT_OF_RANGE]) > 10


def test_resimulate_replays_the_recorded_seed_and_models(tmp_path):
    """flexgripper analyze --resimulate: the model under the recorded commands, read by the
    recorded sensor with the recorded seed, gives point_c_measured again to the bit."""
    from flexgripper.analysis.replay import analyze

    s, _ = _record_run(tmp_path, {"noise_seed": 11}, {}, T=0.12)
    r = analyze(s.bag_path, resimulate=True).resimulation["sensor"]
    assert r["seed"] == 11 and r["model"] == "modelled"
    assert r["samples"] == 121 and r["equal"] == r["samples"]


def test_any_sensor_the_file_accepts_reads_finite_values_or_is_refused_by_name():
    """Fuzzed displacement-sensor fields: each is refused naming its field, or the sensor it
    makes reads finite values within its range for any finite truth."""
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from flexgripper.errors import Problems
    from flexgripper.sensing.spec import parse_sensors

    wild = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 40),
                     st.sampled_from([math.inf, -math.inf, math.nan, 0.0, 1e300, 5e-324]),
                     st.text(max_size=4), st.none(), st.booleans())
    fields = ("range", "noise_density", "bandwidth", "adc_bits", "latency", "bias", "drift")

    @settings(max_examples=300, deadline=None, derandomize=True)
    @given(values=st.dictionaries(st.sampled_from(fields), wild, max_size=4),
           truth=st.lists(st.floats(-1e-3, 1e-3), min_size=5, max_size=20))
    def case(values, truth):
        p = Problems()
        spec = parse_sensors(p, {"displacement": values}, ["pivot_r"])
        if p:
            assert all(item.startswith("sensors.displacement.") for item in p.items)
            return
        d = spec.displacement
        c = chain(d.noise_density, d.bandwidth, d.range, d.adc_bits, d.latency, d.bias,
                  d.drift)
        y = readings(c, np.arange(len(truth)) * 1e-3, truth)
        assert np.all(np.isfinite(y)) and np.all(np.abs(y) <= d.range / 2)

    del hypothesis
    case()


@pytest.mark.parametrize("k", [1, 2, 3])
def test_the_straight_line_read_is_the_loops_to_the_bit(k):
    """A chain without latency reads through one generated straight-line function: over a
    jittered clock, readings clipped at the range and rounded by the ADC, a held instant
    and a reset, the same readings, clip counts and noise stream as the channel loop."""
    args = ("straight", 3, [2e-9 * (i + 1) for i in range(k)], [5e3, 200.0, 40.0][:k],
            [4e-6, 1e-3, 2e-5][:k], [16, 0, 12][:k], [0] * k, [1e-7, 0.0, -3e-7][:k],
            [2e-6, 0.0, 1e-5][:k])
    fast, loop = Chain(*args), Chain(*args)
    assert "read" in vars(fast)                       # the generated one
    loop.read = Chain.read.__get__(loop)              # the loop's, as before
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 3000))
    t[100] = t[99]                                    # no time passed: the filter holds
    truth = rng.normal(0, 3e-6, (t.size, k))
    a, b = [], []
    for j, (tj, x) in enumerate(zip(t.tolist(), truth.tolist())):
        if j == 2000:
            fast.reset()
            loop.reset()
        a.append(fast.read(tj, x))
        b.append(loop.read(tj, x))
    assert a == b and fast._out == loop._out and max(fast._out) > 0
    assert fast._next == loop._next and fast._state == loop._state


def test_the_instruments_straight_line_read_is_the_chains_reads_to_the_bit():
    """The instruments read both chains and the gauges' strains in one generated function:
    over a run's samples (values of the mechanism's sample layout, a jittered clock), the
    same displacement and strain readings, noise streams and clip counts as the chains'
    own loops reading the gauges' true strains."""
    model = load_model(config_path("gripper.yaml"))
    fast = Instruments(model, model.spec.sensors, seed=5)
    slow = Instruments(model, model.spec.sensors, seed=5)
    assert "read" in vars(fast) and fast.strain is not None and fast.strain.k >= 2
    for ch in (slow.displacement, slow.strain):         # the loops, as before
        ch.read = Chain.read.__get__(ch)
    rng = np.random.default_rng(8)
    n = 3 * (3 * len(model.hinges) + len(model.actuator_names)) + 3
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, 2500))
    scale = np.where(np.arange(n) < n - 3, 1e-3, 1e-5)
    for tk in t.tolist():
        values = (rng.normal(size=n) * scale).tolist()
        d, s = slow.displacement.read(tk, (values[slow.index],))[0], \
            slow.strain.read(tk, slow.true_strain(values))
        assert fast.read(tk, values) == (d, s)
    for a, b in ((fast.displacement, slow.displacement), (fast.strain, slow.strain)):
        assert (a._state, a._next, a._out) == (b._state, b._next, b._out)
