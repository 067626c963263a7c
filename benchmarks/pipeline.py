#!/usr/bin/env python3
"""Speed of the ``flexgripper run`` pipeline against the engine alone, in the same run.

Each line is one closed-loop run of --duration simulated seconds at 1 kHz on the
in-process bus, with one more part of the pipeline than the line before, and its
real-time factor (simulated time / wall time, the median of --repeat runs):

1. the engine alone: set_force + step every 1 ms (the device's own work);
2. the device node: joint_states, point_c, point_c_measured and strain every sample
   (through its sensors), no controller;
3. + the controller node (the designed controller answering every sample);
4. + the recorder (every message encoded as CDR and written to an MCAP bag);
5. + the run's log and the re-simulation between the samples (``flexgripper run`` itself;
   lines 4 and 5 hand the bag, the markers and the re-simulation to a second process, as a
   run does on a machine of two CPUs: flexgripper.standalone_offload);
6. line 5 in one process: the baseline of the second process, in the same run;
7. line 6 with every sample's traffic as messages on the bus (a listener of the
   benchmark's own turns flexgripper.standalone_tick's numbers off): the baseline of the
   numeric path, in the same run.

The last column is each line's ratio to the engine alone. Medians: the machines are shared
and noisy.

    python benchmarks/pipeline.py [--duration 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from flexgripper.analysis.resim import BetweenSamples, between_engine  # noqa: E402
from flexgripper.cli.run import FINE_DT  # noqa: E402
from flexgripper.dynamics import Engine  # noqa: E402
from flexgripper.standalone import (RunLog, Standalone, controller_parameters,  # noqa: E402
                                    sim_parameters)


def engine_alone(duration: float) -> float:
    s = Standalone(params=sim_parameters())
    sim = Engine.build(s.model).new()
    dt, n = 1e-3, int(round(duration * 1e3))
    forces = [[0.02 + 0.01 * (k % 7) / 7] for k in range(n)]
    t0 = time.perf_counter()
    for f in forces:
        sim.set_force(f)
        sim.step(dt)
    return time.perf_counter() - t0


def pipeline(duration: float, controller: bool, record: bool, full: bool,
             messages: bool = False, offload: bool | None = None) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        windows = [(0.01, duration)]
        s = Standalone(params=sim_parameters(),
                       controller=controller_parameters() if controller else None,
                       record=os.path.join(tmp, "bag") if record else None,
                       log=RunLog(keep=windows, segments=[0.01]) if full else None,
                       offload=offload)
        if messages:
            s.bus.listen(lambda *a: None, topics=["/benchmark/nothing"])
        if controller:
            s.setpoint_at(0.01, 2e-5)
        else:
            s.command_at(0.01, [0.02])
        if full:
            s.resimulate(BetweenSamples(between_engine(s.model, FINE_DT), duration, windows,
                                        FINE_DT))
        t0 = time.perf_counter()
        s.run(duration)
        if full:
            s.between.finish()
        wall = time.perf_counter() - t0
        s.close()
        return wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=2.0, help="[s] simulated per run")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    T = args.duration
    cases = [
        ("engine alone (set_force + step)", lambda: engine_alone(T)),
        ("device node, open loop", lambda: pipeline(T, False, False, False)),
        ("+ controller node", lambda: pipeline(T, True, False, False)),
        ("+ recorder (CDR, MCAP)", lambda: pipeline(T, True, True, False)),
        ("+ log, between samples (run)", lambda: pipeline(T, True, True, True)),
        ("the run in one process", lambda: pipeline(T, True, True, True, False, False)),
        ("the run, samples as messages", lambda: pipeline(T, True, True, True, True, False)),
    ]
    print(f"closed loop at 1 kHz, {T:g} s simulated per run, median of {args.repeat}")
    print(f"{'':34s} {'wall s':>8s} {'x real time':>12s} {'vs engine':>10s}")
    base = None
    for name, fn in cases:
        wall = statistics.median(fn() for _ in range(args.repeat))
        base = base or wall
        print(f"{name:34s} {wall:8.3f} {T / wall:12.1f} {base / wall:10.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
