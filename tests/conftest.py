from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import collect_demonstrations


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture
def cheetah_expert(tmp_path):
    """An untrained HalfCheetah policy, as train_expert.py writes it: ``tmp_path/expert/expert.*``.

    Returns the path without suffix (what ``env.expert_path=`` takes). Demonstrations and
    the scripts' wiring need no skill from it.
    """
    pytest.importorskip("mujoco")
    from torchrl.data import Bounded

    from torchrl_lapal.data import save_policy
    from torchrl_lapal.modules.sac import make_sac_actor

    actor = make_sac_actor(17, Bounded(-1, 1, shape=(6,)), num_cells=(16, 16))
    meta = {"env": "HalfCheetah-v5", "env_kwargs": {}}
    return save_policy(
        actor, tmp_path / "expert" / "expert", observation_dim=17, num_cells=(16, 16), metadata=meta
    )


@pytest.fixture(scope="session")
def arm_demos():
    """64 noisy-expert episodes on a 10-joint ArmReach (3200 transitions), as the example uses."""
    env = ArmReachEnv(10, batch_size=[64], seed=123)
    expert = TensorDictModule(
        ArmReachExpert(env.link_lengths, noise_std=0.03), ["observation"], ["action"]
    )
    return collect_demonstrations(env, expert, 64)
