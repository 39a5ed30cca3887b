"""Gradient routing: which parameter groups each step may move, per mode."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.objectives import SACLoss

from torchrl_lapal import (
    ActionCVAE,
    ArmReachEnv,
    Discriminator,
    DiscriminatorLoss,
    LatentActionTransform,
)
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import make_adversarial_updater

OBS, ACT, LAT = 6, 5, 2


def _grads(module):
    return {
        n: p.grad is not None and bool(p.grad.abs().sum() > 0) for n, p in module.named_parameters()
    }


def _data(n=16):
    return TensorDict(
        expert_observation=torch.randn(n, OBS),
        expert_action=torch.rand(n, ACT) * 2 - 1,
        agent_observation=torch.randn(n, OBS),
        agent_action=torch.rand(n, ACT) * 2 - 1,
        batch_size=[n],
    )


@pytest.mark.parametrize("train_encoder", [False, True])
def test_discriminator_step_routing(train_encoder):
    cvae = ActionCVAE(OBS, ACT, latent_dim=LAT, num_cells=(16,))
    if not train_encoder:
        cvae.requires_grad_(False)
    disc = Discriminator(OBS, LAT, num_cells=(16,))
    loss = DiscriminatorLoss(disc, action_encoder=cvae, train_encoder=train_encoder)
    loss(_data())["loss_discriminator"].backward()
    assert all(_grads(disc).values())
    assert all(_grads(cvae.encoder).values()) == train_encoder
    assert not any(_grads(cvae.decoder).values())


def test_task_agnostic_encoder_gets_no_gradient_even_if_trainable():
    cvae = ActionCVAE(OBS, ACT, latent_dim=LAT, num_cells=(16,))
    disc = Discriminator(OBS, LAT, num_cells=(16,))
    DiscriminatorLoss(disc, action_encoder=cvae)(_data())["loss_discriminator"].backward()
    assert not any(_grads(cvae).values())


def test_gail_discriminator_step_touches_only_discriminator():
    disc = Discriminator(OBS, ACT, num_cells=(16,))
    loss = DiscriminatorLoss(disc)
    loss(_data())["loss_discriminator"].backward()
    assert all(_grads(disc).values())
    assert set(loss.parameters()) == set(disc.parameters())


def test_task_agnostic_update_leaves_a_trainable_cvae_unchanged():
    """Through the updater (optimiser step included), with the CVAE's parameters trainable."""
    cvae = ActionCVAE(OBS, ACT, latent_dim=LAT, num_cells=(16,))
    disc = Discriminator(OBS, LAT, num_cells=(16,))
    demos = TensorDict(
        observation=torch.randn(64, OBS), action=torch.rand(64, ACT) * 2 - 1, batch_size=[64]
    )
    updater = make_adversarial_updater(
        disc, demos, cvae=cvae, lr=1e-2, update_every_frames=1, batch_size=16
    )
    cvae_before = [p.clone() for p in cvae.parameters()]
    disc_before = [p.clone() for p in disc.parameters()]
    agent = TensorDict(
        {
            "observation": torch.randn(16, OBS),
            ("next", "env_action"): torch.rand(16, ACT),
            ("next", "reward"): torch.zeros(16, 1),
        },
        batch_size=[16],
    )
    agent = updater.encode(agent)  # frozen encoder: the latent is written once, at collection
    for frames in range(1, 4):
        updater(agent, frames)
    assert updater.num_updates == 3
    assert all(torch.equal(a, b) for a, b in zip(cvae_before, cvae.parameters()))
    assert all(not torch.equal(a, b) for a, b in zip(disc_before, disc.parameters()))


def test_sac_step_reaches_actor_and_critic_only():
    """Task-agnostic generator step: even a trainable CVAE gets no gradient through the data."""
    base = ArmReachEnv(ACT, batch_size=[4], seed=0)
    obs_dim = 2 * ACT + 6
    cvae = ActionCVAE(obs_dim, ACT, latent_dim=LAT, num_cells=(16,))
    disc = Discriminator(obs_dim, LAT, num_cells=(16,))
    env = TransformedEnv(base, LatentActionTransform(cvae))
    actor = make_sac_actor(obs_dim, env.action_spec[0], num_cells=(16,))
    critic = make_sac_critic(obs_dim, LAT, num_cells=(16,))
    data = env.rollout(8, actor).reshape(-1)
    data = LatentActionTransform(cvae, decode=False)(data)
    loss = SACLoss(actor, critic, action_spec=env.action_spec[0])
    loss.make_value_estimator(gamma=0.99)
    out = loss(data)
    (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
    assert any(_grads(actor).values())
    critic_params = list(loss.qvalue_network_params.values(True, True))
    assert any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in critic_params)
    assert not data["next", "env_action"].requires_grad and not data["latent_action"].requires_grad
    assert all(p.grad is None for p in cvae.parameters())
    assert all(p.grad is None for p in disc.parameters())
