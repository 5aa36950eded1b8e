"""Physics validation in MuJoCo (PyPI `mujoco`): PD tracking of joint trajectories on flat ground."""

from latentctl.sim.mujoco_sim import Simulation, SimulationResult, load_model

__all__ = ["Simulation", "SimulationResult", "load_model"]
