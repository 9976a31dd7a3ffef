"""The simulated world: kinematics, sensor, attacker body, closed-loop simulator, trajectories."""
