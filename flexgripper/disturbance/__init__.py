"""Disturbances of the device: its floor's vibration (:mod:`.floor`, the mechanism's
response to it in :mod:`.response`) and a slow thermal drift (:mod:`.thermal`)."""

from .floor import BANDS, CRITERIA, Floor, band_velocity, load_floor_file
from .response import FloorResponse, rigid_translation
from .thermal import ThermalDrift

__all__ = ["BANDS", "CRITERIA", "Floor", "band_velocity", "load_floor_file",
           "FloorResponse", "rigid_translation", "ThermalDrift"]


def disturbed_output(model, params: dict, times, axis: int):
    """What the floor and the thermal drift of the sim parameters ``params`` add to the
    controlled point's ``axis`` (0 x, 1 y) at the device times ``times`` [s] (ascending,
    from 0): a recording's re-simulation. None when neither is on."""
    import numpy as np

    on_floor = params.get("floor", "none") != "none"
    dT = params.get("temperature_step", 0.0)
    if not on_floor and dT == 0.0:
        return None
    point = model.spec.controlled_output[0]
    out = np.zeros(len(times))
    if on_floor:
        resp = FloorResponse(model, Floor(params["floor"], params["noise_seed"],
                                          1.0 / params["publish_rate"]), point,
                             params["max_frequency"], params["full_model"])
        now = 0.0
        for k, t in enumerate(times):
            if t > now:
                resp.step(now, t - now)
                now = t
            out[k] = resp.values()[-3 + axis]
    if dT != 0.0:
        th = ThermalDrift(model, dT, params["temperature_time_constant"])
        out += [th.offset(point, t)[axis] for t in times]
    return out


__all__ += ["disturbed_output"]
