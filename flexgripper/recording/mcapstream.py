"""An MCAP writer whose chunk in progress is laid out by numpy, many messages at once.

Why not mcap's Writer for the messages: it takes them one at a time, 3.7 us each in Python,
and a run at 1 kHz writes three a millisecond. Here a message of a fixed-shape topic is
kept as its values (:class:`~flexgripper.recording.layout.Layout`), any other as its
bytes, in arrival order; when the chunk is full its Message records are built in one pass
(the record header by a numpy structured type), compressed, and written with its message
indexes (in the caller's thread: on a worker, zstd's compression, which lets go of the GIL,
cost the caller more in handing the GIL back and forth than it took, on two cores). Every
other record -- header, schemas, channels, metadata, chunk, chunk index, statistics,
summary offsets, footer -- is written by mcap's own record classes, in the order mcap's
Writer writes them, and mcap's readers check the files in ``test_recording``.
"""

from __future__ import annotations

import struct
import zlib
from array import array
from collections import defaultdict

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Metadata,
                          MetadataIndex, Schema, Statistics, SummaryOffset)
from mcap.writer import MCAP0_MAGIC

__all__ = ["McapStream", "COMPRESSIONS"]

COMPRESSIONS = ("zstd", "lz4", "none")

# Message record: opcode, record length, channel id, sequence, log time, publish time
_MESSAGE = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"),
                     ("sequence", "<u4"), ("log", "<u8"), ("publish", "<u8")])
_MESSAGE_SIZE = _MESSAGE.itemsize
_MESSAGE_FIXED = _MESSAGE_SIZE - 9          # the record's length counts from here
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")


def _compressor(name: str):
    if name == "zstd":
        import zstandard
        # level 1: what mcap's C++ writer (so rosbag2's MCAP storage) takes by default; it
        # compresses a chunk of samples twice as fast as zstandard's default 3, 10 % larger
        return zstandard.ZstdCompressor(level=1).compress
    if name == "lz4":
        import lz4.frame
        return lz4.frame.compress
    return bytes


class _Rows:
    """The chunk's messages of one fixed-shape channel, as values."""

    __slots__ = ("layout", "values", "order", "log", "publish")

    def __init__(self, layout):
        self.layout = layout
        self.values = array("d")              # flat, a message's values after another's
        self.order, self.log, self.publish = [], [], []


class McapStream:
    """Writes an MCAP file to an open binary ``file``: ``add_schema``, ``add_channel``,
    ``add_metadata``, then messages (``add`` for bytes, ``add_filled`` for a fixed-shape
    topic's values), ``end_chunk`` to put the chunk in progress on the file, ``finish``. A
    chunk that could not be written (a full disk) fails every call after it: the file
    ends with the chunks before, never with a summary that leaves it out."""

    def __init__(self, file, *, profile: str, library: str, compression: str = "zstd",
                 chunk_size: int = 1 << 20):
        self._file, self._chunk_size = file, chunk_size
        self._compression = "" if compression == "none" else compression
        self._compress = _compressor(compression)
        self._schemas, self._channels = [], []
        self._chunk_indexes, self._metadata_indexes = [], []
        self._stats = Statistics(message_count=0, schema_count=0, channel_count=0,
                                 attachment_count=0, metadata_count=0, chunk_count=0,
                                 message_start_time=0, message_end_time=0,
                                 channel_message_counts=defaultdict(int))
        self._error = None                  # what failed to write a chunk, raised again
        self._new_chunk()
        file.write(MCAP0_MAGIC)
        self._write(Header(profile=profile, library=library))

    # -- records outside the chunks ---------------------------------------------------
    def _write(self, record) -> int:
        """Write one record now; its offset in the file."""
        self._check()
        builder = RecordBuilder()
        record.write(builder)
        offset = self._file.tell()
        self._file.write(builder.end())
        return offset

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._stats.schema_count += 1
        self._write(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, schema_id=schema_id,
                          message_encoding=message_encoding, metadata=metadata)
        self._channels.append(channel)
        self._stats.channel_count += 1
        self._write(channel)
        return channel.id

    def add_metadata(self, name: str, data: dict) -> None:
        before = self._file.tell()
        offset = self._write(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, name=name,
                                                    length=self._file.tell() - before))
        self._stats.metadata_count += 1

    # -- the chunk in progress --------------------------------------------------------
    def _new_chunk(self) -> None:
        self._rows: dict[int, _Rows] = {}
        self._bytes: list = []              # (order, channel, log, publish, data)
        self._n = 0
        self._size = 0

    def add(self, channel: int, log_time: int, publish_time: int, data: bytes) -> bool:
        """A message as its bytes; True when it filled the chunk and the chunk was written."""
        self._check()
        self._bytes.append((self._n, channel, log_time, publish_time, data))
        self._n += 1
        self._size += _MESSAGE.itemsize + len(data)
        return self._size >= self._chunk_size and self.end_chunk()

    def add_filled(self, channel: int, layout, fill, msg, log_time: int,
                   publish_time: int) -> bool:
        """A message of ``layout`` (one per channel) as the values ``fill(out, msg)``
        appends to the array('d') ``out`` (all of them, or none and an exception); True when
        it filled the chunk and the chunk was written."""
        self._check()
        rows = self._rows_of(channel, layout)
        fill(rows.values, msg)
        rows.order.append(self._n)
        rows.log.append(log_time)
        rows.publish.append(publish_time)
        self._n += 1
        self._size += _MESSAGE_SIZE + layout.size
        return self._size >= self._chunk_size and self.end_chunk()

    def _rows_of(self, channel: int, layout) -> _Rows:
        """The chunk's rows of ``channel`` (made on its first message), of one layout."""
        rows = self._rows.get(channel)
        if rows is None:
            rows = self._rows[channel] = _Rows(layout)
        elif rows.layout is not layout:
            raise ValueError(f"channel {channel}: one layout per channel")
        return rows

    def rows_size(self, layouts) -> int:
        """What messages of these layouts, one each, add to the chunk [B] (for
        :meth:`add_rows`)."""
        return sum(_MESSAGE_SIZE + layout.size for layout in layouts)

    def add_rows(self, entries, rows, size: int, log_time: int, publish_time: int) -> bool:
        """Messages of fixed-shape channels at one time, in order, as :meth:`add_filled`
        adds them one by one: ``entries`` [(channel, layout)], ``rows`` their values
        (array('d') of the layouts' lengths, checked by the caller), ``size`` what they add
        (:meth:`rows_size`). False, and nothing added, when they would fill the chunk: the
        caller then adds them one by one, so that the chunk ends where it would."""
        self._check()
        end = self._size + size
        if end >= self._chunk_size:
            return False
        n = self._n
        for (channel, layout), values in zip(entries, rows):
            r = self._rows_of(channel, layout)
            r.values.extend(values)
            r.order.append(n)
            r.log.append(log_time)
            r.publish.append(publish_time)
            n += 1
        self._n, self._size = n, end
        return True

    def room(self) -> int:
        """Bytes the chunk in progress takes before it is full (a message that reaches
        this ends it)."""
        return self._chunk_size - self._size

    def add_block(self, entries, kinds, log, rows) -> bool:
        """Messages of fixed-shape channels in arrival order, as :meth:`add_filled` adds
        them one by one, at once: message i is of ``entries[kinds[i]]`` (channel, layout),
        logged and published at ``log[i]``; ``rows[e]`` (n_e, values) are the values of
        entry e's messages in order (float64, checked by the caller). They must fit in the
        chunk (:meth:`room`) but for the last, which may fill it: True when it did and the
        chunk was ended (the caller splits a block where one by one would end chunks)."""
        self._check()
        kinds = np.asarray(kinds)
        log = np.asarray(log, dtype=np.int64)
        sizes = self._sizes(entries)[kinds]
        size = int(sizes.sum())
        if kinds.size and size - int(sizes[-1]) >= self.room():
            raise ValueError("the block fills the chunk in progress before its last message")
        n = self._n
        for e, (channel, layout) in enumerate(entries):
            mine = np.flatnonzero(kinds == e)
            if not mine.size:
                continue
            r = self._rows_of(channel, layout)
            r.values.frombytes(np.ascontiguousarray(rows[e], dtype=np.float64).tobytes())
            r.order.extend((mine + n).tolist())
            times = log[mine].tolist()
            r.log.extend(times)
            r.publish.extend(times)
        self._n, self._size = n + kinds.size, self._size + size
        return self._size >= self._chunk_size and self.end_chunk()

    @staticmethod
    def _sizes(entries) -> np.ndarray:
        return np.array([_MESSAGE_SIZE + layout.size for _, layout in entries], dtype=np.int64)

    def end_chunk(self) -> bool:
        """Write the chunk in progress and its message indexes (nothing if it is empty)."""
        if not self._n:
            return False
        self._check()
        data, channel, log, offset = self._records()
        self._new_chunk()
        try:
            self._write_chunk(data, channel, log, offset)
        except BaseException as exc:
            self._error = exc
            raise
        return True

    def _check(self) -> None:
        if self._error is not None:
            raise self._error

    def _records(self):
        """The chunk's Message records in arrival order: (their bytes as a uint8 array,
        channel, log time and offset of each record)."""
        n, chunk_rows, chunk_bytes = self._n, self._rows, self._bytes
        size = np.empty(n, dtype=np.int64)
        channel = np.empty(n, dtype=np.int64)
        log = np.empty(n, dtype=np.int64)
        blocks = []
        for ch, rows in chunk_rows.items():
            order = np.asarray(rows.order, dtype=np.int64)
            head = np.zeros(order.size, dtype=_MESSAGE)
            head["op"], head["channel"] = Opcode.MESSAGE, ch
            head["length"] = _MESSAGE_FIXED + rows.layout.size
            head["log"], head["publish"] = rows.log, rows.publish
            block = np.empty((order.size, _MESSAGE_SIZE + rows.layout.size), np.uint8)
            block[:, :_MESSAGE_SIZE] = head.view(np.uint8).reshape(order.size, -1)
            rows.layout.encode(rows.values, out=block[:, _MESSAGE_SIZE:])
            size[order], channel[order], log[order] = block.shape[1], ch, head["log"]
            blocks.append((order, block))
        for k, ch, lt, pt, data in chunk_bytes:
            size[k], channel[k], log[k] = _MESSAGE_SIZE + len(data), ch, lt
        offset = np.concatenate([[0], np.cumsum(size)[:-1]])
        out = np.empty(int(size.sum()), dtype=np.uint8)
        for order, block in blocks:
            _scatter(out, offset[order], block)
        for k, ch, lt, pt, data in chunk_bytes:      # (header and data copied in place)
            at = int(offset[k])
            _MESSAGE_HEAD.pack_into(out, at, Opcode.MESSAGE, _MESSAGE_FIXED + len(data), ch, 0,
                                    lt, pt)
            out[at + _MESSAGE_SIZE:at + _MESSAGE_SIZE + len(data)] = \
                np.frombuffer(data, dtype=np.uint8)
        return out, channel, log, offset

    def _write_chunk(self, data, channel, log, offset) -> None:
        """``data``: the records (bytes-like: compressed and checked without a copy)."""
        start, end = int(log.min()), int(log.max())
        compressed = self._compress(data)
        chunk = Chunk(message_start_time=start, message_end_time=end,
                      uncompressed_size=len(data), uncompressed_crc=zlib.crc32(data),
                      compression=self._compression, data=compressed)
        chunk_start = self._write(chunk)
        index_start = self._file.tell()
        index_offsets = {}
        for ch in dict.fromkeys(channel.tolist()):      # channels in order of appearance
            index_offsets[ch] = self._file.tell()
            mine = channel == ch
            self._file.write(_message_index(ch, log[mine], offset[mine]))
            self._stats.channel_message_counts[ch] += int(mine.sum())
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_start,
            chunk_length=index_start - chunk_start, message_index_offsets=index_offsets,
            message_index_length=self._file.tell() - index_start,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(data)))
        s = self._stats
        s.message_start_time = min(s.message_start_time, start) if s.message_count else start
        s.message_end_time = max(s.message_end_time, end)
        s.message_count += log.size
        s.chunk_count += 1

    # -- the end ------------------------------------------------------------------------
    def finish(self) -> None:
        """The last chunk, the data end, the summary (schemas, channels, statistics, chunk
        and metadata indexes), the summary offsets and the footer, as mcap's Writer."""
        self.end_chunk()
        self._write(DataEnd(data_section_crc=0))
        summary_start = self._file.tell()
        builder, offsets = RecordBuilder(), []
        groups = [(Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [self._stats]),
                  (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []),
                  (Opcode.METADATA_INDEX, self._metadata_indexes)]
        for opcode, records in groups:
            first = builder.count
            for record in records:
                record.write(builder)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + first,
                                         group_length=builder.count - first))
        offset_start = summary_start + builder.count
        for record in offsets:
            record.write(builder)
        summary = builder.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start),
                         zlib.crc32(summary))
        self._file.write(summary)
        self._write(Footer(summary_start=summary_start, summary_offset_start=offset_start,
                           summary_crc=crc))
        self._file.write(MCAP0_MAGIC)


def _scatter(out: np.ndarray, dst: np.ndarray, block: np.ndarray) -> None:
    """out[dst[i]:dst[i] + width] = block[i] for every row i (dst increasing): a strided
    copy per stretch of equally spaced destinations (the messages of one channel come at a
    steady pace between the odd others), a row at a time only when there is no pace."""
    n, width = block.shape
    if n == 1:
        out[dst[0]:dst[0] + width] = block[0]
        return
    step = np.diff(dst)
    change = np.flatnonzero(step[1:] != step[:-1]) + 1
    starts, ends = np.r_[0, change], np.r_[change, step.size]      # runs of equal step
    if starts.size > n // 4 + 1:
        for i, d in enumerate(dst.tolist()):
            out[d:d + width] = block[i]
        return
    dst, step = dst.tolist(), step.tolist()
    for a, b in zip(starts.tolist(), ends.tolist()):
        # the run of steps a..b-1 covers rows a..b (a row shared by two runs is copied twice):
        # rows a..b-1 as a reshaped slice (a view, cheaper to make than as_strided's), then b
        d, s = dst[a], step[a]
        out[d:d + (b - a) * s].reshape(b - a, s)[:, :width] = block[a:b]
        out[dst[b]:dst[b] + width] = block[b]


def _message_index(channel: int, log, offset) -> bytes:
    """A Message Index record: (log time, offset in the chunk) of each of a channel's
    messages in the chunk."""
    pairs = np.empty((log.size, 2), dtype="<u8")
    pairs[:, 0], pairs[:, 1] = log, offset
    return struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + pairs.nbytes, channel,
                       pairs.nbytes) + pairs.tobytes()
