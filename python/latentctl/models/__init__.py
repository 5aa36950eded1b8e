"""The learned models: the latent model (VAE + stability and stance heads) and the input-space baseline,
the pose head, and their files on disk (checkpoint.py). Models know tensors and the gait's vocabulary,
not the dataset package."""

from latentctl.models.checkpoint import load_checkpoint, save_checkpoint
from latentctl.models.latent import (
    ACTIVE_VARIANCE,
    InputClassifier,
    LatentModel,
    ModelConfig,
    build_model,
    kl_divergence,
    loss_terms,
    model_outputs,
    stance_from_logits,
)
from latentctl.models.pose_head import PoseHead, pose_features

__all__ = ["ACTIVE_VARIANCE", "InputClassifier", "LatentModel", "ModelConfig", "PoseHead", "build_model",
           "kl_divergence", "load_checkpoint", "loss_terms", "model_outputs", "pose_features", "save_checkpoint",
           "stance_from_logits"]
