"""Disturbances of the device: its floor's vibration (:mod:`.floor`, the mechanism's
response to it in :mod:`.response`) and a slow thermal drift (:mod:`.thermal`)."""

from .floor import BANDS, CRITERIA, Floor, band_velocity, load_floor_file
from .response import FloorResponse, rigid_translation
from .thermal import ThermalDrift

__all__ = ["BANDS", "CRITERIA", "Floor", "band_velocity", "load_floor_file",
           "FloorResponse", "rigid_translation", "ThermalDrift"]

