"""torchrl_lapal: LAPAL (Latent Policies for Adversarial Imitation Learning) for TorchRL."""

from torchrl_lapal.envs import (
    ArmReachEnv,
    ArmReachExpert,
    DiscriminatorReward,
    LatentActionTransform,
)
from torchrl_lapal.modules import ActionCVAE, Discriminator
from torchrl_lapal.objectives import (
    REWARD_FORMS,
    CVAELoss,
    DiscriminatorLoss,
    FastSACLoss,
    TaskAwareSACLoss,
    logits_to_reward,
)

__version__ = "0.1.0"

__all__ = [
    "REWARD_FORMS",
    "ActionCVAE",
    "ArmReachEnv",
    "ArmReachExpert",
    "CVAELoss",
    "Discriminator",
    "DiscriminatorLoss",
    "DiscriminatorReward",
    "FastSACLoss",
    "LatentActionTransform",
    "TaskAwareSACLoss",
    "logits_to_reward",
]
