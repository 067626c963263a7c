"""Shared test setup: a private FEM cache for the session, so that results never come from
(or go to) the user's cache and each FEM shape is solved once per test run."""

import contextlib
import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_fem_cache(tmp_path_factory):
    old = os.environ.get("FLEXGRIPPER_CACHE")
    os.environ["FLEXGRIPPER_CACHE"] = str(tmp_path_factory.mktemp("fem-cache"))
    yield
    if old is None:
        os.environ.pop("FLEXGRIPPER_CACHE", None)
    else:
        os.environ["FLEXGRIPPER_CACHE"] = old


def closed_loop_run(bag, setpoints, duration, sim=None):
    """A closed-loop run of the standalone device recorded to ``bag``, setpoints (time [s],
    value [m]), ``sim``: sim parameters over the defaults; returns the runner (its own log
    is the known answer)."""
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    with Standalone(record=bag, controller=controller_parameters(),
                    params=sim_parameters(overrides=sim) if sim else None) as s:
        for t, v in setpoints:
            s.setpoint_at(t, v)
        s.run(duration)
    return s


@pytest.fixture()
def ros(request):
    """An rclpy context on the test module's ``ROS_DOMAIN`` (77 by default), with a
    multi-threaded executor spinning in a thread; ``add(node)`` puts a node on it. Only the
    ROS tests use it, after their importorskip of rclpy."""
    import threading

    import rclpy
    from rclpy.executors import MultiThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=getattr(request.module, "ROS_DOMAIN", 77))
    executor = MultiThreadedExecutor(context=context)
    stop = threading.Event()

    def spin():                       # until told: shutting down an executor that spins in
        while not stop.is_set():      # another thread races with rclpy's own teardown
            executor.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin, daemon=True)
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node
    thread.start()
    yield context, add
    stop.set()
    thread.join(timeout=10)           # the spin loop is out before anything goes
    executor.shutdown()
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown(context=context)


@contextlib.contextmanager
def launched(*args, env=None):
    """``ros2 launch flexgripper gripper.launch.py ARGS`` in a session of its own, stopped
    as Ctrl-C stops it (SIGINT to the group; SIGKILL if it hangs) when the block ends;
    yields the process (its output, after: ``.output``). Skips the test when the package
    is not built in the sourced ROS workspace (colcon build)."""
    import signal
    import subprocess

    try:
        from ament_index_python.packages import get_package_share_directory
        get_package_share_directory("flexgripper")
    except Exception:
        pytest.skip("flexgripper is not installed in the ROS workspace (colcon build)")
    proc = subprocess.Popen(["ros2", "launch", "flexgripper", "gripper.launch.py", *args],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        yield proc
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.output = proc.communicate(timeout=20)[0]
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.output = proc.communicate()[0]


def setpoint_steps(env, hold: float):
    """A client of the launched nodes: setpoints 20, 40, 20 um, each ``hold`` [s] of the
    point_c stamps after the one before (a loaded machine may see point_c late: the schedule
    follows what it saw, not a fixed table), then 1.5 s more for a diagnostics report; the
    finished process."""
    import subprocess
    import sys

    script = (
        "import time, rclpy\n"
        "from geometry_msgs.msg import PoseStamped\n"
        "from rclpy.qos import qos_profile_sensor_data\n"
        "from std_msgs.msg import Float64\n"
        "rclpy.init(); n = rclpy.create_node('steps', namespace='gripper')\n"
        "last = [0]\n"
        "n.create_subscription(PoseStamped, 'point_c', lambda m: last.__setitem__(0, "
        "m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec), qos_profile_sensor_data)\n"
        "pub = n.create_publisher(Float64, 'setpoint', 10)\n"
        "end = time.monotonic() + 120\n"
        # the controller and the recorder must have discovered the publisher, or the
        # first setpoints are lost (volatile QoS) before anyone listens
        "while pub.get_subscription_count() < 2 and time.monotonic() < end:\n"
        "    rclpy.spin_once(n, timeout_sec=0.01)\n"
        "t = 0.01\n"
        "for r in (2e-5, 4e-5, 2e-5, None):\n"
        "    while last[0] < t and time.monotonic() < end:\n"
        "        rclpy.spin_once(n, timeout_sec=0.01)\n"
        f"    t = last[0] + {hold!r}\n"
        "    if r is not None: pub.publish(Float64(data=r))\n"
        "t_end = time.monotonic() + 1.5\n"
        "while time.monotonic() < t_end:\n"
        "    rclpy.spin_once(n, timeout_sec=0.01)\n"
        "print('sim time', last[0])\n")
    return subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=180)


def calls_of(monkeypatch, cls, name: str) -> list:
    """The argument tuples (self left out) of every call of ``cls.name`` from now on in
    this process, which still makes them (a process forked after keeps its own list)."""
    calls, real = [], getattr(cls, name)
    monkeypatch.setattr(cls, name, lambda self, *a: calls.append(a) or real(self, *a))
    return calls


def wait_for(predicate, timeout=10.0, poll=0.002):
    """Poll ``predicate`` until it holds or ``timeout`` [s] passes; its last value."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return predicate()


STEPS = ((0.01, 20e-6), (0.06, 40e-6), (0.11, 20e-6))
MS = 1_000_000


def lockstep_against_in_process(ros, ctrl_params: dict, sim_params: dict,
                                mechanism=None, controller=None):
    """The controller node and the sim node in lockstep over rclpy (ROS parameters
    ``ctrl_params``, ``sim_params``; use_sim_time and step_mode set here) through the three
    steps of STEPS, then the in-process run with the same setpoint instants (mechanism,
    controller overrides ``controller``). Checks that no sample is lost or late, and returns
    (stamps [ns], the ROS point C x, the in-process one, the setpoints adopted, rest x)."""
    import numpy as np
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Float64

    from flexgripper.ros.controller_node import ControllerRosNode
    from flexgripper.ros.sim_node import SimNode
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    context, add = ros
    probe = add(rclpy.create_node("probe", namespace="gripper", context=context))
    got = []
    probe.create_subscription(PoseStamped, "point_c", lambda m: got.append(
        (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.pose.position.x)),
        qos_profile_sensor_data)
    pub = probe.create_publisher(Float64, "setpoint", 10)
    ctrl = add(ControllerRosNode(context=context, parameter_overrides=[
        Parameter("use_sim_time", value=True)] + [
        Parameter(k, value=v) for k, v in ctrl_params.items()]))
    sim = add(SimNode(context=context, parameter_overrides=[
        Parameter("step_mode", value="lockstep")] + [
        Parameter(k, value=v) for k, v in sim_params.items()]))
    for t, r in STEPS:
        assert wait_for(lambda: got and got[-1][0] >= t * 1e9, 60.0)
        pub.publish(Float64(data=r))
    assert wait_for(lambda: got and got[-1][0] >= 0.16e9, 60.0)
    ros_y = dict(got)
    stamps = sorted(s for s in ros_y if s <= 0.16e9)
    assert stamps == [stamps[0] + k * MS for k in range(len(stamps))]   # none lost
    assert sim.logic.gate.late == 0 and sim.logic.refused == 0
    adopted = list(ctrl.logic.adopted)[1:]
    assert [v for _, v in adopted] == [v for _, v in STEPS]
    run = Standalone(mechanism, params=sim_parameters(),
                     controller=controller_parameters(overrides=controller))
    for stamp, value in adopted:          # between the sample before and the one it answered
        run.setpoint_at((stamp - MS // 2) * 1e-9, value)
    log = run.run(0.1605)
    ref = {int(round(t * 1e9)): y + run.controlled.rest for t, y in zip(log.t, log.y)}
    return (stamps, np.array([ros_y[s] for s in stamps]), np.array([ref[s] for s in stamps]),
            adopted, run.controlled.rest)


def modal_reference(M, K, B, G, row, inputs, dt, tau=None):
    """``row`` @ u at t_k = k dt from rest, the inputs ``inputs[k]`` (on the columns of G)
    held over [t_k, t_k+1) -- or, with ``tau``, reached along a first-order lag -- by an
    implementation of its own: the generalised eigenproblem (scipy eigh; the damping is
    proportional, so the modes decouple) and each mode's small block exponential (scipy
    expm). One expm of the whole first-order system is good to about 1e-6 only: its MHz
    modes make it stiff, and its rounding varies with the BLAS threads."""
    import numpy as np
    import scipy.linalg as sl

    lam, V = sl.eigh(K, M)                              # V^T M V = I
    C = V.T @ B @ V
    assert np.max(np.abs(C - np.diag(np.diag(C)))) < 1e-8 * np.max(np.abs(np.diag(C)))
    G = np.asarray(G, float).reshape(len(lam), -1)
    k = G.shape[1]
    b, c = V.T @ G, np.asarray(row) @ V
    lag = 0 if tau is None else k                       # the applied inputs' own states
    steps = []
    for w2, damp, bi in zip(lam, np.diag(C), b):
        Z = np.zeros((2 + lag + k, 2 + lag + k))
        Z[0, 1], Z[1, 0], Z[1, 1] = 1.0, -w2, -damp
        Z[1, 2:2 + k] = bi                              # the mode is driven by the applied
        if tau is not None:                             # inputs: f' = (u - f) / tau
            Z[2:2 + k, 2:2 + k] = -np.eye(k) / tau
            Z[2:2 + k, 2 + k:] = np.eye(k) / tau
        steps.append(sl.expm(Z * dt))
    E = np.array(steps)
    x = np.zeros((len(lam), 2 + lag))
    ys = []
    for u in np.asarray(inputs, float).reshape(len(inputs), k):
        ys.append(float(c @ x[:, 0]))
        full = np.concatenate([x, np.broadcast_to(u, (len(lam), k))], axis=1)
        x = np.einsum("nij,nj->ni", E[:, :2 + lag, :], full)
    ys.append(float(c @ x[:, 0]))
    return np.array(ys)
