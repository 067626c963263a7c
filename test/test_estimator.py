"""The Kalman estimator: the variance it predicts, on its own model and in the loop; no bias
when the device is unlike the model; the separation of its poles; refusal of a filter that
destabilises part of the uncertainty set."""

import numpy as np
import pytest

from flexgripper.control.controller import design_controller, discretize
from flexgripper.control.estimator import design_estimator, loop_radius
from flexgripper.control.identified import load_identified
from flexgripper.control.plants import scaled_plant
from flexgripper.errors import InputError
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

TS, NOISE = 1e-3, 14.35e-9
KALMAN = {"estimator": "kalman"}


@pytest.fixture(scope="module")
def plant():
    return load_identified(config_path("identified_tf.yaml")).tf


def test_variance_falls_by_the_predicted_amount_on_the_filters_own_model(plant):
    """Simulate the model the filter assumes (its force disturbance a random walk of the
    given intensity, white noise of the given RMS) and run the filter on it: the error of
    its estimate has the variance it predicts, R / reduction."""
    est = design_estimator(plant, TS, NOISE, 1e-5)
    rng = np.random.default_rng(0)
    run, x = est.new(), np.zeros(est.A.shape[0])
    err, N = [], 200_000
    u = 0.02 * np.sign(np.sin(np.arange(N) * 2e-3))       # a slow square wave of force
    for k in range(N):
        y = NOISE * float(est.C @ x)                      # (the model's output, in metres)
        yhat = run.update(y + NOISE * rng.standard_normal(), u[k - 1] if k else 0.0)
        err.append(yhat - y)
        w = np.zeros_like(x)
        w[-1] = rng.standard_normal()                     # one step of the walk
        x = est.A @ x + est.B * u[k] + w
    var = np.var(err[1000:])
    assert var == pytest.approx(est.predicted_variance, rel=0.03)
    assert NOISE ** 2 / var == pytest.approx(est.reduction, rel=0.03)
    assert est.reduction > 10                             # it does filter


def test_in_the_loop_at_rest_the_error_has_the_lyapunov_variance(plant):
    """On the device (the default capacitive sensor, no force disturbance): the estimate's
    error at rest has the variance of the filter's error dynamics driven by the sensor's
    noise alone (error_variance), and is several times below the sensor's."""
    sp = sim_parameters(overrides={"marker_rate": 0.0, "noise_seed": 5})
    s = Standalone(params=sp, controller=controller_parameters(overrides=KALMAN))
    truth, est = {}, {}
    s.bus.listen(lambda t, m, now: truth.__setitem__(now, m.pose.position.x),
                 topics=["/gripper/point_c"])
    s.bus.listen(lambda t, m, now: est.__setitem__(now, s.controller.y),
                 topics=["/gripper/force_command"])
    s.setpoint_at(0.0, 2e-5)
    s.run(4.0)
    rest = sorted(k for k in est if k > 0.1e9)
    x0 = s.controller.controlled.rest
    e = np.array([est[k] - (truth[k] - x0) for k in rest])
    f = s.controller.estimator.d
    assert np.std(e) == pytest.approx(np.sqrt(f.error_variance(f.R)), rel=0.08)
    assert np.std(e) < 0.2 * np.sqrt(f.R)


def test_no_bias_when_the_device_is_stiffer_than_the_model(plant):
    """The filter made from a model 10 % softer than the device: its force disturbance takes
    up the difference, and at rest the estimate agrees with the truth (the loop holds the
    setpoint on the device, not on the model)."""
    sp = sim_parameters(overrides={"marker_rate": 0.0, "sensors": "ideal"})
    s = Standalone(params=sp, controller=controller_parameters(overrides=KALMAN),
                   plant=scaled_plant(plant, gain=1.1))
    s.setpoint_at(0.0, 2e-5)
    log = s.run(1.5)
    c = s.controller
    assert c.y == pytest.approx(log.y[-1], abs=2e-10)      # 1e-5 of the setpoint
    assert log.y[-1] == pytest.approx(2e-5, rel=1e-4)
    K_model = c.design.K_dc
    # the disturbance explains the force the model would not need: u K_model (1 + d/u) = y
    assert (c.last_u + c.estimator.disturbance) * K_model == pytest.approx(2e-5, rel=1e-3)


def test_on_the_nominal_plant_the_loop_poles_separate(plant):
    """Separation: with the model as the plant, the loop's poles are the designed loop's and
    the filter's error dynamics' ((I - K C) A): the radius is the larger of the two."""
    d = design_controller(plant, TS, 0.0, 0.5, 0.01)
    est = design_estimator(plant, TS, NOISE, 1e-5)
    b, a = discretize(plant, TS)
    nominal = loop_radius(est, d.feedback_tf, [(b, a)])[0]
    import control

    design_loop = control.feedback(d.feedback_tf * control.tf(b, a, TS), 1)
    F = (np.eye(est.A.shape[0]) - np.outer(est.K, est.C)) @ est.A
    expect = max(np.abs(control.poles(design_loop)).max(), np.abs(np.linalg.eigvals(F)).max())
    assert nominal == pytest.approx(expect, rel=1e-7)   # (eigenvalues of a polynomial)


def test_a_filter_that_destabilises_is_refused_naming_the_parameter():
    with pytest.raises(InputError, match="estimator_disturbance: 0.0001 N/sqrt"):
        Standalone(params=sim_parameters(overrides={"marker_rate": 0.0}),
                   controller=controller_parameters(overrides={
                       **KALMAN, "estimator_disturbance": 1e-4}))
    with pytest.raises(InputError, match="must be > 0"):
        design_estimator(load_identified(config_path("identified_tf.yaml")).tf, TS, 0.0, 1e-5)
