"""Output paths of the commands, checked before any work: a run must not fail at its end
because the folder is missing or the name has no image extension."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["output_file", "output_folder", "writable"]


def writable(folder: Path) -> str | None:
    """None if a file can be created in ``folder``, else why not: a probe file, because
    permissions alone do not tell (root passes every access check, and a read-only or
    virtual file system refuses only the write)."""
    import tempfile

    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".flexgripper-probe-"):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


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
    why = writable(parent)
    if why is not None:
        raise InputError([f"{option} {path}: cannot write in the folder {parent} ({why})"])


def output_folder(option: str, path) -> None:
    """The folder ``path`` (given with ``option``) is there or can be made (with its
    parents, as the writers make it), and written."""
    if path is None:
        return
    p = Path(path).absolute()
    if p.exists() and not p.is_dir():
        raise InputError([f"{option} {path}: is a file; name a folder"])
    base = p
    while not base.exists():                 # the nearest folder that is there
        base = base.parent
    if not base.is_dir():
        raise InputError([f"{option} {path}: {base} is a file, not a folder"])
    why = writable(base)
    if why is not None:
        raise InputError([f"{option} {path}: cannot write in the folder {base} ({why})"])
