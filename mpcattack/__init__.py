"""mpcattack: learn a mobile robot's obstacle avoidance from outside and drive it into a trap."""

__version__ = "0.1.0"
