"""The in-process run's recording and re-simulation in a second process
(flexgripper.offload, flexgripper.standalone_offload) against one process: the same
messages, chunks and metadata.yaml (the diagnostics' wall-clock figures aside, which any two
runs differ in), the same result to the bit, and errors that are never lost."""

import gc
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader

from conftest import calls_of
from flexgripper import offload
from flexgripper.analysis.resim import BetweenSamples, between_engine
from flexgripper.cli.run import FINE_DT
from flexgripper.offload import Offload, OffloadError
from flexgripper.recording import BagReader
from flexgripper.standalone import RunLog, Standalone, controller_parameters, sim_parameters

pytestmark = pytest.mark.skipif(not offload.available(),
                                reason="no fork, or one CPU: a run keeps one process")

WINDOWS = [(0.01, 0.6), (0.8, 1.3)]


def _run(bag, handed: bool, duration=1.4, mechanism=None):
    s = Standalone(mechanism, params=sim_parameters(), record=bag,
                   controller=controller_parameters(), offload=handed,
                   log=RunLog(keep=WINDOWS, segments=[0.01, 0.8]))
    s.setpoint_at(0.01, 2e-5)
    s.setpoint_at(0.8, 3e-5)
    s.resimulate(BetweenSamples(between_engine(s.model, FINE_DT), duration, WINDOWS, FINE_DT,
                                chunk=512))
    s.run(duration)
    s.close()
    fine = s.between.finish()
    again = s.between.finish()                          # (asked again: the same)
    assert again.peak_stress_ratio == fine.peak_stress_ratio
    assert s.between.done == pytest.approx(duration, abs=1e-9)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(again.windows, fine.windows))
    return s, fine


def _chunks(bag):
    with open(bag / "bag_0.mcap", "rb") as f:
        return [(c.message_start_time, c.message_end_time)
                for c in make_reader(f).get_summary().chunk_indexes]


def _messages(bag):
    """Every message in file order; of diagnostics (their CPU time and real-time factor are
    the wall clock's) only topic and times."""
    with open(bag / "bag_0.mcap", "rb") as f:
        return [(ch.topic, m.log_time, m.publish_time,
                 None if ch.topic.endswith("diagnostics") else m.data)
                for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]


def test_a_handed_off_run_writes_the_same_bag_and_resimulates_the_same(tmp_path):
    """Two chunks and more, markers and diagnostics between the stretches of samples, two
    windows of fine samples across the re-simulation's batches: every byte of the bag
    folder, every bit of the result, the log and the nodes' state as in one process."""
    a, fine_a = _run(tmp_path / "one" / "bag", False)
    b, fine_b = _run(tmp_path / "two" / "bag", True)
    assert a._offload is None and b._offload is not None
    assert b._offload.pid is None                       # ended once both parts were done
    assert gc.get_freeze_count() == 0                   # (its collections frozen till then)
    one, two = tmp_path / "one" / "bag", tmp_path / "two" / "bag"
    assert sorted(os.listdir(one)) == sorted(os.listdir(two)) == ["bag_0.mcap", "metadata.yaml"]
    assert _messages(one) == _messages(two)
    assert (one / "metadata.yaml").read_text() == (two / "metadata.yaml").read_text()
    info = yaml.safe_load((tmp_path / "two" / "bag" / "metadata.yaml").read_text())
    assert info["rosbag2_bagfile_information"]["message_count"] > 5000
    chunks = [_chunks(one), _chunks(two)]
    assert chunks[0] == chunks[1] and len(chunks[0]) >= 2     # (ended where they end)
    for (ta, ya), (tb, yb) in zip(fine_a.windows, fine_b.windows):
        assert ta.size > 50_000 and np.array_equal(ta, tb) and np.array_equal(ya, yb)
    assert fine_a.peak_stress_ratio == fine_b.peak_stress_ratio > 0
    for key in fine_a.picture:
        assert np.array_equal(fine_a.picture[key], fine_b.picture[key])
    for key, value in a.log.arrays().items():
        assert np.array_equal(value, b.log.arrays()[key]), key
    assert a.log.logs == b.log.logs and a.bus.published == b.bus.published
    assert np.array_equal(a.device.sim.z, b.device.sim.z)


def test_a_long_run_hands_off_by_itself_and_a_short_one_does_not(tmp_path):
    from flexgripper.standalone import _HAND_OFF

    short = Standalone(params=sim_parameters(), record=tmp_path / "short")
    short.run(0.5)
    assert short._offload is None
    short.run(0.5 + _HAND_OFF - 0.01)                   # not quite enough more
    assert short._offload is None
    short.run(short.bus.now_ns * 1e-9 + _HAND_OFF)      # now it does
    assert short._offload is not None
    short.close()
    assert BagReader(tmp_path / "short").summary().message_count > 0
    kept = Standalone(params=sim_parameters(), record=tmp_path / "kept", offload=False)
    kept.run(_HAND_OFF)
    kept.close()
    assert kept._offload is None


def test_the_remote_resimulation_takes_the_commands_the_local_one_takes():
    """RemoteBetween's commands, handed over as arrays to ``add_many``, against ``add`` of
    the same commands one by one: lists, a tuple, an array('d'), a numpy array, ints, a
    number as a string, NaN (all taken as add takes them), two values for one actuator
    and a word (ignored): the same fine samples and peak, to the bit."""
    from array import array

    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path
    from flexgripper.standalone_offload import RemoteBetween

    handed = []

    class Calls:
        def call(self, name, *args):
            handed.append((name, [bytes(a) for a in args]))

    commands = [[0.01], (0.02,), array("d", [0.03]), np.array([0.04]), [0], ["0.05"],
                [float("nan")], [0.01, 0.02], ["x"], [0.025]] * 8
    remote = RemoteBetween(Calls(), -1, [False, True], 1)
    for k, f in enumerate(commands):
        remote.add(k * 1e-3, f)
    remote._hand()
    eng = between_engine(load_model(config_path("gripper.yaml")), FINE_DT)
    one, many = (BetweenSamples(eng, 0.1, [(0.0, 0.1)], FINE_DT, chunk=16) for _ in "ab")
    for k, f in enumerate(commands):
        one.add(k * 1e-3, f)
    for name, (t, f) in handed:
        assert name == "between.add_many"
        many.add_many(np.frombuffer(t), np.frombuffer(f).reshape(-1, 1))
    assert len(np.frombuffer(handed[0][1][0])) == 8 * 8
    a, b = one.finish(), many.finish()
    assert a.peak_stress_ratio == b.peak_stress_ratio > 0
    assert np.array_equal(a.windows[0][0], b.windows[0][0])
    assert np.array_equal(a.windows[0][1], b.windows[0][1])


def test_a_handed_off_run_draws_its_markers_there(tmp_path, monkeypatch):
    """The markers of a handed-off run are drawn in the second process (none here), and
    the bag holds every one of them (the same bytes as one process's: the test above)."""
    from flexgripper.nodes.device import DeviceNode

    drawn = calls_of(monkeypatch, DeviceNode, "free_markers")
    counts = []
    for handed in (False, True):
        drawn.clear()
        s, _ = _run(tmp_path / str(handed) / "bag", handed)
        counts.append(sum(1 for _ in BagReader(tmp_path / str(handed) / "bag").messages(
            "/gripper/markers", decode=False)))
        assert counts[-1] == s.bus.published["/gripper/markers"] > 20
        assert len(drawn) == (0 if handed else counts[-1])
    assert counts[0] == counts[1]


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="threads read from /proc")
def test_the_second_process_starts_no_blas_thread_and_the_run_gets_its_own_back(tmp_path):
    """The child re-simulates on one BLAS thread without starting OpenBLAS's others (each
    would spin on a core, the run's too); the run's BLAS is on one thread while the child
    lives, and as it was once it has ended."""
    from threadpoolctl import threadpool_info

    def blas_threads():
        return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]

    s = Standalone(params=sim_parameters(), record=tmp_path / "bag", offload=True,
                   controller=controller_parameters())
    before = blas_threads()                            # (the model loaded scipy's too)
    s.setpoint_at(0.01, 2e-5)
    s.resimulate(BetweenSamples(between_engine(s.model, FINE_DT), 1.0, [(0.01, 1.0)],
                                FINE_DT, chunk=256))
    s.run(1.0)
    assert s.between.done > 0.7                        # (batches re-simulated there)
    assert len(os.listdir(f"/proc/{s._offload.pid}/task")) == 1
    assert set(blas_threads()) == {1}
    s.between.finish()
    s.close()
    assert blas_threads() == before


def test_a_chunk_the_disk_refuses_there_is_raised_here_and_the_folder_is_freed(tmp_path):
    """The second process's full disk: raised by the run (or at the latest by close), as
    in one process; metadata.yaml counts only the chunks on disk, which stay readable."""
    s = Standalone(params=sim_parameters(), record=tmp_path / "full",
                   controller=controller_parameters(), offload=True)
    s.setpoint_at(0.01, 2e-5)
    stream, calls = s.recorder.writer._mcap, []
    good = stream._compress

    def fills(data):                                    # the second chunk does not fit
        calls.append(1)
        if len(calls) > 1:
            raise OSError(28, "No space left on device")
        return good(data)
    stream._compress = fills                            # (the child holds this copy)
    with pytest.raises(OSError, match="No space left"):
        try:
            s.run(3.0)
        finally:
            s.close()
    assert not (tmp_path / ".full.lock").exists()
    reader = BagReader(tmp_path / "full")
    landed = sum(1 for _ in reader.messages())
    info = yaml.safe_load((tmp_path / "full" / "metadata.yaml").read_text())
    assert 0 < info["rosbag2_bagfile_information"]["message_count"] == landed
    assert reader.truncated


def test_a_run_that_dies_without_closing_leaves_its_bag_whole(tmp_path):
    """The parent gone without a word (os._exit): the second process closes the bag, the
    same bag a closed run writes."""
    script = textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {os.getcwd()!r})
        from flexgripper.standalone import Standalone, sim_parameters
        s = Standalone(params=sim_parameters(), record={str(tmp_path / 'gone' / 'bag')!r},
                       offload=True)
        s.run(1.2)
        print(s._offload.pid, flush=True)
        os._exit(0)
    """)
    child = int(subprocess.run([sys.executable, "-c", script], check=True,
                               capture_output=True, text=True).stdout.split()[-1])
    deadline = time.monotonic() + 30
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child)
    closed = Standalone(params=sim_parameters(), record=tmp_path / "closed" / "bag",
                        offload=False)
    closed.run(1.2)
    closed.close()
    gone, closed = tmp_path / "gone" / "bag", tmp_path / "closed" / "bag"
    assert _messages(gone) == _messages(closed)
    assert (gone / "metadata.yaml").read_text() == (closed / "metadata.yaml").read_text()
    assert not BagReader(tmp_path / "gone" / "bag").truncated


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


# -- the second process itself ---------------------------------------------------------
class _Log:
    def __init__(self):
        self.calls = []

    def add(self, x):
        if x == "bad":
            raise ValueError(f"refused {x}")
        self.calls.append(x)

    def seen(self, progress=None):
        if progress is not None:
            for k in range(3):
                progress(k, 3)
        return list(self.calls)


def test_calls_are_made_in_order_and_a_failure_there_is_raised_here_at_every_call_after():
    log = _Log()
    off = Offload({"add": log.add, "seen": log.seen})
    try:
        big = list(range(5000))                         # (a batch that goes at once)
        for x in (1, 2, big, 3):
            off.call("add", x)
        assert off.ask("seen") == [1, 2, big, 3]        # in the child, in order
        assert log.calls == []                          # (not here)
        steps = []
        assert off.ask("seen", progress=lambda *a: steps.append(a))[-1] == 3
        assert steps == [(0, 3), (1, 3), (2, 3)]
        off.call("add", "bad")
        off.call("add", 4)                              # after the failure: not made
        assert off.ask("seen") == [1, 2, big, 3]        # an ask is made after a failure
        for _ in range(2):
            with pytest.raises(ValueError, match="refused bad"):
                off.call("add", 5)
                off.send()
        with pytest.raises(ValueError, match="refused bad"):
            off.ask("add", "bad")                       # an ask raises its own error
    finally:
        off.close()
    off.close()                                         # (twice: nothing more)


def test_the_second_process_ignores_ctrl_c_and_its_end_is_an_error_here():
    off = Offload({"echo": lambda x: x})
    try:
        os.kill(off.pid, signal.SIGINT)                 # the parent finishes it, not ^C
        os.kill(off.pid, signal.SIGTERM)
        assert off.ask("echo", 7) == 7
        os.kill(off.pid, signal.SIGKILL)
        with pytest.raises(OffloadError, match="second process"):
            for _ in range(200):                        # (until the pipe says so)
                off.call("echo", b"x" * 100_000)
            off.ask("echo", 1)
    finally:
        off.close()                                     # (waits for it, says nothing)
    assert off.pid is None and gc.get_freeze_count() == 0


def test_a_fork_the_system_refuses_leaves_the_run_in_one_process(tmp_path, monkeypatch):
    """No process to be had (a limit on processes or memory): the run goes on in one, with
    its collections and signals as they were, and writes its bag."""
    def refused():
        raise OSError(11, "Resource temporarily unavailable")
    monkeypatch.setattr(os, "fork", refused)
    s = Standalone(params=sim_parameters(), record=tmp_path / "bag",
                   controller=controller_parameters(), offload=True)
    s.setpoint_at(0.01, 2e-5)
    s.resimulate(BetweenSamples(between_engine(s.model, FINE_DT), 0.3, [(0.01, 0.3)], FINE_DT))
    s.run(0.3)
    s.close()
    assert s._offload is None and s.offload is False
    assert isinstance(s.between, BetweenSamples) and s.between.finish().windows[0][0].size
    assert gc.get_freeze_count() == 0
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == set()
    assert sum(1 for _ in BagReader(tmp_path / "bag").messages()) > 900
