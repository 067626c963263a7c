"""Real-time dynamics: exact zero-order-hold stepping of the (reduced) modal model.

>>> from flexgripper.mechanism import load_model
>>> from flexgripper.dynamics import Engine
>>> engine = Engine.build(load_model("config/gripper.yaml"))   # immutable, shared
>>> sim = engine.new()                                          # mutable state
>>> sim.set_force([0.05]); sim.advance(0.02, 1e-5); sim.outputs().points["C"]
"""

from .engine import Engine
from .simulator import CommandError, CommandStatus, Outputs, Simulator, Trajectory
from .zoh import oscillator_zoh

__all__ = ["CommandError", "CommandStatus", "Engine", "Outputs", "Simulator", "Trajectory",
           "oscillator_zoh"]
