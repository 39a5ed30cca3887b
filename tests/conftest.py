from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import collect_demonstrations


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


@pytest.fixture(scope="session")
def arm_demos():
    """64 noisy-expert episodes on a 10-joint ArmReach (3200 transitions), as the example uses."""
    env = ArmReachEnv(10, batch_size=[64], seed=123)
    expert = TensorDictModule(
        ArmReachExpert(env.link_lengths, noise_std=0.03), ["observation"], ["action"]
    )
    return collect_demonstrations(env, expert, 64)
