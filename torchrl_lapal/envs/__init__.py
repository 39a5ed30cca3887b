"""Transforms of LAPAL, env factories, the ``ArmReach`` benchmark env and robosuite ``Door``."""

from torchrl_lapal.envs.arm_reach import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.door import DoorEnv, door_opened, is_door, register_door_envs
from torchrl_lapal.envs.factory import (
    env_folder_name,
    is_arm_reach,
    make_base_env,
    make_success_fn,
)
from torchrl_lapal.envs.transforms import DiscriminatorReward, LatentActionTransform

register_door_envs()

__all__ = [
    "ArmReachEnv",
    "ArmReachExpert",
    "DiscriminatorReward",
    "DoorEnv",
    "LatentActionTransform",
    "door_opened",
    "env_folder_name",
    "is_arm_reach",
    "is_door",
    "make_base_env",
    "make_success_fn",
    "register_door_envs",
]
