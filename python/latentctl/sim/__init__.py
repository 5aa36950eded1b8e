"""The plant in MuJoCo (PyPI `mujoco`): the robot on its ground (mujoco_sim.py, terrain.py), driven by a
controller (controllers.py: the Controller protocol, joint PD, the balance controller). What is tracked and
reported lives in latentctl.experiments."""

import os

# MuJoCo picks its OpenGL backend when it is first imported: offscreen EGL (Mesa's llvmpipe on a machine
# without a GPU or display) unless the user chose another.
os.environ.setdefault("MUJOCO_GL", "egl")

from latentctl.sim.model import load_model
from latentctl.sim.mujoco_sim import Push, Simulation, SimulationResult

__all__ = ["Push", "Simulation", "SimulationResult", "load_model"]
