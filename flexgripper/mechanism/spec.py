"""A mechanism as parsed from its file, before assembly: its bodies, hinges, actuators,
output points and damping (frozen dataclasses, SI units), and the planar axes of a point.
:mod:`flexgripper.mechanism.description` reads them from YAML and checks them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..hinge.profiles import Profile
from ..materials import Material

if TYPE_CHECKING:
    from ..piezo import StackSpec

__all__ = ["BodySpec", "HingeSpec", "ActuatorSpec", "OutputSpec", "DampingSpec",
           "MechanismSpec", "AXES", "BODY_MODES_BELOW", "MAX_BODY_MODES_BELOW",
           "PLATE_THICKNESS_RANGE", "MAX_DAMPING_RATIO", "RAYLEIGH_FREQUENCY_RANGE"]

#: fixed-interface (Craig-Bampton) modes of an elastic body are kept up to this frequency
#: [Hz]: four times the engine's default max_frequency (20 kHz). Against the whole-plate
#: FEM, 40 kHz left the gripper's f3 (27 kHz, the shuttle swaying) 1.2 % high and the slim
#: variant's 4 %; 80 kHz brings both to 0.6 % for two more DOFs
BODY_MODES_BELOW = 80e3
#: most body_modes_below [Hz]: 50 times the engine's default band (20 kHz); modes above it
#: add dofs, not accuracy, and finding them all took 8 s at 1 MHz and 2 min at 10 MHz
MAX_BODY_MODES_BELOW = 1e6
#: plate thickness [m]: micro-gripper plates are cut from 10 um (silicon, foil) to a few mm
#: (wire EDM) of sheet; beyond 1 um .. 0.1 m a unit slip (mm for m), and the plate's FEM
#: goes singular (1e-300 m, 1e300 m) or its hinges stop being thin flexures
PLATE_THICKNESS_RANGE = (1e-6, 0.1)
#: largest damping ratio: 1 is critical damping, a flexure's is 1e-4 .. 0.05 (a damper, an
#: oil bath add some); above 10 it is a slip (a percentage for a fraction), and 1e300
#: turned the simulation into nan
MAX_DAMPING_RATIO = 10.0
#: Rayleigh fit frequencies [Hz]: a flexure device's modes lie from Hz to MHz; outside
#: 0.01 Hz .. 100 MHz a slip, whose alpha and beta overflow or vanish
RAYLEIGH_FREQUENCY_RANGE = (1e-2, 1e8)


@dataclass(frozen=True)
class BodySpec:
    name: str
    outline: np.ndarray          # (k, 2) [m]
    grounded: bool
    mass: float                  # [kg]
    centroid: np.ndarray         # (2,) [m]
    inertia: float               # about the centroid [kg m^2]
    clamp: np.ndarray | None = None  # grounded, elastic: the piece of outline held [m]


@dataclass(frozen=True)
class HingeSpec:
    name: str
    profile: Profile
    position: np.ndarray         # centre [m]
    direction: np.ndarray        # unit vector from bodies[0] to bodies[1]
    bodies: tuple                # (first, second)
    segments: int

    @property
    def start(self) -> np.ndarray:
        return self.position - 0.5 * self.profile.length * self.direction

    @property
    def end(self) -> np.ndarray:
        return self.position + 0.5 * self.profile.length * self.direction


@dataclass(frozen=True)
class ActuatorSpec:
    name: str
    body: str
    point: np.ndarray
    direction: np.ndarray
    force_min: float             # the command's limits: [N], or [V] for a stack
    force_max: float
    reaction_body: str | None = None
    stack: StackSpec | None = None     # a piezo stack in series (flexgripper.piezo)

    @property
    def unit(self) -> str:
        """The command's unit: N for a force, V for a stack."""
        return "N" if self.stack is None else "V"


@dataclass(frozen=True)
class OutputSpec:
    name: str
    body: str
    point: np.ndarray


@dataclass(frozen=True)
class DampingSpec:
    model: str                   # "rayleigh" | "modal"
    ratios: tuple                # rayleigh: (zeta1, zeta2); modal: one per mode (last repeats)
    frequencies: tuple | None = None   # rayleigh [Hz]
    modes: tuple | None = None         # rayleigh: 1-based mode numbers


@dataclass(frozen=True)
class MechanismSpec:
    name: str
    description: str
    material: Material
    plate_thickness: float
    plane: str
    hinge_method: str
    mass_model: str
    bodies: tuple
    hinges: tuple
    actuators: tuple
    outputs: tuple
    damping: DampingSpec
    controlled_output: tuple     # (output name, axis index 0 x | 1 y | 2 theta)
    source_text: str = ""
    source_path: str = ""
    body_model: str = "rigid"    # rigid | elastic (the file's default is elastic)
    body_modes_below: float = BODY_MODES_BELOW   # fixed-interface body modes kept [Hz]
    jaws: tuple = ()             # JawSpec: faces an object can touch (mechanism/jaws.py)
    sensors: object = None       # sensing.SensorsSpec (None: the default sensors)
    driver: object = None        # actuation.DriverSpec (None: the default force driver)

    def body(self, name: str) -> BodySpec:
        return next(b for b in self.bodies if b.name == name)


#: the planar degrees of freedom of a point, in the order used everywhere
AXES = ("x", "y", "theta")
