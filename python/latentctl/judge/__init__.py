"""Judging trajectories by physics, not by the networks that planned them: the C++ core's kinematics, the
support polygon, the oracle, joint limits, self-collision and speed (physics.py), and Table I (table.py)."""
