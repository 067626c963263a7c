"""The device's description (``device_description``, std_msgs/String, latched) as run
metadata: what a recording needs to re-simulate the device, whichever recorder wrote it."""

from __future__ import annotations

import json

__all__ = ["device_metadata", "recorded_parameters", "DEVICE_TOPIC"]

#: last name component of the topic the sim node publishes its description on
DEVICE_TOPIC = "device_description"


def recorded_parameters(meta: dict | None) -> dict:
    """The sim node's parameters in a recording's run metadata (``parameters``, JSON): only
    those it holds ({} for none, or for a value that does not parse)."""
    try:
        params = json.loads((meta or {}).get("parameters") or "{}")
    except (TypeError, ValueError):
        return {}
    return params if isinstance(params, dict) else {}


def device_metadata(text: str) -> dict:
    """Run metadata from a ``device_description`` (the sim node's mechanism and parameters,
    YAML): ``mechanism``, ``parameters`` (JSON), ``mechanism_path``, ``device_version``; a
    description that does not parse gives ``device_description_error`` instead."""
    import yaml

    try:
        d = yaml.safe_load(text)
        if not (isinstance(d, dict) and isinstance(d.get("mechanism"), str)
                and isinstance(d.get("parameters"), dict)):
            raise ValueError("not a mapping with 'mechanism' (text) and 'parameters'")
    except (yaml.YAMLError, ValueError) as exc:
        return {"device_description_error": f"device_description not understood: {exc}"}
    return {"mechanism": d["mechanism"],
            "parameters": json.dumps(d["parameters"], sort_keys=True, default=str),
            "mechanism_path": str(d.get("mechanism_path", "")),
            "device_version": str(d.get("package_version", ""))}
