"""Write a rosbag2 recording (MCAP storage) that ``ros2 bag info`` / ``ros2 bag play`` open.

A bag is a folder ``NAME/`` holding ``metadata.yaml`` beside ``NAME_0.mcap``, laid out as
rosbag2 Jazzy (0.26) writes it:

- MCAP profile ``ros2``; one schema per type, encoding ``ros2msg``, the full concatenated
  definition (:attr:`flexgripper.msgs.Header.FULL_TEXT` and siblings); channels with
  message encoding ``cdr`` and the metadata keys the MCAP storage plugin writes
  (``offered_qos_profiles``: the YAML list of QoS profiles; ``topic_type_hash``: REP-2011
  hash); messages with log time (rosbag2's receive time) and publish time; chunked,
  compressed (zstd or lz4), with message and chunk indexes and a summary.
- an MCAP Metadata record ``rosbag2`` with key ``serialized_metadata`` (the bag metadata
  as YAML) written at open and again at close, as the storage plugin's update_metadata does.
- ``metadata.yaml``: ``rosbag2_bagfile_information`` version 9 (QoS as YAML maps with
  policy names, ``type_description_hash`` per topic, ``ros_distro``).

Beyond rosbag2 (which writes ``metadata.yaml`` only when it closes), ``metadata.yaml`` is
written at the start and rewritten each time a chunk reaches the disk, so a recorder killed
mid-run leaves a folder rosbag2 tools still open and an MCAP file readable up to its last
complete chunk (:mod:`flexgripper.recording.reader` reads such a file; ``ros2 bag reindex``
rebuilds its summary). The run's configuration goes into an MCAP Metadata record named
``flexgripper`` at the start of the file, so a run can be reproduced from the file alone.

The jobs by module: this one (topics and writes), ``folder`` (the bag's folder and its
lock), ``mcapstream`` (the MCAP file, its chunks laid out a chunk at a time), ``layout`` (a
fixed-shape message's bytes, learnt from the library), ``metadata`` (``metadata.yaml`` and
the run configuration record).
"""

from __future__ import annotations

import operator
import os
from collections.abc import Mapping
from pathlib import Path

from .. import __version__
from ..errors import InputError, Problems
from ..msgs import _class_of, message_class, to_cdr, type_hash
from .fastwrite import FastWrites
from .folder import lock_folder, prepare_folder, unlock_folder
from .layout import Layout
from .mcapstream import COMPRESSIONS, McapStream
from .metadata import (METADATA_VERSION, ROS_DISTRO, ROSBAG2_METADATA_NAME,  # noqa: F401
                       RUN_METADATA_NAME, _MetadataText, _numbers, _sealed, bag_metadata,
                       dump_yaml)
from .qos import QOS_PRESETS, qos_profiles

__all__ = ["BagWriter", "QOS_PRESETS", "qos_profiles", "RUN_METADATA_NAME",
           "METADATA_VERSION", "ROS_DISTRO"]

# --------------------------------------------------------------------------------------------


def _check_strings(mapping, where: str) -> dict[str, str]:
    if mapping is None:
        return {}
    if not isinstance(mapping, Mapping):
        raise InputError(f"must be a dict of strings, got {type(mapping).__name__}", where=where)
    problems = Problems()
    for k, v in mapping.items():
        if not isinstance(k, str):
            problems.add(f"{where}[{k!r}]", "key must be a string")
        elif not isinstance(v, str):
            problems.add(f"{where}[{k!r}]", f"must be a string (JSON-encode structured "
                                            f"values), got {type(v).__name__}")
    problems.raise_if_any()
    return dict(mapping)


def _time_ns(value, where: str) -> int:
    try:
        t = operator.index(value)
    except TypeError:
        raise InputError(f"must be an integer number of nanoseconds, got "
                         f"{type(value).__name__} {value!r}", where=where) from None
    if not 0 <= t < 2**63:
        raise InputError(f"must be in [0, 2**63) ns, got {t}", where=where)
    return t


class BagWriter(FastWrites):
    """Records messages to a rosbag2 bag folder (MCAP storage), crash-tolerant.

    ``bag_dir``: the bag folder (created; an existing non-empty one is refused unless
    ``overwrite``). ``metadata``: the run's configuration, a dict of strings (e.g. the
    mechanism YAML, parameters as JSON); stored as the MCAP Metadata record ``flexgripper``
    together with ``flexgripper_version``. ``custom_data``: strings for metadata.yaml's
    ``custom_data`` (``ros2 bag info`` shows them). ``compression``: ``"zstd"`` (default),
    ``"lz4"`` or ``"none"``. ``chunk_size``: uncompressed bytes per chunk [B] — a crash loses
    at most the chunk being filled.

    ``with BagWriter(path, metadata=cfg) as bag: bag.add_topic("/gripper/point_c",
    PoseStamped, "sensor_data"); bag.write("/gripper/point_c", msg, t_ns)``
    """

    def __init__(self, bag_dir, *, metadata: Mapping[str, str] | None = None,
                 custom_data: Mapping[str, str] | None = None, compression: str = "zstd",
                 chunk_size: int = 1024 * 1024, overwrite: bool = False):
        problems = Problems()
        run = {}
        try:
            run = _check_strings(metadata, "metadata")
        except InputError as exc:
            problems.extend(exc)
        try:
            self._custom_data = _check_strings(custom_data, "custom_data")
        except InputError as exc:
            problems.extend(exc)
        if compression not in COMPRESSIONS:
            problems.add("compression", f"must be one of {', '.join(COMPRESSIONS)}, "
                                        f"got {compression!r}")
        if not (isinstance(chunk_size, int) and chunk_size >= 1024):
            problems.add("chunk_size", f"must be an integer >= 1024 bytes, got {chunk_size!r}")
        problems.raise_if_any()

        self.path = Path(bag_dir)
        self._lock = lock_folder(self.path)
        try:
            prepare_folder(self.path, overwrite)
        except BaseException:
            unlock_folder(self._lock)
            raise
        self.file_name = f"{self.path.resolve().name}_0.mcap"
        self.mcap_path = self.path / self.file_name
        self._topics: dict[str, tuple[type, list[dict], int]] = {}   # name -> cls, qos, ch
        self._schemas: dict[type, int] = {}
        self._counts: dict[str, int] = {}
        self._committed: dict[str, int] = {}
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._committed_times: tuple[int | None, int | None] = (None, None)
        self._closed = False
        self._text, self._text_topics = None, -1       # metadata.yaml, numbers left open

        self._file = open(self.mcap_path, "wb")
        self._mcap = McapStream(self._file, profile="ros2", library=_library(),
                                compression=compression, chunk_size=chunk_size)
        self._layouts: dict[str, Layout | None] = {}      # learnt from a topic's first
        self._fast: dict[str, tuple] = {}                 # topic -> class, channel, layout
        self._writers: dict = {}                          # topic -> its bound writer
        self._run = {**run, "flexgripper_version": run.get("flexgripper_version", __version__)}
        self._mcap.add_metadata(RUN_METADATA_NAME, _sealed(self._run))
        self._mcap.add_metadata(ROSBAG2_METADATA_NAME,
                                {"serialized_metadata": dump_yaml(self._metadata(False))})
        self._committed_now()

    # ---------------------------------------------------------------------------------------
    def update_run_metadata(self, values: Mapping[str, str]) -> None:
        """Add to the run configuration (e.g. the device's own description, received after
        the start): a new ``flexgripper`` Metadata record with every key, which readers take
        over the earlier one."""
        self._run = {**self._run, **_check_strings(values, "metadata")}
        self._mcap.add_metadata(RUN_METADATA_NAME, _sealed(self._run))

    def add_topic(self, name: str, msg_class, qos="reliable") -> None:
        """Declare a topic: fully qualified ``name``, a flexgripper message class (or its
        ROS type name), and the QoS it is offered with: ``"reliable"``, ``"sensor_data"``, a
        dict or a list of dicts (see :func:`qos_profiles`)."""
        self._check_open()
        where = f"topic {name!r}"
        if not (isinstance(name, str) and name.startswith("/") and len(name) > 1):
            raise InputError("must be a fully qualified name starting with '/'", where=where)
        if name in self._topics:
            raise InputError("was already added", where=where)
        try:
            cls = message_class(msg_class) if isinstance(msg_class, str) else \
                _class_of(msg_class)
        except InputError:
            raise InputError(f"type {msg_class!r} is not a flexgripper.msgs class",
                             where=where) from None
        profiles = qos_profiles(qos, where=f"{where}: qos")
        if cls not in self._schemas:
            self._schemas[cls] = self._mcap.add_schema(
                name=cls.ROS_TYPE, encoding="ros2msg", data=cls.FULL_TEXT.encode())
            to_cdr(cls())          # the encoder is built now, not inside the first write
        channel = self._mcap.add_channel(
            topic=name, message_encoding="cdr", schema_id=self._schemas[cls],
            metadata={"offered_qos_profiles": dump_yaml(profiles),
                      "topic_type_hash": type_hash(cls)})
        self._topics[name] = (cls, profiles, channel)
        self._counts[name] = 0
        self._committed[name] = 0
        self._file.flush()      # metadata.yaml names the topic with the next chunk or close

    def write(self, topic: str, msg, log_time_ns: int, publish_time_ns: int | None = None):
        """Record ``msg`` (an instance of the topic's class) on ``topic``, received at
        ``log_time_ns`` [ns] and published at ``publish_time_ns`` [ns] (default: the log
        time). Times are ns since an epoch of the caller's choice (Unix time for wall-clock
        runs, 0 for simulated time).

        A topic whose messages keep the shape of its first (the same strings and sequence
        lengths) is kept as values and encoded a chunk at a time
        (:mod:`~flexgripper.recording.layout`); any other message is encoded now."""
        write = self._writers.get(topic)           # bound once the layout is learnt
        if write is not None and write(msg, log_time_ns, log_time_ns if publish_time_ns is None
                                       else publish_time_ns):
            return
        self.learn(topic, msg)
        self.write_cdr(topic, to_cdr(msg), log_time_ns, publish_time_ns)

    def learn(self, topic: str, msg) -> Layout | None:
        """The layout of ``topic``'s messages, learnt from ``msg`` (a message of the shape
        they will have; nothing is written) unless it was already: what the first
        message written on a topic does. None: the messages have no fixed layout."""
        cls, _, channel = self._topic(topic)
        if type(msg) is not cls:
            raise InputError(f"expects {cls.ROS_TYPE}, got {type(msg).__name__}",
                             where=f"topic {topic!r}")
        if topic not in self._layouts:
            self._layouts[topic] = layout = Layout.learn(msg)
            if layout is not None:
                self._fast[topic] = (cls, channel, layout)
                self._writers[topic] = self.writer(topic)
        return self._layouts[topic]

    def layout(self, topic: str) -> Layout | None:
        """The layout learnt from the topic's first message (None: not yet, or a message
        with no fixed layout)."""
        fast = self._fast.get(topic)
        return None if fast is None else fast[2]

    def write_cdr(self, topic: str, data: bytes, log_time_ns: int,
                  publish_time_ns: int | None = None):
        """Record an already CDR-serialised message (e.g. rclpy.serialization output)."""
        _, _, channel = self._topic(topic)
        log_t, pub_t = self._times(log_time_ns, publish_time_ns)
        self._note(topic, log_t, self._mcap.add(channel, log_t, pub_t, bytes(data)))

    @staticmethod
    def _times(log_time_ns, publish_time_ns) -> tuple[int, int]:
        if type(log_time_ns) is int and type(publish_time_ns) is int and \
                0 <= log_time_ns < 2**63 and 0 <= publish_time_ns < 2**63:
            return log_time_ns, publish_time_ns            # the usual case, checked at once
        log_t = _time_ns(log_time_ns, "log_time_ns")
        return log_t, (log_t if publish_time_ns is None else
                       _time_ns(publish_time_ns, "publish_time_ns"))

    def _note(self, topic: str, log_t: int, chunk_written: bool, counted=False) -> None:
        if not counted:
            self._counts[topic] += 1
        if self._start_ns is None:
            self._start_ns = self._end_ns = log_t
        elif not self._start_ns <= log_t <= self._end_ns:
            self._start_ns = min(self._start_ns, log_t)
            self._end_ns = max(self._end_ns, log_t)
        if chunk_written:
            self._committed_now()

    def flush(self) -> None:
        """End the chunk in progress and put everything on disk (costs compression ratio)."""
        self._check_open()
        self._mcap.end_chunk()
        self._committed_now()

    def close(self) -> None:
        """Write the last chunk, the summary and indexes, and the final metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        try:
            try:
                self._mcap.add_metadata(ROSBAG2_METADATA_NAME, {
                    "serialized_metadata": dump_yaml(self._metadata(False))})
                self._mcap.finish()
                self._file.flush()
                os.fsync(self._file.fileno())
            finally:
                self._file.close()
            self._committed = dict(self._counts)
            self._committed_times = (self._start_ns, self._end_ns)
            self._write_metadata_yaml()
        finally:                    # (a chunk the disk refused: the folder is free again)
            unlock_folder(self._lock)
            self._lock = None

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(self._counts.values())

    @property
    def committed_message_count(self) -> int:
        """Messages already on disk in complete chunks (what a crash now would keep)."""
        return sum(self._committed.values())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # ---------------------------------------------------------------------------------------

    def _check_open(self):
        if self._closed:
            raise InputError("the bag is closed", where=str(self.path))

    def _topic(self, topic):
        self._check_open()
        if topic not in self._topics:
            raise InputError(f"unknown topic; add_topic() it first (topics: "
                             f"{', '.join(self._topics) or 'none'})", where=f"topic {topic!r}")
        return self._topics[topic]

    def _committed_now(self) -> None:
        """Everything written so far is on disk (a chunk was just written, or a record
        outside the chunks): flush Python's buffer, and metadata.yaml counts it."""
        self._file.flush()
        self._committed = dict(self._counts)
        self._committed_times = (self._start_ns, self._end_ns)
        self._write_metadata_yaml()

    def _metadata(self, committed: bool) -> dict:
        counts = self._committed if committed else self._counts
        start, end = self._committed_times if committed else (self._start_ns, self._end_ns)
        topics = [(n, c, q) for n, (c, q, _) in self._topics.items()]
        return bag_metadata(self.file_name, topics, counts, start, end, self._custom_data)

    def _write_metadata_yaml(self):
        topics = [(n, c, q) for n, (c, q, _) in self._topics.items()]
        if self._text is None or self._text_topics != len(topics):
            self._text = _MetadataText(self.file_name, topics, self._custom_data)
            self._text_topics = len(topics)
        text = self._text.fill(_numbers(topics, self._committed, *self._committed_times))
        tmp = self.path / ".metadata.yaml.tmp"
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, self.path / "metadata.yaml")    # atomic: never a half-written file


def _library() -> str:
    from mcap.writer import LIBRARY_IDENTIFIER
    return f"flexgripper/{__version__}; {LIBRARY_IDENTIFIER}"
