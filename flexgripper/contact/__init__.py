"""Objects between the jaws and their contact with them (SPEC section 2, Contact)."""

from .objects import PRESETS, ObjectSpec, parse_object
from .simulator import ContactSimulator, ContactState, JawContact

__all__ = ["ContactSimulator", "ContactState", "JawContact", "ObjectSpec", "PRESETS",
           "parse_object"]
