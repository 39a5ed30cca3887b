"""Transforms of LAPAL and the ``ArmReach`` benchmark env."""

from torchrl_lapal.envs.arm_reach import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.transforms import DiscriminatorReward, LatentActionTransform

__all__ = ["ArmReachEnv", "ArmReachExpert", "DiscriminatorReward", "LatentActionTransform"]
