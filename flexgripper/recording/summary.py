"""What a recording holds, as the reader reports it: its messages (:class:`BagMessage`), its
topics (:class:`TopicSummary`) and the whole (:class:`BagSummary`, with ``describe()`` for
people, like ``ros2 bag info``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

__all__ = ["BagMessage", "TopicSummary", "BagSummary"]


class BagMessage(NamedTuple):
    """One recorded message; times in ns since the recording's epoch (usually Unix)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    msg: Any


@dataclass(frozen=True)
class TopicSummary:
    """One topic: ``rate_hz`` is (count - 1) / (last - first), None below two messages."""

    name: str
    type: str
    count: int
    first_ns: int | None
    last_ns: int | None
    rate_hz: float | None
    offered_qos: tuple = ()
    type_hash: str = ""


@dataclass(frozen=True)
class BagSummary:
    """What a recording holds; ``duration_s`` spans the first to the last log time [s]."""

    path: Path
    files: tuple[Path, ...]
    topics: dict[str, TopicSummary]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    duration_s: float
    rate_hz: float | None
    run_metadata: dict[str, str] | None
    ros_distro: str | None
    truncated: bool
    problem: str | None
    problems: tuple[str, ...] = field(default=())

    def describe(self) -> str:
        """A few lines for people, like ``ros2 bag info``."""
        lines = [f"bag:       {self.path}",
                 f"files:     {', '.join(p.name for p in self.files)}",
                 f"messages:  {self.message_count}",
                 f"duration:  {self.duration_s:.6f} s"]
        if self.start_ns is not None:
            lines.append(f"time:      {self.start_ns} .. {self.end_ns} ns")
        if self.run_metadata is not None:
            lines.append(f"flexgripper run metadata: {', '.join(sorted(self.run_metadata))}")
        if self.truncated:
            lines.append(f"TRUNCATED: {self.problem}")
        lines.extend(f"problem:   {p}" for p in self.problems)
        width = max([len(t) for t in self.topics] + [5])
        for t in self.topics.values():
            rate = f"{t.rate_hz:10.3f} Hz" if t.rate_hz is not None else " " * 13
            lines.append(f"  {t.name:<{width}}  {t.count:>9}  {rate}  {t.type}")
        return "\n".join(lines)


def _rate(count: int, first: int | None, last: int | None) -> float | None:
    if count < 2 or first is None or last is None or last <= first:
        return None
    return (count - 1) / ((last - first) * 1e-9)
