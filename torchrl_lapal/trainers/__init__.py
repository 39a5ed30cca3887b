"""Training pieces: the discriminator schedule/relabelling hook and pipeline helpers."""

from torchrl_lapal.trainers.adversarial import AdversarialRewardUpdater, DiscriminatorHook
from torchrl_lapal.trainers.pipeline import (
    evaluate_policy,
    is_arm_reach,
    make_base_env,
    make_expert_policy,
    random_policy,
    train_cvae,
)
from torchrl_lapal.trainers.sac import SACUpdater

__all__ = [
    "AdversarialRewardUpdater",
    "DiscriminatorHook",
    "SACUpdater",
    "evaluate_policy",
    "is_arm_reach",
    "make_base_env",
    "make_expert_policy",
    "random_policy",
    "train_cvae",
]
