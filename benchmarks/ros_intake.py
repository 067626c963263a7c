#!/usr/bin/env python3
"""What a 1 kHz subscription costs a node over rclpy: a wake of the executor per message,
against the node's own intake thread (flexgripper.ros.intake), in the same run.

    python benchmarks/ros_intake.py [--seconds 5] [--rate 1000] [--repeat 3]

Needs a sourced ROS 2 Jazzy environment. A talker process publishes point_c's
PoseStamped at ``--rate`` with point_c's QoS (sensor data); in this process a node with
what the controller node has besides its feedback (its parameter services and a 1 Hz
timer, spun by a SingleThreadedExecutor) takes them:

1. the executor: the subscription in the node's default callback group (how the nodes
   took their high-rate topics before);
2. the intake: the same subscription served by an :class:`~flexgripper.ros.intake.Intake`
   thread, the executor still spinning for the timer and the services.

Per case: the messages taken, this process's CPU time per message [us] and as a share of
one core (process time over wall time), medians of ``--repeat`` runs of ``--seconds``
each, taken in turn; the last column is the executor's cost over the intake's. The
machines are shared and noisy: compare within one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import subprocess
import sys
import threading
import time

TALKER = """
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


def one(mode: str, rate: float, seconds: float) -> tuple[int, float, float]:
    """(messages taken, CPU [s] of this process, wall [s]) of one case."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor

    from flexgripper.ros.common import qos_for
    from flexgripper.ros.intake import Intake

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("intake_bench", context=context)
    node.create_timer(1.0, lambda: None)
    got = [0]

    def take(msg):
        got[0] += 1
    intake = Intake(node, "bench_intake", served=(mode == "intake"))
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
    talker = subprocess.Popen([sys.executable, "-c", TALKER, str(rate), str(seconds)],
                              env=os.environ)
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0, help="[s] the talker's run per case")
    ap.add_argument("--rate", type=float, default=1000.0, help="[Hz] the talker's rate")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case, taken in turn")
    a = ap.parse_args(argv)
    if importlib.util.find_spec("rclpy") is None:
        print("rclpy is not importable: source a ROS 2 Jazzy environment first",
              file=sys.stderr)
        return 2
    runs = {"executor": [], "intake": []}
    for _ in range(a.repeat):
        for mode in runs:
            runs[mode].append(one(mode, a.rate, a.seconds))
    print(f"a {a.rate:g} Hz PoseStamped subscription, {a.seconds:g} s per run, "
          f"median of {a.repeat}")
    print(f"{'':10s} {'messages':>9s} {'us CPU/msg':>11s} {'% of a core':>12s} "
          f"{'vs intake':>10s}")
    cost = {m: statistics.median(c / max(n, 1) for n, c, _ in r) for m, r in runs.items()}
    for mode, r in runs.items():
        n = statistics.median(n for n, _, _ in r)
        share = statistics.median(100.0 * c / w for _, c, w in r)
        print(f"{mode:10s} {n:9.0f} {cost[mode] * 1e6:11.1f} {share:12.1f} "
              f"{cost[mode] / cost['intake']:10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
