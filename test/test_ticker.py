"""The sim node's tick thread (no ROS needed): an absolute schedule that neither drifts
nor bursts to catch up after a stall."""

import threading
import time

from flexgripper.ros.ticker import Ticker


def test_absolute_schedule_without_catch_up_bursts():
    ticks, period = [], 0.005

    def tick():
        ticks.append(time.monotonic())
        if len(ticks) == 5:
            time.sleep(0.05)                       # a stall of ten periods

    t = Ticker(period, tick, threading.Lock()).start()
    time.sleep(0.4)
    t.stop()
    n = len(ticks)
    time.sleep(0.03)
    assert len(ticks) == n                         # stop() ends the thread
    # never more ticks than the schedule allows (10 periods were lost to the stall) ...
    assert n <= round((0.4 - 0.05) / period) + 3, n
    # ... and after the stall at most one tick comes early, not ten
    d = [b - a for a, b in zip(ticks[5:], ticks[6:])]
    assert sum(x < 0.5 * period for x in d) <= 1, d[:5]
    assert n >= 20                                  # it ran (loose: a loaded machine)
