"""What the nodes cost on the rclpy side: the sim node's tick (``benchmarks/sim_tick.py
--ros``: filling the rclpy messages, or packing CDR bytes, and publishing them on real
publishers, no subscriber), and a 1 kHz subscription served by the executor or by an intake
thread (``benchmarks/ros_intake.py``)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

__all__ = ["publish_costs", "subscription_cost"]

#: the talker of :func:`subscription_cost`, in a process of its own: point_c's message and
#: QoS at a rate, from when a subscriber has matched, for a time
_TALKER = """
import sys, time, rclpy
from geometry_msgs.msg import PoseStamped
from flexgripper.ros.common import qos_for
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("intake_bench_talker")
pub = node.create_publisher(PoseStamped, "/intake_bench/point_c", qos_for("point_c"))
end = time.monotonic() + 10.0
while pub.get_subscription_count() < 1 and time.monotonic() < end:
    time.sleep(0.01)
msg, period = PoseStamped(), 1.0 / rate
t = time.monotonic()
end = t + seconds
while t < end:
    t += period
    time.sleep(max(0.0, t - time.monotonic()))
    msg.header.stamp.nanosec = int(t * 1e9) % 1_000_000_000
    pub.publish(msg)
node.destroy_node()
rclpy.shutdown()
"""


def subscription_cost(served: bool, rate: float, seconds: float) -> tuple[int, float, float]:
    """(messages taken, CPU [s] of this process, wall [s]) of a node (a 1 Hz timer and its
    parameter services, spun by a SingleThreadedExecutor) taking point_c at ``rate`` from a
    talker process for ``seconds``: through its intake thread (``served``) or through the
    executor."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor

    from .common import qos_for
    from .intake import Intake

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("intake_bench", context=context)
    node.create_timer(1.0, lambda: None)
    got = [0]

    def take(msg):
        got[0] += 1
    intake = Intake(node, "bench_intake", served=served)
    intake.subscribe(PoseStamped, "/intake_bench/point_c", take, qos_for("point_c"))
    intake.start()
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(     # (this flexgripper, the talker's)
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    talker = subprocess.Popen([sys.executable, "-c", _TALKER, str(rate), str(seconds)],
                              env=env)
    while got[0] == 0 and talker.poll() is None:
        time.sleep(0.01)
    n0, c0, w0 = got[0], time.process_time(), time.monotonic()
    talker.wait()
    n1, c1, w1 = got[0], time.process_time(), time.monotonic()
    stop.set()
    spinner.join()
    intake.stop()
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return n1 - n0, c1 - c0, w1 - w0


def publish_costs(device, median_us, n: int) -> list:
    """[(part, median us)]: ``device(msgs, **kw)`` builds the device logic, ``median_us``
    times a callable ``n`` times."""
    import rclpy

    from .common import qos_for, ros_msgs, topic_class
    from .sample_bytes import SampleBytes

    rclpy.init()
    node = rclpy.create_node("sim_tick_benchmark", namespace="benchmark")
    try:
        dev = device(ros_msgs(), reuse_messages=True)
        # every topic a tick publishes (the sensors' too), and the markers
        pubs = {t: node.create_publisher(topic_class(t), t, qos_for(t))
                for t in [t for t, _ in dev.on_timer(0)] + ["markers"]}
        js, pc = dev.state_messages(0)
        data = dev.markers(0)[0][1]
        k = [0]

        def tick():
            k[0] += 1
            for topic, msg in dev.on_timer(k[0] * 1_000_000):
                pubs[topic].publish(msg)

        measured = dev.measured.messages(0.0, dev.values, 0, 0)
        as_bytes = SampleBytes(dev).tick

        def tick_bytes():
            k[0] += 1
            for topic, raw in as_bytes(k[0] * 1_000_000):
                pubs[topic].publish(raw)

        return [("tick with rclpy messages, published", median_us(tick, n)),
                ("tick as CDR bytes, published", median_us(tick_bytes, n)),
                ("  joint_states + point_c (rclpy)",
                 median_us(lambda: dev.state_messages(0), n)),
                ("  the sensors' messages (rclpy)",
                 median_us(lambda: dev.measured.messages(0.0, dev.values, 0, 0), n)),
                ("  publish the sensors' messages", median_us(
                    lambda: [pubs[t].publish(m) for t, m in measured], n)),
                ("  publish joint_states", median_us(lambda: pubs["joint_states"].publish(js), n)),
                ("  publish point_c", median_us(lambda: pubs["point_c"].publish(pc), n)),
                ("markers rendered + published raw",
                 median_us(lambda: pubs["markers"].publish(dev.markers(0)[0][1]), n // 5)),
                ("  publish markers' bytes",
                 median_us(lambda: pubs["markers"].publish(data), n // 5))]
    finally:
        node.destroy_node()
        rclpy.shutdown()
