"""The sim node's real-time budget: what one tick of the device costs, part by part.

    python benchmarks/sim_tick.py [--repeat N] [--ros]

Prints the median cost [us] of each part of a 1 kHz tick in ``elapsed`` mode -- the
engine step, building joint_states and point_c, the markers and the diagnostics -- and,
as the baseline in the same run, the markers built as message objects (what the node did
before the CDR template), with the ratio. With ``--ros`` (a sourced ROS 2 Jazzy
environment) it also times the rclpy side: filling the rclpy messages and publishing
them on a real publisher (no subscriber), and the markers' bytes published raw.
Medians: the machines are shared and noisy.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))    # this checkout's


def median_us(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def device(msgs, **kw):
    from flexgripper.mechanism import load_model
    from flexgripper.nodes.device import DeviceNode
    from flexgripper.nodes.params import SIM_PARAMS, validate
    from flexgripper.paths import config_path

    model = load_model(config_path("gripper.yaml"))
    node = DeviceNode(model, validate({}, SIM_PARAMS), msgs, **kw)
    node.on_timer(0)
    node.sim.set_force([0.05])
    return node


def core(n: int) -> None:
    from flexgripper import msgs
    from flexgripper.nodes.markers import MarkerTemplate, marker_array, marker_geometry

    node = device(msgs)
    k = [0]

    def tick():
        k[0] += 1
        node.on_timer(k[0] * 1_000_000)

    base, off, G, rings = marker_geometry(node.model, node.point_name)
    u = node.sim.state()[:node.model.ndof]
    tpl_pts = MarkerTemplate(node.model, node.point_name, node.frame).points(u, 50.0)

    def objects():            # the baseline: the array as message objects, then CDR
        msgs.to_cdr(marker_array(msgs, rings, tpl_pts, 0, node.frame))

    rows = [("tick (step + joint_states + point_c)", median_us(tick, n)),
            ("  engine step (1 ms)", median_us(lambda: node.sim.step(1e-3), n)),
            ("  joint_states + point_c", median_us(lambda: node.state_messages(0), n)),
            ("markers (CDR template)", median_us(lambda: node.markers(0), n // 5)),
            ("diagnostics", median_us(lambda: node.diagnostics(0), n // 5))]
    base_us = median_us(objects, max(20, n // 50))
    print(f"device logic, flexgripper.msgs ({n} repeats, medians):")
    for name, us in rows:
        print(f"  {name:40s} {us:9.1f} us")
    mk = rows[3][1]
    print(f"  {'markers as message objects (baseline)':40s} {base_us:9.1f} us   "
          f"template {base_us / mk:.0f}x faster")


def ros(n: int) -> None:
    from flexgripper.ros.timing import publish_costs    # the only rclpy import: ros/

    print(f"rclpy ({n} repeats, medians):")
    for name, us in publish_costs(device, median_us, n):
        print(f"  {name:40s} {us:9.1f} us")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5000, help="timed calls per part")
    ap.add_argument("--ros", action="store_true", help="also time the rclpy side")
    a = ap.parse_args()
    np.seterr(all="raise")
    core(a.repeat)
    if a.ros:
        ros(a.repeat)


if __name__ == "__main__":
    main()
