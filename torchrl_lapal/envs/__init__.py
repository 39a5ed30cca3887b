"""Transforms of LAPAL, the ``ArmReach`` benchmark env and robosuite ``Door`` (``Door-<arm>-v0``)."""

from torchrl_lapal.envs.arm_reach import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.door import DoorEnv, door_opened, is_door, register_door_envs
from torchrl_lapal.envs.transforms import DiscriminatorReward, LatentActionTransform

register_door_envs()

__all__ = [
    "ArmReachEnv",
    "ArmReachExpert",
    "DiscriminatorReward",
    "DoorEnv",
    "LatentActionTransform",
    "door_opened",
    "is_door",
    "register_door_envs",
]
