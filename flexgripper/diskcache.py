"""Reading and writing the disk cache's entries (hinge FEMs, bodies, whole plates, designs).

An entry is read only if it loads whole (a damaged or half-written one counts as missing
and is computed again), and written atomically: to a temporary file named after the
process, then renamed, so that two processes filling the same cache never see each other's
half-written files. A cache that cannot be written is no error: the result is only not kept.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["load_npz", "save_npz", "load_text", "save_text"]


def load_npz(path: Path | None) -> dict | None:
    """The arrays of the entry at ``path``, or None (no cache, no entry, or damaged)."""
    if path is None or not path.exists():
        return None
    try:
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None


def load_text(path: Path | None) -> str | None:
    """The text of the entry at ``path``, or None (no cache, no entry, or unreadable)."""
    if path is None or not path.exists():
        return None
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError):
        return None


def _atomic(path: Path, write) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp{path.suffix}")
        write(tmp)
        tmp.replace(path)
    except OSError:
        pass                        # no cache is no error


def save_npz(path: Path | None, arrays: dict) -> None:
    """Keep ``arrays`` at ``path`` (nothing when the cache is off)."""
    if path is not None:
        _atomic(path, lambda tmp: np.savez(tmp, **arrays))


def save_text(path: Path | None, text: str) -> None:
    """Keep ``text`` at ``path`` (nothing when the cache is off)."""
    if path is not None:
        _atomic(path, lambda tmp: tmp.write_text(text))
