"""Output paths of the commands, checked before any work: a run must not fail at its end
because the folder is missing or the name has no image extension."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError

__all__ = ["output_file"]


def output_file(option: str, path, suffixes: tuple[str, ...]) -> None:
    """``path`` (given with ``option``) can be written as one of ``suffixes``."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise InputError([f"{option} {path}: is a folder; name a file "
                          f"({' or '.join(suffixes)})"])
    if p.suffix.lower() not in suffixes:
        raise InputError([f"{option} {path}: name a {' or '.join(suffixes)} file"])
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError([f"{option} {path}: the folder {parent} does not exist"])
    if not os.access(parent, os.W_OK):
        raise InputError([f"{option} {path}: the folder {parent} is not writable"])
