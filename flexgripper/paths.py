"""Where the installed configuration files are.

The config files live in the repository's ``config/`` and are installed to
``share/flexgripper/config`` (colcon or pip). Lookup order: the ROS ament index (when
ament_index_python is importable), ``<prefix>/share/flexgripper/config`` of this Python,
then the source tree next to the package (editable installs and checkouts).
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import InputError

__all__ = ["config_dir", "config_path", "resolve_mechanism", "EXAMPLES"]

#: Short names of the example mechanisms.
EXAMPLES = {"gripper": "gripper.yaml", "fourbar": "fourbar.yaml",
            "gripper_piezo": "gripper_piezo.yaml"}


def _candidates():
    try:  # ROS mode
        from ament_index_python.packages import get_package_share_directory

        yield Path(get_package_share_directory("flexgripper")) / "config"
    except Exception:  # not a ROS install, or not found there
        pass
    yield Path(sys.prefix) / "share" / "flexgripper" / "config"
    yield Path(__file__).resolve().parent.parent / "config"


def config_dir() -> Path:
    for c in _candidates():
        if (c / "gripper.yaml").is_file():
            return c
    raise InputError(["config: cannot find the installed config folder (looked in the ament "
                      "index, share/flexgripper/config and the source tree)"])


def config_path(name: str) -> Path:
    return config_dir() / name


def resolve_mechanism(name) -> str:
    """A mechanism file path; 'gripper', 'fourbar' (or their file names) name the examples."""
    s = str(name)
    p = Path(s)
    if p.is_file():
        return s
    if s in EXAMPLES or s in EXAMPLES.values():
        return str(config_path(EXAMPLES.get(s, s)))
    if not p.exists():
        raise InputError([f"no such file (examples: {', '.join(EXAMPLES)})"], where=s)
    return s
