"""Env factories: the base env of an id (ArmReach, gymnasium, robosuite Door) and its success test."""

from __future__ import annotations

import re
from collections.abc import Callable

import gymnasium
import torch
from torchrl.envs import DoubleToFloat, EnvBase, GymEnv, GymWrapper, TransformedEnv

from torchrl_lapal.envs.arm_reach import ArmReachEnv
from torchrl_lapal.envs.door import door_opened, is_door

__all__ = ["env_folder_name", "is_arm_reach", "make_base_env", "make_success_fn"]

#: A per-step success test on a rollout: the ``("next", "observation")`` batch -> bool tensor.
SuccessFn = Callable[[torch.Tensor], torch.Tensor]

_ARM_REACH = re.compile(r"^ArmReach(?:-(\d+))?$")


def is_arm_reach(env_name: str) -> bool:
    """Whether ``env_name`` names the ``ArmReach`` task (``ArmReach`` or ``ArmReach-<N>``)."""
    return _ARM_REACH.match(env_name) is not None


def env_folder_name(env_name: str) -> str:
    """Default folder name of an env's expert and demos: lower case, version suffix dropped.

    Examples:
        >>> env_folder_name("HalfCheetah-v5"), env_folder_name("Door-Sawyer-v0")
        ('halfcheetah', 'door-sawyer')
    """
    return re.sub(r"-v\d+$", "", env_name).lower()


class _DropInfo(gymnasium.Wrapper):
    """A gymnasium env whose ``step`` and ``reset`` return empty info dicts."""

    def step(self, action):
        observation, reward, terminated, truncated, _ = self.env.step(action)
        return observation, reward, terminated, truncated, {}

    def reset(self, **kwargs):
        observation, _ = self.env.reset(**kwargs)
        return observation, {}


def make_base_env(
    env_name: str,
    *,
    num_envs: int = 1,
    seed: int = 0,
    device: str | torch.device = "cpu",
    num_joints: int | None = None,
    env_kwargs: dict | None = None,
    keep_info: bool = False,
) -> EnvBase:
    """The env without LAPAL transforms: ``ArmReach[-N]`` (batched in torch) or a gymnasium id.

    Gymnasium envs are wrapped with ``DoubleToFloat``; ``num_envs > 1`` steps them in
    one gymnasium ``SyncVectorEnv`` behind TorchRL's ``GymWrapper`` (same-step
    autoreset), the fastest way to run 8 MuJoCo envs on this 2-core machine among
    ``SerialEnv``, ``ParallelEnv``, ``AsyncVectorEnv`` and a two-worker
    ``MultiSyncCollector`` (``benchmarks/throughput/table.md``). Their sub-envs' info
    dicts are dropped unless ``keep_info=True``: TorchRL's vector-env reader turns each
    step's info into a TensorDict and writes every entry into the rollout (Humanoid-v5:
    22 extra keys), which cost 14-25% of 8-env stepping here and nothing in this
    package reads; the final observation of an autoreset episode is still read. ``ArmReach``
    takes its joint count from ``ArmReach-<N>`` or ``num_joints`` (default 10).

    Examples:
        >>> make_base_env("ArmReach-3", num_envs=4).batch_size
        torch.Size([4])
    """
    env_kwargs = dict(env_kwargs or {})
    match = _ARM_REACH.match(env_name)
    if match:
        n = int(match.group(1)) if match.group(1) else (num_joints or 10)
        return ArmReachEnv(n, batch_size=[num_envs], seed=seed, device=device, **env_kwargs)

    if num_envs == 1:
        env: EnvBase = TransformedEnv(
            GymEnv(env_name, device=device, **env_kwargs), DoubleToFloat()
        )
    else:  # the fastest of the options measured by benchmarks/throughput.py (collection section)

        def make_one():
            one = gymnasium.make(env_name, **env_kwargs)
            return one if keep_info else _DropInfo(one)

        vec = gymnasium.vector.SyncVectorEnv(
            [make_one] * num_envs,
            autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP,  # what GymWrapper accepts
        )
        env = TransformedEnv(GymWrapper(vec, device=device), DoubleToFloat())
    env.set_seed(seed)
    return env


def make_success_fn(env_name: str) -> SuccessFn | None:
    """The per-step success test of ``env_name`` for :func:`evaluate_episodes`, ``None`` if it has none.

    ``Door-<arm>-v0``: the door is open (:func:`~torchrl_lapal.envs.door_opened`).

    Examples:
        >>> make_success_fn("Door-Sawyer-v0").__name__, make_success_fn("ArmReach-3")
        ('door_opened', None)
    """
    return door_opened if is_door(env_name) else None
