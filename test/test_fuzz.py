"""Fuzz tests (Hypothesis): hostile input gets a clear refusal or a right answer, never a
traceback, a hang, nan/inf with success, or a silent loss.

- mechanism documents mutated from the shipped ones;
- random numbers on the command line;
- random byte damage to a recording.

Every case must answer within a minute and allocate at most a bounded peak (no hang, no
work or memory that explodes with one number or one damaged length field). The profile
``ci`` (default) keeps the suite's time small; ``HYPOTHESIS_PROFILE=long`` runs many more
cases by hand.
"""

import copy
import math
import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from flexgripper.cli import main  # noqa: E402
from flexgripper.errors import InputError  # noqa: E402
from flexgripper.mechanism import parse_mechanism  # noqa: E402
from flexgripper.mechanism.assembly import assemble  # noqa: E402
from flexgripper.paths import config_path  # noqa: E402

# a numpy overflow on the way to a refusal is a value the checks let through
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

settings.register_profile("ci", max_examples=40, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                 HealthCheck.too_slow])
settings.register_profile("long", max_examples=1000, deadline=None,
                          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                 HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# values a hand-edited file might hold where a number, a name or a list belongs
WILD = st.one_of(
    st.none(), st.booleans(), st.integers(-10**9, 10**9),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 5e-4, 1e-9, 1e9, 10**400]),  # (past a float)
    st.text(max_size=8), st.lists(st.floats(-1e-2, 1e-2), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


def _paths(doc, prefix=()):
    """Every (path) to a value inside the document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _base(name):
    import yaml

    text = config_path(name).read_text(encoding="utf-8")
    doc = yaml.safe_load(text)
    doc["hinge_method"] = "closed_form"      # fast to assemble (the FEM is tested elsewhere)
    return doc, sorted(_paths(doc), key=str)


BASES = {name: _base(name) for name in ("gripper.yaml", "fourbar.yaml")}


@given(name=st.sampled_from(sorted(BASES)), picks=st.lists(
    st.tuples(st.integers(0, 10**6), WILD, st.booleans()), min_size=1, max_size=3))
def test_mutated_mechanisms_are_refused_clearly_or_assemble_to_finite_models(name, picks):
    doc, paths = BASES[name]
    doc = copy.deepcopy(doc)
    for index, value, delete in picks:
        path = paths[index % len(paths)]
        try:
            parent = doc
            for key in path[:-1]:
                parent = parent[key]
            if delete and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue                         # an earlier mutation removed the way there
    try:
        with _Bounded():
            model = assemble(parse_mechanism(doc, "", name))
    except InputError as exc:
        _plain_words(str(exc))               # a message, naming what is wrong
        return
    assert np.all(np.isfinite(model.frequencies)) and np.all(model.frequencies > 0)
    assert np.all(np.isfinite(model.K)) and np.all(np.isfinite(model.M))


class _Bounded:
    """Fails a case that takes more than ``seconds`` (a hang) or allocates more than
    ``megabytes`` at its peak (work that explodes with one number, or a length field of a
    damaged file believed)."""

    def __init__(self, seconds: float = 60.0, megabytes: float = 256.0):
        self.seconds, self.megabytes = seconds, megabytes

    def __enter__(self):
        import signal
        import tracemalloc

        def hang(*_):
            raise AssertionError(f"no answer within {self.seconds:g} s: a hang")
        self._old = signal.signal(signal.SIGALRM, hang)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)
        tracemalloc.start()
        return self

    def __exit__(self, *exc):
        import signal
        import tracemalloc

        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self._old)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        if exc[0] is None:
            assert peak < self.megabytes, f"{peak:.0f} MB allocated at the peak"
        return False


def _plain_words(text: str) -> None:
    """A message for people: not empty, and no Python or numpy internals in it."""
    assert text.strip()
    for internal in ("np.float", "np.int", "array(", "Traceback", "overwrite=True",
                     "<class ", "object at 0x"):
        assert internal not in text, text


def _main(argv) -> int:
    """The command's exit status (argparse's own refusals included)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


NUMBER = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -1e-4, 1e-12, 5e-4, 5e-5, 1e6, 1e-300]))


@given(radius=NUMBER, thickness=NUMBER, width=NUMBER)
def test_hinge_numbers_exit_0_or_2_with_finite_figures(radius, thickness, width, capsys):
    with _Bounded():
        code = _main(["hinge", "right_circular", f"--radius={radius!r}",
                      f"--thickness={thickness!r}", f"--width={width!r}", "--method",
                      "closed_form", "--json"])
    out, err = capsys.readouterr()
    assert code in (0, 2), err
    if code == 0:
        import json

        c = np.array(json.loads(out)["compliance"], dtype=float)
        assert np.all(np.isfinite(c)) and np.all(np.diag(c) > 0)
    else:
        assert "error:" in err and "Traceback" not in err
        _plain_words(err)


@given(duration=st.one_of(st.floats(-1.0, 0.02), st.sampled_from([math.nan, math.inf,
                                                                   1e30, 0.0])),
       force=NUMBER, step=st.one_of(st.floats(-0.01, 0.03), st.just(math.nan)))
def test_run_numbers_exit_0_or_2(duration, force, step, capsys):
    with _Bounded():
        code = _main(["run", "--open-loop", "--no-record", f"--duration={duration!r}",
                      f"--force-step={force!r}", f"--step-time={step!r}", "--json"])
    out, err = capsys.readouterr()
    assert code in (0, 2), err
    if code == 0:
        import json

        rep = json.loads(out)
        assert math.isfinite(rep["peak_stress_ratio"]) and math.isfinite(
            rep["static_target"])
    else:
        assert "error:" in err
        _plain_words(err)


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory):
    from flexgripper.standalone import Standalone

    bag = tmp_path_factory.mktemp("fuzzbag") / "bag"
    s = Standalone(record=bag)
    s.command_at(0.002, [0.03])
    s.run(0.6)
    s.close()
    return next(bag.glob("*.mcap"))       # (a path: a failing case prints it, not its bytes)


@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True),
                                st.integers(1, 255)), min_size=1, max_size=4),
       cut=st.one_of(st.none(), st.floats(0.0, 1.0)))
def test_damaged_recordings_are_never_analysed_silently(small_bag, tmp_path_factory, flips,
                                                        cut):
    """Random bytes flipped (and perhaps the file cut): the analysis either refuses with a
    message or reports the damage whenever it read fewer samples than were recorded."""
    from flexgripper.analysis.replay import analyze

    blob = bytearray(small_bag.read_bytes())
    for where, mask in flips:
        blob[int(where * len(blob))] ^= mask
    if cut is not None:
        blob = blob[:max(1, int(cut * len(blob)))]
    path = tmp_path_factory.mktemp("damaged") / "run.mcap"
    path.write_bytes(bytes(blob))
    try:
        with _Bounded(megabytes=64):                  # the intact bag is 0.1 MB
            a = analyze(path)
    except InputError as exc:
        _plain_words(str(exc))
        return
    recorded = 601                                    # point_c samples of the intact run
    read = a.timing["point_c_samples"]
    if read < recorded:
        assert a.damaged or a.truncated or a.problems, (read, a.problems)


# --------------------------------------------------------------------------------------------
# the recording's learnt layouts: any shape, any values, any interleaving, byte for byte

_NAME = st.text(alphabet="abcxyz_0", min_size=0, max_size=6)
_F64 = st.floats(allow_nan=False, allow_infinity=True, width=64)


@st.composite
def _message(draw):
    from flexgripper import msgs

    kind = draw(st.sampled_from(["js", "pc", "fc", "f"]))
    if kind == "f":
        return msgs.Float64(data=draw(_F64))
    if kind == "fc":
        return msgs.Float64MultiArray(data=draw(st.lists(_F64, max_size=3)))
    header = msgs.Header(frame_id=draw(_NAME))
    header.stamp.sec = draw(st.integers(0, 2**31 - 1))
    header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))
    if kind == "pc":
        m = msgs.PoseStamped(header=header)
        m.pose.position.x, m.pose.orientation.w = draw(_F64), draw(_F64)
        return m
    n = draw(st.integers(0, 4))
    return msgs.JointState(header=header, name=draw(st.lists(_NAME, min_size=n, max_size=n)),
                           position=draw(st.lists(_F64, min_size=n, max_size=n)),
                           effort=draw(st.lists(_F64, max_size=2)))


@given(batch=st.lists(_message(), min_size=1, max_size=60),
       chunk=st.sampled_from([1024, 2048, 1 << 20]))
@settings(max_examples=60 if os.environ.get("HYPOTHESIS_PROFILE") != "long" else 1000)
def test_recorded_messages_come_back_byte_for_byte_and_decode_as_the_library(
        tmp_path_factory, batch, chunk):
    """Whatever the shapes (the first of a topic learnt, later ones of another shape
    encoded by the library), values and chunk size: the bag holds each message's library
    bytes in the order written, and the replay's decoders give the library's values."""
    from mcap.reader import make_reader

    from flexgripper import msgs
    from flexgripper.recording.decoding import NotFastCDR, fast_decoders
    from flexgripper.recording import BagWriter

    path = tmp_path_factory.mktemp("lay") / "b"
    topic = {t: f"/t{i}" for i, t in enumerate(["sensor_msgs/msg/JointState",
                                                "geometry_msgs/msg/PoseStamped",
                                                "std_msgs/msg/Float64MultiArray",
                                                "std_msgs/msg/Float64"])}
    with BagWriter(path, chunk_size=chunk) as bag:
        for t, name in topic.items():
            bag.add_topic(name, t)
        for i, msg in enumerate(batch):
            bag.write(topic[type(msg).ROS_TYPE], msg, i, i)
    with open(path / "b_0.mcap", "rb") as f:
        got = [(c.topic, g.log_time, g.data)
               for _, c, g in make_reader(f).iter_messages(log_time_order=False)]
    want = [(topic[type(x).ROS_TYPE], i, msgs.to_cdr(x)) for i, x in enumerate(batch)]
    assert got == want
    decoders = fast_decoders()
    for (_, _, data), x in zip(got, batch):
        try:
            value = decoders[type(x).ROS_TYPE](data)
        except NotFastCDR:
            continue                               # the general decoder's turn
        ref = msgs.from_cdr(type(x), data)
        if isinstance(x, msgs.Float64):
            assert value == ref.data
        elif isinstance(x, msgs.Float64MultiArray):
            assert list(value) == list(ref.data)
        elif isinstance(x, msgs.PoseStamped):
            assert (value.frame_id, value.x, value.qw) == (ref.header.frame_id,
                                                           ref.pose.position.x,
                                                           ref.pose.orientation.w)
            assert value.stamp_ns == msgs.to_ns(ref.header.stamp)
        else:
            assert value[1] == tuple(ref.name) and list(value[2]) == list(ref.position)
            assert list(value[4]) == list(ref.effort)
