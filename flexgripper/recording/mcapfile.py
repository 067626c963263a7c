"""The MCAP files of a bag folder, and one MCAP file as the reader sees it: what is checked when it is opened (magic, footer,
summary), and the strict parsing of the records that stand outside chunks (which carry no
CRC). Private to :mod:`flexgripper.recording.reader`."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import yaml

from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from ..errors import InputError

MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.pack("<BQ", Opcode.FOOTER, 20)
_OPCODE_NAMES = {int(o): o.name.lower() for o in Opcode}


class _Clipped:
    """A file whose read(n) asks for no more than what is left of it, for the mcap
    library's readers: a damaged length field would otherwise have them allocate that many
    bytes first (a buffered read(n) does), gigabytes from one flipped byte."""

    def __init__(self, fh, size: int):
        self._fh, self._size = fh, size

    def read(self, n: int = -1) -> bytes:
        left = max(0, self._size - self._fh.tell())
        return self._fh.read(left if n is None or n < 0 else min(n, left))

    def seek(self, *args) -> int:
        return self._fh.seek(*args)

    def tell(self) -> int:
        return self._fh.tell()

    def seekable(self) -> bool:
        return True

    def readable(self) -> bool:
        return True


class _File:
    """One MCAP file: what was checked at open and what a pass through it found."""

    def __init__(self, path: Path):
        self.path = path
        self.size = path.stat().st_size
        if self.size == 0:
            raise InputError("is empty (0 bytes): the recorder wrote nothing", where=str(path))
        with open(path, "rb") as fh:
            head = fh.read(8)
            if len(head) < 8 and MAGIC.startswith(head):
                raise InputError(f"is cut after {self.size} bytes, inside the MCAP magic",
                                 where=str(path))
            if head != MAGIC:
                raise InputError("is not an MCAP file (it does not start with the MCAP magic)",
                                 where=str(path))
            fh.seek(max(self.size - 37, 0))
            tail = fh.read()
        self.complete = (self.size >= 8 + 37 and tail[-8:] == MAGIC
                         and tail[:9] == _FOOTER)
        self.summary = None
        if self.complete:
            try:
                with open(path, "rb") as fh:
                    self.summary = make_reader(_Clipped(fh, self.size)).get_summary()
            except Exception:       # a damaged summary: fall back to reading the data
                self.summary = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        if self.summary is not None:
            self.schemas.update(self.summary.schemas)
            self.channels.update(self.summary.channels)
        self.chunk_channels: dict[int, tuple] = {}
        if self.summary is not None:
            for ci in self.summary.chunk_indexes:
                self.chunk_channels[ci.chunk_start_offset] = (
                    set(ci.message_index_offsets) if ci.message_index_length else None,
                    ci.message_start_time, ci.message_end_time)
        self.metadata_known = False     # all Metadata records of the file seen
        self.truncated = not self.complete
        self.problem = (None if self.complete else
                        f"{path.name}: no MCAP footer: the file was cut (writer killed?); "
                        "it is read up to its last complete chunk")
        self.problems: list[str] = []
        self.metadata_damaged = False   # the run metadata's checksum failed


#: parsers of the records that stand outside chunks
_READERS = {Opcode.MESSAGE: Message.read, Opcode.SCHEMA: lambda s, n: Schema.read(s),
            Opcode.CHANNEL: lambda s, n: Channel.read(s),
            Opcode.METADATA: lambda s, n: _metadata_record(s.read(n))}


def _metadata_record(body: bytes) -> Metadata:
    """A Metadata record's body, strictly: its name, then a map whose declared byte length
    its (key, value) strings fill exactly, as does the map the record. Hand-written because
    the mcap library's parser takes a damaged string length for a long value (and reads
    the following keys into it)."""
    b, p = memoryview(body), 0

    def u32() -> int:
        nonlocal p
        if p + 4 > len(b):
            raise ValueError("a length runs past the record")
        p += 4
        return int.from_bytes(b[p - 4:p], "little")

    def text(limit: int) -> str:
        nonlocal p
        n = u32()
        if p + n > limit:
            raise ValueError("a string runs past its map")
        p += n
        return str(b[p - n:p], "utf-8")

    name = text(len(b))
    size = u32()
    end = p + size
    if end != len(b):
        raise ValueError("the map's length does not fill the record")
    entries = {}
    while p < end:
        key = text(end)
        entries[key] = text(end)
    return Metadata(name=name, metadata=entries)


def _cut_message(f: _File, pos: int, opcode, length, last_chunk_end) -> str:
    where = (f"inside a {_OPCODE_NAMES.get(opcode, f'opcode {opcode:#x}')} record that "
             f"starts at byte {pos} and needs {9 + length} bytes"
             if opcode is not None else "between two records, without a footer")
    upto = (f"; messages up to log time {last_chunk_end} ns (the last complete chunk) "
            "were read" if last_chunk_end is not None else "; it holds no complete chunk")
    return (f"{f.path.name} is truncated: it ends after {f.size} bytes, {where} "
            f"(the writer did not finish){upto}")


def _bag_files(path: Path) -> tuple[list[Path], dict | None]:
    """The MCAP files of a bag folder or file, and the folder's metadata.yaml if any."""
    if not path.exists():
        raise InputError("does not exist", where=str(path))
    if path.is_file():
        return [path], None
    meta = None
    meta_path = path / "metadata.yaml"
    if meta_path.is_file():
        try:
            doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            meta = doc["rosbag2_bagfile_information"]
            storage = meta.get("storage_identifier", "")
            listed = [path / p for p in meta.get("relative_file_paths", [])]
        except (yaml.YAMLError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise InputError(f"is not a rosbag2 metadata file ({exc})",
                             where=str(meta_path)) from None
        if storage != "mcap":
            raise InputError(f"storage_identifier is {storage!r}; only MCAP bags are read "
                             "(convert with `ros2 bag convert`)", where=str(meta_path))
        if meta.get("compression_mode"):
            raise InputError(f"rosbag2 {meta.get('compression_mode')!r}-mode compression "
                             "is not supported; decompress the bag first",
                             where=str(meta_path))
        missing = [p.name for p in listed if not p.is_file()]
        if missing:
            verb = "is" if len(missing) == 1 else "are"
            raise InputError(f"lists {', '.join(missing)}, which {verb} not in the folder",
                             where=str(meta_path))
        if listed:
            return listed, meta

    def index(p: Path):
        m = re.search(r"_(\d+)$", p.stem)
        return (int(m.group(1)) if m else -1, p.name)
    files = sorted(path.glob("*.mcap"), key=index)
    if not files:
        raise InputError("holds no .mcap file (not a bag folder, or not MCAP storage)",
                         where=str(path))
    return files, meta


# --------------------------------------------------------------------------------------------
# reading a file record by record (what _raw does, step by step)

_READ = (Opcode.CHUNK, Opcode.MESSAGE, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA,
         Opcode.DATA_END, Opcode.FOOTER)


class _Wanted:
    """Which messages and chunks a read wants: its topics and log-time range."""

    def __init__(self, f: _File, wanted, start_ns, end_ns):
        self.f, self.wanted, self.start_ns, self.end_ns = f, wanted, start_ns, end_ns

    def keep(self, msg: Message) -> bool:
        f = self.f
        if self.start_ns is not None and msg.log_time < self.start_ns:
            return False
        if self.end_ns is not None and msg.log_time >= self.end_ns:
            return False
        ch = f.channels.get(msg.channel_id)
        if ch is None:
            note = f"{f.path.name}: messages on undeclared channel {msg.channel_id} skipped"
            if note not in f.problems:
                f.problems.append(note)
            return False
        return self.wanted is None or ch.topic in self.wanted

    def skip_chunk(self, offset: int) -> bool:
        """Whether the chunk at ``offset`` holds nothing wanted, by its index."""
        f, wanted = self.f, self.wanted
        info = f.chunk_channels.get(offset)
        if info is None:
            return False
        ids, t0, t1 = info
        if (self.start_ns is not None and t1 < self.start_ns) or \
                (self.end_ns is not None and t0 >= self.end_ns):
            return True
        if wanted is None or ids is None or any(i not in f.channels for i in ids):
            return False
        return not any(f.channels[i].topic in wanted for i in ids)


def _record_head(f: _File, fh, pos: int, last_chunk_end):
    """(opcode, length, end) of the record at ``pos``; None at the end of the file or where
    it is cut (the cut is noted on ``f``)."""
    if pos + 9 > f.size:
        f.metadata_known = True
        if not f.complete:
            f.problem = _cut_message(f, pos, None, None, last_chunk_end)
        return None
    opcode, length = struct.unpack("<BQ", fh.read(9))
    end = pos + 9 + length
    if end > f.size:
        f.metadata_known = True
        f.truncated = True
        f.problem = _cut_message(f, pos, opcode, length, last_chunk_end)
        return None
    return opcode, length, end


def _data_over(f: _File) -> None:
    """DATA_END or FOOTER: every message was read; a missing summary is noted."""
    f.metadata_known = True
    if not f.complete:
        f.problem = (f"{f.path.name}: the summary section was cut off after {f.size} bytes; "
                     f"all messages were read")


def _chunk_records(f: _File, stream, pos: int, last_chunk_end):
    """The records of the chunk at ``pos`` (its CRC checked) and its end time; none, and
    the problem noted, when it is corrupt."""
    try:
        chunk = Chunk.read(stream)
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:
        f.problems.append(f"{f.path.name}: chunk at byte {pos} is corrupt "
                          f"({exc or type(exc).__name__}); skipped")
        return [], last_chunk_end
    return records, chunk.message_end_time


def _outside_record(f: _File, opcode: int, stream, length: int, pos: int) -> list:
    """The record outside the chunks at ``pos`` (no CRC: parsed with care), in a list;
    none, and the problem noted, when it is corrupt. Metadata is taken here."""
    try:
        rec = _READERS[opcode](stream, length)
    except Exception as exc:  # noqa: BLE001 -- damage, named here
        f.problems.append(f"{f.path.name}: record at byte {pos} is corrupt "
                          f"({type(exc).__name__}); skipped")
        return []
    if opcode == Opcode.METADATA:
        f.metadata[rec.name] = rec.metadata
        return []
    return [rec]


def _take(f: _File, rec) -> bool:
    """Note a schema or channel on ``f``; True for a message."""
    if isinstance(rec, Message):
        return True
    if isinstance(rec, Schema):
        f.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        f.channels[rec.id] = rec
    return False
