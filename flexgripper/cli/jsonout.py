"""The commands' ``--json`` output: strict JSON, NaN and inf as null (JSON has no such
numbers: Python's ``NaN`` and ``Infinity`` break every other reader)."""

from __future__ import annotations

import json

from ..control.identified import plain

__all__ = ["print_json"]


def print_json(obj) -> None:
    print(json.dumps(plain(obj, finite=True), indent=2, allow_nan=False))
