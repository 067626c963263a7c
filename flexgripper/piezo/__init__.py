"""Piezo stacks: the stack's spec and state (:mod:`.stack`), its Prandtl-Ishlinskii
hysteresis (:mod:`.hysteresis`) and logarithmic creep (:mod:`.creep`)."""

from .creep import Creep, creep_weights
from .hysteresis import PIModel
from .stack import Stack, StackSpec, effective_voltages, parse_stack

__all__ = ["Creep", "creep_weights", "PIModel", "Stack", "StackSpec", "parse_stack",
           "effective_voltages"]
