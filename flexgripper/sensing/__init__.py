"""Sensor models of the device: a displacement sensor at point C and strain gauges on hinges
(noise, bandwidth, range, ADC, latency, bias, drift; seeded), and their messages."""

from .channel import Chain, ou_spectrum, reading_rms
from .instruments import Instruments
from .spec import BRIDGE_ARMS, DisplacementSpec, GaugeSpec, SensorsSpec, parse_sensors

__all__ = ["Chain", "ou_spectrum", "reading_rms", "Instruments", "BRIDGE_ARMS", "DisplacementSpec",
           "GaugeSpec", "SensorsSpec", "parse_sensors"]
