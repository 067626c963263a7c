"""Stream any ROS 2 MCAP recording: ours, or one made by ``ros2 bag record -s mcap``.

``BagReader(path)`` takes a bag folder (with or without ``metadata.yaml``; several
``*_N.mcap`` files of a split bag are read in order) or one ``.mcap`` file.
``messages(topics=...)`` yields :class:`BagMessage` (topic, type, log_time_ns,
publish_time_ns, msg) in file order, one chunk in memory at a time: ``msg`` is a
:mod:`flexgripper.msgs` dataclass when the recorded type is one of ours with the same field
layout, otherwise mcap-ros2-support's decoded object (attribute access, ``_type``), or the raw
CDR ``bytes`` when the file has no usable ``ros2msg`` schema for it. ``summary()`` gives
topics, types, counts, first/last times, duration, mean rates and the flexgripper run
metadata; from the file's summary section and indexes when it has them, else by a scan.

A file whose writer was killed has no summary: it is read record by record up to the last
complete chunk, ``truncated`` is True and ``problem`` says where the file was cut. The record
loop is ours because mcap's StreamReader, given a cut file, hands out a short record (and
fails later in decompression) instead of saying where the data ends.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory

from ..errors import InputError
from ..msgs import MESSAGE_TYPES, from_decoded, typestore
from .metadata import (ROSBAG2_METADATA_NAME, RUN_METADATA_CHECKSUM, RUN_METADATA_NAME,
                       run_metadata_checksum)
from .mcapfile import (_READ, _File, _Wanted, _bag_files, _chunk_records, _data_over,
                       _metadata_record, _outside_record, _record_head, _take)
from .summary import BagMessage, BagSummary, TopicSummary, _rate

__all__ = ["BagReader", "BagMessage", "BagSummary", "TopicSummary", "summarize"]


def summarize(path, progress: Callable[[int, int], None] | None = None) -> BagSummary:
    """The :class:`BagSummary` of a bag folder or MCAP file."""
    return BagReader(path, progress=progress).summary()


# --------------------------------------------------------------------------------------------
# Whether a recorded type decodes into one of our classes (a Humble Marker, say, has a
# different layout than Jazzy's).

def _matches_ours(schema: Schema) -> type | None:
    """Our class for the schema's type when its recorded layout (parsed by rosbags) equals
    the Jazzy one of our class and of every type it holds, else None."""
    cls = MESSAGE_TYPES.get(schema.name)
    if cls is None or schema.encoding != "ros2msg":
        return None
    from rosbags.typesys import get_types_from_msg

    try:
        theirs = get_types_from_msg(schema.data.decode("utf-8"), schema.name)
    except Exception:       # noqa: BLE001 -- any text it cannot parse is not our layout
        return None
    ours = typestore().fielddefs
    todo, seen = [cls.ROS_TYPE], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        if name not in theirs or list(theirs[name][1]) != list(ours[name][1]):
            return None
        todo += [ref for _, desc in ours[name][1] for ref in _referenced(desc)]
    return cls


def _referenced(desc) -> list:
    """The message types a rosbags field description names (nested, in sequences)."""
    from rosbags.interfaces import Nodetype

    kind, detail = desc
    if kind == Nodetype.NAME:
        return [detail]
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _referenced(detail[0])
    return []


# --------------------------------------------------------------------------------------------


class BagReader:
    """Reads a bag folder or an MCAP file, streaming; see the module docstring.

    ``progress(done_bytes, total_bytes)`` is called as the files are read.
    Raises :class:`InputError` naming the file for a path that does not exist, an empty file,
    a file that is not MCAP, or a folder that holds no MCAP bag.
    """

    def __init__(self, path, *, progress: Callable[[int, int], None] | None = None):
        self.path = Path(path)
        paths, self.metadata_yaml = _bag_files(self.path)
        self._files = [_File(p) for p in paths]
        self.files = tuple(p for p in paths)
        self.total_bytes = sum(f.size for f in self._files)
        self.progress = progress

    @property
    def truncated(self) -> bool:
        """True when a file was cut (no footer, or a record cut short)."""
        return any(f.truncated for f in self._files)

    @property
    def problem(self) -> str | None:
        """Where and how the recording was cut, when it was."""
        texts = [f.problem for f in self._files if f.problem]
        return "; ".join(texts) if texts else None

    @property
    def metadata_damaged(self) -> bool:
        """The run metadata was there but its checksum failed (it is not used)."""
        return any(f.metadata_damaged for f in self._files)

    @property
    def problems(self) -> list[str]:
        """Other damage found while reading (corrupt chunks skipped, undecodable schemas)."""
        return list(dict.fromkeys(p for f in self._files for p in f.problems))

    # ---------------------------------------------------------------------------------------

    def messages(self, topics: Iterable[str] | str | None = None, *,
                 start_ns: int | None = None, end_ns: int | None = None,
                 decode: bool = True, fast: dict | None = None) -> Iterator[BagMessage]:
        """Messages on ``topics`` (all if None) with start_ns <= log time < end_ns [ns], in
        file order; ``decode=False`` yields the raw CDR bytes (fast). ``fast``: ROS type ->
        a decoder of the CDR bytes tried first (``flexgripper.analysis.decoding``); when it
        raises ValueError the message is decoded the general way."""
        wanted = {topics} if isinstance(topics, str) else (
            None if topics is None else set(topics))
        done_before = 0
        for f in self._files:
            factory = DecoderFactory()
            decoders: dict[int, Callable] = {}
            for ch_id, log_t, pub_t, data in self._raw(f, wanted, start_ns, end_ns,
                                                       done_before):
                channel = f.channels[ch_id]
                schema = f.schemas.get(channel.schema_id)
                type_name = schema.name if schema is not None else ""
                msg = data
                quick = fast.get(type_name) if fast and decode else None
                general = decode
                if quick is not None:
                    try:
                        msg = quick(data)
                        general = False
                    except ValueError:
                        pass
                if general:
                    if ch_id not in decoders:
                        decoders[ch_id] = self._decoder(f, factory, channel, schema)
                    try:
                        msg = decoders[ch_id](data)
                    except InputError:
                        raise
                    except Exception as exc:
                        raise InputError(f"message on {channel.topic} at log time {log_t} ns "
                                         f"cannot be decoded as {type_name}: {exc}",
                                         where=str(f.path)) from None
                yield BagMessage(channel.topic, type_name, log_t, pub_t, msg)
            done_before += f.size
        self._report(self.total_bytes)

    def summary(self) -> BagSummary:
        """Topics, counts, times and run metadata; scans the data only when the file has no
        usable summary section (cut files, files without message indexes)."""
        per_topic: dict[str, dict] = {}
        done_before = 0
        for f in self._files:
            stats = self._indexed_stats(f)
            if stats is None:
                stats = {}
                for ch_id, log_t, _, _ in self._raw(f, None, None, None, done_before):
                    n, first, last = stats.get(ch_id, (0, None, None))
                    stats[ch_id] = (n + 1, log_t if first is None else min(first, log_t),
                                    log_t if last is None else max(last, log_t))
            for ch_id, channel in f.channels.items():
                n, first, last = stats.get(ch_id, (0, None, None))
                schema = f.schemas.get(channel.schema_id)
                t = per_topic.setdefault(channel.topic, {
                    "type": schema.name if schema is not None else "", "count": 0,
                    "first": None, "last": None, "qos": _qos(channel),
                    "hash": channel.metadata.get("topic_type_hash", "")})
                t["count"] += n
                if first is not None:
                    t["first"] = first if t["first"] is None else min(t["first"], first)
                    t["last"] = last if t["last"] is None else max(t["last"], last)
            done_before += f.size
        self._report(self.total_bytes)

        topics = {name: TopicSummary(name, t["type"], t["count"], t["first"], t["last"],
                                     _rate(t["count"], t["first"], t["last"]), t["qos"],
                                     t["hash"])
                  for name, t in sorted(per_topic.items())}
        firsts = [t.first_ns for t in topics.values() if t.first_ns is not None]
        lasts = [t.last_ns for t in topics.values() if t.last_ns is not None]
        start, end = (min(firsts), max(lasts)) if firsts else (None, None)
        count = sum(t.count for t in topics.values())
        run = self._run_record()
        if not (run and run.get("mechanism")):
            described = self._described(topics)
            if described:
                run = {**(run or {}), **described}
        return BagSummary(
            path=self.path, files=self.files, topics=topics, message_count=count,
            start_ns=start, end_ns=end,
            duration_s=0.0 if start is None else (end - start) * 1e-9,
            rate_hz=_rate(count, start, end), run_metadata=run, ros_distro=self._ros_distro(),
            truncated=self.truncated, problem=self.problem, problems=tuple(self.problems))

    def run_metadata(self) -> dict[str, str] | None:
        """The flexgripper run configuration (MCAP Metadata ``flexgripper``); in a recording
        without it (``ros2 bag record``), the device's own description from its latched
        ``device_description`` topic; None if neither is there."""
        run = self._run_record()
        if run is not None and run.get("mechanism"):
            return run
        return self.summary().run_metadata

    def _described(self, topics: dict) -> dict | None:
        """Run metadata from the first message on a ``.../device_description`` topic."""
        from ..msgs import String, from_cdr
        from .description import DEVICE_TOPIC, device_metadata

        names = [n for n, t in topics.items() if n.rsplit("/", 1)[-1] == DEVICE_TOPIC
                 and t.type == "std_msgs/msg/String" and t.count]
        for m in self.messages(names[:1], decode=False) if names else ():
            try:
                return device_metadata(from_cdr(String, bytes(m.msg)).data)
            except InputError as exc:
                return {"device_description_error": f"{m.topic}: {exc}"}
        return None

    def _run_record(self) -> dict[str, str] | None:
        """The run metadata, unless its checksum says it was damaged (then a problem, and
        None: a damaged mechanism or parameter set would mislead whatever uses it)."""
        for f in self._files:
            self._load_metadata(f)
            if RUN_METADATA_NAME in f.metadata:
                run = dict(f.metadata[RUN_METADATA_NAME])
                seal = run.pop(RUN_METADATA_CHECKSUM, None)
                if seal is not None and seal != run_metadata_checksum(run):
                    problem = (f"{f.path.name}: the run metadata ({RUN_METADATA_NAME!r}: the "
                               f"mechanism, the parameters) is damaged -- its SHA-256 does "
                               f"not match; it is not used")
                    if problem not in f.problems:
                        f.problems.append(problem)
                    f.metadata_damaged = True
                    return None
                return run
        return None

    # ---------------------------------------------------------------------------------------

    def _report(self, done: int) -> None:
        if self.progress is not None:
            self.progress(done, self.total_bytes)

    def _decoder(self, f: _File, factory: DecoderFactory, channel: Channel, schema):
        if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            return bytes
        try:
            base = factory.decoder_for("cdr", schema)
        except Exception as exc:
            f.problems.append(f"{f.path.name}: schema {schema.name} of {channel.topic} cannot "
                              f"be parsed ({exc}); its messages are given as raw CDR bytes")
            return bytes
        if base is None:
            return bytes
        cls = _matches_ours(schema)
        if cls is None:
            return base
        return lambda data: from_decoded(cls, base(data))

    def _raw(self, f: _File, wanted, start_ns, end_ns, done_before
             ) -> Iterator[tuple[int, int, int, bytes]]:
        """(channel id, log time, publish time, data) of every message of file ``f``."""
        want = _Wanted(f, wanted, start_ns, end_ns)
        last_chunk_end = None
        reported = -2**20
        with open(f.path, "rb") as fh:
            pos = 8
            fh.seek(pos)
            while True:
                if pos - reported >= 2**20:         # also reported before each chunk
                    self._report(done_before + pos)
                    reported = pos
                head = _record_head(f, fh, pos, last_chunk_end)
                if head is None:                     # the end of the data, or a cut
                    return
                opcode, length, end = head
                if opcode == Opcode.CHUNK and reported != pos:
                    self._report(done_before + pos)
                    reported = pos
                if opcode not in _READ or (opcode == Opcode.CHUNK and want.skip_chunk(pos)):
                    if opcode == Opcode.CHUNK:
                        last_chunk_end = f.chunk_channels[pos][2]
                    fh.seek(end)
                    pos = end
                    continue
                if opcode in (Opcode.DATA_END, Opcode.FOOTER):  # the data section is over
                    _data_over(f)
                    return
                stream = ReadDataStream(io.BytesIO(fh.read(length)))
                if opcode == Opcode.CHUNK:
                    records, last_chunk_end = _chunk_records(f, stream, pos, last_chunk_end)
                else:
                    records = _outside_record(f, opcode, stream, length, pos)
                for rec in records:
                    if _take(f, rec) and want.keep(rec):
                        yield rec.channel_id, rec.log_time, rec.publish_time, rec.data
                pos = end

    def _indexed_stats(self, f: _File) -> dict[int, tuple] | None:
        """Per channel (count, first, last log time) from the message indexes, or None."""
        s = f.summary
        if s is None or s.statistics is None:
            return None
        if s.statistics.message_count and not s.chunk_indexes:
            return None                     # unchunked file: no message index to use
        if any(ci.message_index_length == 0 for ci in s.chunk_indexes):
            return None
        stats: dict[int, tuple] = {}
        with open(f.path, "rb") as fh:
            for ci in s.chunk_indexes:
                fh.seek(ci.chunk_start_offset + ci.chunk_length)
                data = fh.read(ci.message_index_length)
                p = 0
                while p + 15 <= len(data):
                    opcode, length, ch_id, n = struct.unpack_from("<BQHI", data, p)
                    if opcode != Opcode.MESSAGE_INDEX or p + 15 + n > len(data):
                        return None             # not what the chunk index promised: scan
                    times = np.frombuffer(data, dtype="<u8", count=2 * (n // 16),
                                          offset=p + 15)[0::2]
                    if times.size:
                        c, first, last = stats.get(ch_id, (0, None, None))
                        t0, t1 = int(times.min()), int(times.max())
                        stats[ch_id] = (c + int(times.size),
                                        t0 if first is None else min(first, t0),
                                        t1 if last is None else max(last, t1))
                    p += 9 + length
        counts = s.statistics.channel_message_counts
        if any(stats.get(k, (0,))[0] != v for k, v in counts.items()):
            return None                     # indexes and statistics disagree: scan instead
        return stats

    def _load_metadata(self, f: _File) -> None:
        """All Metadata records of ``f``: from its index, else by a pass through the data
        (which skips no chunk of a file without summary, so it decompresses them)."""
        if f.metadata_known:
            return
        if f.summary is not None:
            try:
                with open(f.path, "rb") as fh:
                    for ix in f.summary.metadata_indexes:
                        if not (9 <= ix.length and ix.offset + ix.length <= f.size):
                            raise ValueError("a metadata index points outside the file")
                        fh.seek(ix.offset)
                        opcode, length = struct.unpack("<BQ", fh.read(9))
                        if opcode != Opcode.METADATA or length != ix.length - 9:
                            raise ValueError("a metadata index points at another record")
                        m = _metadata_record(fh.read(length))
                        f.metadata[m.name] = dict(m.metadata)
                f.metadata_known = True
                return
            except Exception:       # a damaged index or record: the pass below names it
                f.metadata.clear()
        for _ in self._raw(f, set(), None, None, 0):
            pass

    def _ros_distro(self) -> str | None:
        if self.metadata_yaml and self.metadata_yaml.get("ros_distro"):
            return str(self.metadata_yaml["ros_distro"])
        for f in self._files:
            self._load_metadata(f)
            record = f.metadata.get(ROSBAG2_METADATA_NAME)
            if record and record.get("serialized_metadata"):
                try:
                    meta = yaml.safe_load(record["serialized_metadata"])
                    if isinstance(meta, dict) and meta.get("ros_distro"):
                        return str(meta["ros_distro"])
                except yaml.YAMLError:
                    pass
            if record and record.get("ROS_DISTRO"):
                return record["ROS_DISTRO"]
        return None


def _qos(channel: Channel) -> tuple:
    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return ()
    return tuple(value) if isinstance(value, list) else ()
