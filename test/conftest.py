"""Shared test setup: a private FEM cache for the session, so that results never come from
(or go to) the user's cache and each FEM shape is solved once per test run."""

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


def wait_for(predicate, timeout=10.0, poll=0.002):
    """Poll ``predicate`` until it holds or ``timeout`` [s] passes; its last value."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll)
    return predicate()
