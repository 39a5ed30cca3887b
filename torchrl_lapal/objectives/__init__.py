"""Losses (TorchRL ``LossModule``) and the logits-to-reward mapping."""

from torchrl_lapal.objectives.cvae import CVAELoss
from torchrl_lapal.objectives.discriminator import DiscriminatorLoss
from torchrl_lapal.objectives.rewards import REWARD_FORMS, logits_to_reward
from torchrl_lapal.objectives.sac import FastSACLoss
from torchrl_lapal.objectives.task_aware import TaskAwareSACLoss

__all__ = [
    "REWARD_FORMS",
    "CVAELoss",
    "DiscriminatorLoss",
    "FastSACLoss",
    "TaskAwareSACLoss",
    "logits_to_reward",
]
