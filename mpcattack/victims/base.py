"""The victim protocol's names, re-exported for existing imports.

The protocol lives in :mod:`mpcattack.protocols`, the loader for ``--victim`` in
:mod:`mpcattack.registry`.
"""

from __future__ import annotations

from mpcattack.protocols import Kinematics, Victim, VictimState
from mpcattack.registry import VICTIMS, make_victim

BUILTIN = tuple(VICTIMS)

__all__ = ["BUILTIN", "Kinematics", "Victim", "VictimState", "make_victim"]
