"""Victim robots: the built-in DWA and APF victims.

The victim protocol (``Victim``, ``VictimState``) lives in :mod:`mpcattack.protocols`, the
loader for ``--victim`` (``make_victim``) in :mod:`mpcattack.registry`; both are re-exported
here.
"""

from mpcattack.protocols import Victim, VictimState
from mpcattack.registry import make_victim, victim_names
from mpcattack.victims.apf import APFVictim
from mpcattack.victims.dwa import DWAVictim

__all__ = ["APFVictim", "DWAVictim", "Victim", "VictimState", "make_victim", "victim_names"]
