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
   thread, the executor still spinning for the timer and the services
   (:func:`flexgripper.ros.timing.subscription_cost`).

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
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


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
    from flexgripper.ros.timing import subscription_cost     # (the rclpy side: ros/)

    runs = {"executor": [], "intake": []}
    for _ in range(a.repeat):
        for mode in runs:
            runs[mode].append(subscription_cost(mode == "intake", a.rate, a.seconds))
            if runs[mode][-1][0] == 0:
                print(f"{mode}: no message of the talker arrived (is the talker's ROS "
                      f"environment this one's? ROS_DOMAIN_ID, RMW_IMPLEMENTATION)",
                      file=sys.stderr)
                return 1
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
