"""A bag's folder: made ready for a new bag (an existing one replaced only when asked, and
nothing else in it deleted), and locked while one writer writes into it."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import InputError

__all__ = ["prepare_folder", "lock_folder", "unlock_folder"]


def prepare_folder(bag_dir: Path, overwrite: bool) -> None:
    """An empty folder for a new bag: made, or emptied of a bag's files with ``overwrite``."""
    if bag_dir.exists() and not bag_dir.is_dir():
        raise InputError("exists and is not a folder; a rosbag2 bag is a folder",
                         where=str(bag_dir))
    if bag_dir.is_dir():
        entries = sorted(bag_dir.iterdir())
        if entries and not overwrite:
            raise InputError("folder exists and is not empty (a bag is already there?); "
                             "choose a new folder or overwrite it (--overwrite)",
                             where=str(bag_dir))
        ours = [e for e in entries if e.is_file() and (
            e.name in ("metadata.yaml", ".metadata.yaml.tmp") or e.suffix == ".mcap")]
        others = [e.name for e in entries if e not in ours]
        if others:
            raise InputError("overwriting replaces a bag, but this folder also holds "
                             f"{', '.join(others[:5])}; not deleting them", where=str(bag_dir))
        for e in ours:
            e.unlink()
    bag_dir.mkdir(parents=True, exist_ok=True)


def lock_folder(bag_dir: Path):
    """Hold an exclusive lock (flock, released by the system if the process dies) on
    ``.NAME.lock`` beside the bag folder: one writer per bag. Returns (fd, path), or None
    where flock does not exist."""
    try:
        import fcntl
    except ImportError:                   # not POSIX: no lock
        return None
    lock = bag_dir.parent / f".{bag_dir.name}.lock"
    bag_dir.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise InputError(f"a writer (pid {holder}) is already writing a bag into this folder "
                         f"(lock {lock}); choose another folder or let it finish",
                         where=str(bag_dir)) from None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd, lock


def unlock_folder(held) -> None:
    if held is not None:
        fd, lock = held
        try:
            lock.unlink()
        except OSError:
            pass
        os.close(fd)
