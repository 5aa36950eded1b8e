"""Physics validation in MuJoCo (PyPI `mujoco`): PD tracking of joint trajectories on flat ground, and the
report on a planned walk (walk_sim.py)."""

import os

# MuJoCo picks its OpenGL backend when it is first imported: offscreen EGL (Mesa's llvmpipe on a machine
# without a GPU or display) unless the user chose another.
os.environ.setdefault("MUJOCO_GL", "egl")

from latentctl.sim.mujoco_sim import Push, Simulation, SimulationResult, load_model

__all__ = ["Push", "Simulation", "SimulationResult", "load_model"]
