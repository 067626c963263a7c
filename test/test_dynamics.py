"""The real-time engine: exact ZOH, reduction with static correction, bad input."""


import numpy as np
import pytest
import yaml
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from flexgripper.dynamics import CommandError, Engine, oscillator_zoh
from flexgripper.mechanism import assemble, load_model, parse_mechanism, static_response
from flexgripper.paths import config_path


@pytest.fixture(scope="module")
def model():
    return load_model(config_path("gripper.yaml"))


@pytest.fixture(scope="module")
def undamped():
    d = yaml.safe_load(config_path("gripper.yaml").read_text())
    d["damping"] = {"model": "modal", "ratios": 0.0}
    return assemble(parse_mechanism(d))


@pytest.mark.parametrize("w, z, h", [(2 * np.pi * 900, 0.01, 1e-3), (6e5, 0.3, 1e-5),
                                     (1e4, 1.0, 1e-3), (1e4, 1 + 1e-9, 1e-3), (3e5, 4.0, 2e-5),
                                     (2e6, 1.4, 1e-3), (50.0, 0.0, 0.37)])
def test_zoh_is_the_matrix_exponential(w, z, h):
    E, G = oscillator_zoh(np.array([w]), np.array([z]), h)
    Aa = np.zeros((3, 3))
    Aa[:2, :2] = [[0, 1], [-w * w, -2 * z * w]]
    Aa[1, 2] = 1.0
    X = expm(Aa * h)
    np.testing.assert_allclose(E[:, :, 0], X[:2, :2], rtol=1e-9, atol=1e-12 * np.abs(X).max())
    # expm itself is accurate to ~1e-16 of its largest entry; so is the comparison
    np.testing.assert_allclose(G[:, 0], X[:2, 2], rtol=1e-8, atol=1e-14 * np.abs(X).max() * h)


@pytest.mark.parametrize("kw", [dict(), dict(full=True), dict(modes=5)])
def test_step_response_settles_on_the_static_solution(model, kw):
    eng = Engine.build(model, **kw)
    sim = eng.new()
    f = np.array([0.05])
    sim.set_force(f)
    sim.advance(2.0, 1e-3)            # 2 s: ~35 decay times of the first mode
    st = static_response(model, f)
    out = sim.outputs()
    np.testing.assert_allclose(out.points["C"], st.outputs["C"], rtol=1e-9)
    for h in model.hinges:
        np.testing.assert_allclose(out.hinge_load[h.name], st.hinge_load[h.name], rtol=1e-8,
                                   atol=1e-12)
        assert out.stress_ratio[h.name] == pytest.approx(st.stress_ratio[h.name], rel=1e-8)
    # one enormous exact step lands on it too
    sim.reset()
    sim.set_force(f)
    sim.step(10.0)
    np.testing.assert_allclose(sim.outputs().points["C"], st.outputs["C"], rtol=1e-10)


def test_undamped_energy_is_conserved(undamped):
    eng = Engine.build(undamped, full=True)
    sim = eng.new()
    sim.set_force([0.05])
    sim.advance(3.1e-4, 1e-5)
    sim.set_force([0.0])               # now free: energy must stay put
    M, K = undamped.M, undamped.K
    n = undamped.ndof

    def energy():
        x = sim.state()
        return 0.5 * x[n:] @ M @ x[n:] + 0.5 * x[:n] @ K @ x[:n]

    e0 = energy()
    assert e0 > 0
    for _ in range(20):
        sim.advance(5e-4, 1e-5)
        assert energy() == pytest.approx(e0, rel=1e-11)


def test_result_does_not_depend_on_how_time_is_cut(model):
    eng = Engine.build(model, full=True)
    a, b, c = eng.new(), eng.new(), eng.new()
    for s in (a, b, c):
        s.set_force([0.03])
        s.step(2e-4)
    a.step(1e-3)
    for _ in range(100):
        b.step(1e-5)
    rng = np.random.default_rng(3)
    cuts = np.diff(np.sort(np.concatenate([[0, 1e-3], rng.uniform(0, 1e-3, 37)])))
    for dt in cuts:                    # a jittering timer
        c.step(float(dt))
    scale = np.abs(a.z).max()
    np.testing.assert_allclose(b.z, a.z, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(c.z, a.z, rtol=0, atol=1e-12 * scale)


def test_reduced_model_keeps_the_first_modes_and_the_dc_gain(model):
    full = Engine.build(model, full=True)
    red = Engine.build(model)
    assert red.size < full.size
    np.testing.assert_allclose(red.omega, full.omega[:red.size])
    f = np.array([0.04])
    np.testing.assert_allclose(red.static_outputs(f), full.static_outputs(f), rtol=1e-9,
                               atol=1e-15)
    ta = red.new().run(np.tile(f, (3000, 1)), 1e-5)
    tb = full.new().run(np.tile(f, (3000, 1)), 1e-5)
    peak = np.abs(tb.outputs).max()
    assert np.abs(ta.outputs - tb.outputs).max() < 2e-3 * peak


def test_against_an_independent_integrator(model):
    """solve_ivp (Radau) on M u'' + B u' + K u = B_u f, the same M, B, K."""
    eng = Engine.build(model, full=True)
    sim = eng.new()
    f = np.array([0.05])
    sim.set_force(f)
    T = 1e-3
    sim.advance(T, 1e-4)
    n = model.ndof
    Minv = np.linalg.inv(model.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ model.K, -Minv @ model.B]])
    b = np.concatenate([np.zeros(n), Minv @ model.input_matrix @ f])
    scale = np.concatenate([np.full(n, 1e-6), np.full(n, 1e-2)])    # m or rad; m/s or rad/s
    ivp = solve_ivp(lambda t, x: A @ x + b, (0, T), np.zeros(2 * n), method="Radau",
                    rtol=1e-6, atol=1e-6 * scale, jac=A)
    u = ivp.y[:n, -1]
    c = model.outputs["C"][0]
    assert sim.outputs().points["C"][0] == pytest.approx(c @ u, rel=1e-6)


def test_batch_run_equals_step_by_step(model):
    eng = Engine.build(model)
    a, b = eng.new(), eng.new()
    rng = np.random.default_rng(1)
    F = rng.uniform(-0.05, 0.4, (400, 1))       # some beyond the actuator's limits
    tr = b.run(F, 1e-4, record="all")
    rows = []
    for k in range(400):
        rows.append(eng.output_matrix @ a.z)
        a.set_force(F[k])
        a.step(1e-4)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-13 * np.abs(a.z).max())
    assert tr.saturated.sum() == np.sum((F < 0) | (F > 0.5))
    assert a.peak_stress_ratio == pytest.approx(b.peak_stress_ratio, rel=1e-9)
    # outputs sampled after each step (row 0 = before the first force was applied)
    np.testing.assert_allclose(tr.outputs[:, 1:], np.array(
        [eng.output_matrix @ z for z in _replay(eng, F)]).T, rtol=1e-9, atol=1e-18)


def _replay(eng, F):
    s = eng.new()
    out = []
    for k in range(F.shape[0]):
        s.set_force(F[k])
        s.step(1e-4)
        out.append(s.z.copy())
    return out


def test_bad_commands_keep_the_last_valid_one(model):
    sim = Engine.build(model).new()
    sim.set_force([0.1])
    for bad in ([float("nan")], [float("inf")], [0.1, 0.2], "strong", [], [10**400]):
        with pytest.raises(CommandError, match="^force: "):
            sim.set_force(bad)
        assert sim.command.tolist() == [0.1]
    assert sim.refused == 6
    st = sim.set_force([0.7])                 # above the actuator's 0.5 N
    assert st.saturated.tolist() == [True] and sim.command.tolist() == [0.5]
    st = sim.set_force([-1.0])                # a stack does not pull
    assert sim.command.tolist() == [0.0]
    with pytest.raises(CommandError, match="forces\\[2\\]"):
        sim.run([[0.1], [0.1], [np.nan]], 1e-4)
    with pytest.raises(CommandError, match="^forces: must be finite"):
        sim.run([[0.1], [10**400]], 1e-4)
    assert sim.time == 0.0                    # nothing was simulated


def test_yield_is_flagged(model):
    sim = Engine.build(model).new()
    sim.set_force([0.2])                      # the static response is below yield (0.334 N) ...
    sim.advance(0.01, 1e-5)                   # ... but the first overshoot is not
    assert sim.peak_stress_ratio > 1.0 and sim.yielded and sim.outputs().yielded
    sim.reset()
    assert not sim.yielded and sim.peak_stress_ratio == 0.0
    sim.set_force([0.1])
    sim.advance(0.01, 1e-5)
    assert not sim.yielded


def test_simulators_of_one_engine_are_independent(model):
    eng = Engine.build(model)
    a, b = eng.new(), eng.new()
    a.set_force([0.1])
    a.advance(1e-3, 1e-5)
    assert np.all(b.z == 0) and b.time == 0.0
    with pytest.raises(ValueError):
        eng.output_matrix[0, 0] = 1.0          # the shared model is read-only


def test_bad_engine_arguments(model):
    from flexgripper.errors import InputError
    with pytest.raises(InputError, match="modes"):
        Engine.build(model, modes=0)
    with pytest.raises(InputError, match="dt"):
        Engine.build(model).new().step(-1.0)
    with pytest.raises(InputError, match="duration"):
        Engine.build(model).new().advance(float("nan"), 1e-5)


@pytest.mark.parametrize("full", [False, True])
def test_peak_stress_between_samples_is_seen(model, full):
    """At 1 ms steps the 903 Hz mode peaks between samples; the peak must not be missed
    (the full model too, whose hinge modes up to MHz are not resolved inside a step)."""
    eng = Engine.build(model, full=full)
    fine, coarse = eng.new(), eng.new()
    for s, dt in ((fine, 1e-6), (coarse, 1e-3)):
        s.set_force([0.1])
        s.advance(0.03, dt)
    assert coarse.peak_stress_ratio == pytest.approx(fine.peak_stress_ratio, rel=0.02)
    batch = eng.new().run(np.full((30, 1), 0.1), 1e-3)
    assert batch.stress.max() == pytest.approx(fine.peak_stress_ratio, rel=0.02)
    jit = eng.new()                     # every step a new length: the other stepping path
    jit.set_force([0.1])
    for dt in np.random.default_rng(1).uniform(0.9e-3, 1.1e-3, 30):
        jit.step(float(dt))
    assert jit.peak_stress_ratio == pytest.approx(fine.peak_stress_ratio, rel=0.02)


@pytest.mark.parametrize("full", [False, True])
def test_stress_bound_holds_at_every_later_instant(model, full):
    """Engine.stress_bound bounds the stress after a state for as long as its force is
    held: random states against the stress sampled densely over many periods; the bound
    is attained by the static state (no motion, nothing to bound)."""
    eng = Engine.build(model, full=full)
    rng = np.random.default_rng(3)
    m, S = eng.size, eng.stress_matrix
    f0 = 2 * np.pi * model.frequencies[0]
    for _ in range(20):
        sim = eng.new()
        sim.run(rng.uniform(-0.1, 0.1, (rng.integers(1, 30), 1)), 1e-4)   # some state
        sim.set_force(rng.uniform(-0.1, 0.1, 1))
        z0 = sim.z.copy()
        bound = eng.stress_bound(z0[:, None])[0]
        tr = sim.run(np.full((4000, 1), sim.command), 2 * np.pi / f0 / 200)
        assert tr.stress.max() <= bound * (1 + 1e-12)
    rest = eng.new()
    rest.set_force([0.05])
    rest.z[:m] = (eng.modal_input @ rest.command) / eng.omega ** 2
    assert eng.stress_bound(rest.z[:, None])[0] == pytest.approx(
        np.abs(S @ rest.z).max(), rel=1e-12)


def test_peak_only_and_envelope_equal_the_fine_grid(model):
    """One 1 ms step with 100 instants checked inside equals 100 steps of 10 us: the peak
    stress (peak_only skips only steps whose bound cannot reach it) and the controlled
    output's extremes (envelope)."""
    eng = Engine.build(model, full=True)
    rng = np.random.default_rng(4)
    F = np.repeat(rng.uniform(-0.05, 0.1, (40, 1)), 25, axis=0)        # 1 s, held 25 ms
    ref = eng.new().run(np.repeat(F, 100, axis=0), 1e-5)
    for peak_only in (False, True):
        tr = eng.new().run(F, 1e-3, envelope=True, instants=100, peak_only=peak_only)
        assert tr.stress.max() == pytest.approx(ref.stress.max(), rel=1e-9)
        y = ref.outputs[0][1:].reshape(-1, 100)
        np.testing.assert_allclose(tr.low, y.min(axis=1), rtol=1e-9, atol=1e-18)
        np.testing.assert_allclose(tr.high, y.max(axis=1), rtol=1e-9, atol=1e-18)


def _two_actuators():
    d = yaml.safe_load(config_path("gripper.yaml").read_text())
    d["actuators"].append({"name": "side", "body": "lever_r", "point": [0.075e-3, 9.4e-3],
                           "direction": [1, 0], "force_limits": [-0.05, 0.05]})
    return assemble(parse_mechanism(d))


@pytest.mark.parametrize("which", ["gripper", "two actuators"])
def test_scalar_step_is_the_matrix_step(model, which):
    """The small model's step in Python floats (the bound deciding when the instants are
    evaluated) against the matrix step it replaces, under forces that change every step
    and saturate: the same states to round-off and the same peak stress, bit for bit."""
    from flexgripper.dynamics import simulator as engine_module

    mdl = model if which == "gripper" else _two_actuators()
    eng = Engine.build(mdl)
    na = len(mdl.actuator_names)
    rng = np.random.default_rng(7)
    F = rng.uniform(-0.1, 0.6, (3000, na))
    F[1000:1500] = F[1000]                                   # held: the bound skips
    sims = {}
    for scalar in (True, False):
        saved = engine_module.SCALAR_MODES
        engine_module.SCALAR_MODES = 8 if scalar else 0
        try:
            s = eng.new()
            s.step(1e-3)
            s.step(1e-3)
        finally:
            engine_module.SCALAR_MODES = saved
        assert (s._scalar is not None) == scalar
        Z = []
        for f in F:
            s.set_force(list(f))
            s.step(1e-3)
            Z.append(s.z.copy())
        sims[scalar] = (np.array(Z), s)
    (Za, a), (Zb, b) = sims[True], sims[False]
    np.testing.assert_allclose(Za, Zb, rtol=0, atol=1e-12 * np.abs(Zb).max())
    # the same instants checked: the peak of states equal to 1e-12 (not bit for bit: the
    # scalar and the matrix transitions round differently)
    assert a.peak_stress_ratio == pytest.approx(b.peak_stress_ratio, rel=1e-12)
    assert a.yielded == b.yielded
    np.testing.assert_array_equal(a.saturated, b.saturated)
    np.testing.assert_array_equal(a.command, b.command)


@pytest.mark.parametrize("modes", [1, 3, 8])
def test_the_generated_step_of_any_size_is_the_matrix_step(model, modes):
    """The unrolled step written for each model size (:mod:`flexgripper.dynamics.
    scalar_step`) against the matrix step, for 1, 3 and 8 integrated modes under forces
    that change every step, then held: the same states to round-off, the same peak; and
    the unrolled held force of one actuator is held_force's, bit for bit."""
    from flexgripper.dynamics import simulator as engine_module
    from flexgripper.dynamics.scalar_step import held_force

    eng = Engine.build(model, modes=modes)
    F = np.random.default_rng(modes).uniform(0.0, 0.5, 600)
    F[300:] = F[300]
    runs = []
    for scalar_modes in (8, 0):
        saved = engine_module.SCALAR_MODES
        engine_module.SCALAR_MODES = scalar_modes
        try:
            s = eng.new()
            s.prepare(1e-3)
        finally:
            engine_module.SCALAR_MODES = saved
        assert (s._scalar is not None) == (scalar_modes == 8)
        Z = []
        for f in F:
            s.set_force([float(f)])
            s.step(1e-3)
            Z.append(s.z.copy())
        runs.append((np.array(Z), s))
    (Za, a), (Zb, b) = runs
    assert np.abs(Za).max() > 0
    np.testing.assert_allclose(Za, Zb, rtol=0, atol=1e-12 * np.abs(Zb).max())
    assert a.peak_stress_ratio == pytest.approx(b.peak_stress_ratio, rel=1e-12)
    bm, w2, per_newton = a._scalar_model
    for f in ([0.0], [0.25], [-1e-300], [0.5]):
        assert a._scalar.held(f) == held_force(f, a._scalar.gains, bm, w2,
                                               eng.stress_static, per_newton)


def test_a_copy_mid_run_goes_on_as_the_original(model):
    """copy.deepcopy of a simulator in the middle of a run (its generated step and the view
    of its state cached): the copy and the original, given the same forces, stay equal bit
    for bit, and stepping the copy leaves the original where it was."""
    import copy

    s = Engine.build(model).new()
    F = np.random.default_rng(7).uniform(0.0, 0.5, 200)
    for f in F[:100]:
        s.set_force([float(f)])
        s.step(1e-3)
    assert s._scalar is not None and s._zview is not None
    c = copy.deepcopy(s)
    before = s.z.copy()
    c.set_force([0.3])
    c.step(1e-3)
    assert np.array_equal(s.z, before) and not np.array_equal(c.z, before)
    c = copy.deepcopy(s)
    for f in F[100:]:
        for sim in (s, c):
            sim.set_force([float(f)])
            sim.step(1e-3)
        assert np.array_equal(s.z, c.z)
    assert (s.peak_stress_ratio, s.time) == (c.peak_stress_ratio, c.time)
    assert s.peak_stress_ratio > 0


def test_a_prepared_step_is_the_step_it_caches(model):
    """Simulator.prepare(dt) caches a step of dt before the first one: the same motion and
    peak stress (to round-off) as a simulator that builds its cache on the way, under
    forces that change every step; a bad dt is refused by name."""
    from flexgripper.errors import InputError

    eng = Engine.build(model)
    F = np.random.default_rng(11).uniform(0.0, 0.1, 200)
    a, b = eng.new(), eng.new()
    a.prepare(1e-3)
    with pytest.MonkeyPatch.context() as mp:   # its first step is the cached one
        mp.setattr(type(a), "_step_new_length",
                   lambda self, dt: pytest.fail("the prepared step was not cached"))
        a.set_force([F[0]])
        a.step(1e-3)
    b.set_force([F[0]])
    b.step(1e-3)
    for f in F[1:]:
        for s in (a, b):
            s.set_force([f])
            s.step(1e-3)
    np.testing.assert_allclose(a.z, b.z, rtol=1e-12, atol=1e-12 * np.abs(b.z).max())
    assert a.peak_stress_ratio == pytest.approx(b.peak_stress_ratio, rel=1e-12)
    assert a.time == b.time
    for bad in (0.0, -1e-3, float("nan"), 1):
        with pytest.raises(InputError, match="dt: must be a finite time > 0"):
            a.prepare(bad)
