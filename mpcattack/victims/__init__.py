"""Victim robots: the built-in DWA and APF victims, and the loader for ``--victim``.

The victim protocol (``Victim``, ``VictimState``) lives in :mod:`mpcattack.protocols` and is
re-exported here.
"""

from mpcattack.protocols import Victim, VictimState
from mpcattack.victims.apf import APFVictim
from mpcattack.victims.base import make_victim
from mpcattack.victims.dwa import DWAVictim

__all__ = ["APFVictim", "DWAVictim", "Victim", "VictimState", "make_victim"]
