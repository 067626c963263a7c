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
from mcap.records import Channel, Message, Metadata, Schema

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
