"""The learned models: the latent model (VAE + stability and stance heads) and the input-space baseline."""

from latentctl.models.pose_head import PoseHead, pose_features
from latentctl.models.latent import (
    InputClassifier,
    LatentModel,
    ModelConfig,
    build_model,
    kl_divergence,
    loss_terms,
    stance_from_logits,
)

__all__ = ["InputClassifier", "LatentModel", "ModelConfig", "PoseHead", "build_model", "kl_divergence", "loss_terms", "pose_features",
           "stance_from_logits"]
