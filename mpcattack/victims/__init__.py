"""Victim robots: the protocol any victim follows, and the built-in DWA and APF victims."""

from mpcattack.victims.apf import APFVictim
from mpcattack.victims.base import Victim, VictimState, make_victim
from mpcattack.victims.dwa import DWAVictim

__all__ = ["APFVictim", "DWAVictim", "Victim", "VictimState", "make_victim"]
