"""Training, checkpoints, evaluation and sweeps of the learned models."""

from latentctl.models.checkpoint import load_checkpoint, save_checkpoint
from latentctl.training.trainer import TrainConfig, train

__all__ = ["TrainConfig", "load_checkpoint", "save_checkpoint", "train"]
