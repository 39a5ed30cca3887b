from __future__ import annotations

import warnings

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, TransformedEnv
from torchrl.objectives import SACLoss, SoftUpdate
from torchrl.trainers.algorithms import SACTrainer

from torchrl_lapal import (
    ActionCVAE,
    ArmReachEnv,
    Discriminator,
    DiscriminatorLoss,
    DiscriminatorReward,
    FastSACLoss,
    LatentActionTransform,
)
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import AdversarialRewardUpdater, DiscriminatorHook, ScalarMeans

N, OBS, LAT = 4, 14, 2


def _expert_buffer(size=200):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(size), batch_size=32)
    rb.extend(
        TensorDict(
            observation=torch.randn(size, OBS),
            action=torch.rand(size, N) * 2 - 1,
            batch_size=[size],
        )
    )
    return rb


def test_schedule_counts_updates_per_frames():
    disc = Discriminator(OBS, N, num_cells=(8,))
    updater = AdversarialRewardUpdater(
        DiscriminatorLoss(disc),
        torch.optim.Adam(disc.parameters()),
        _expert_buffer(),
        DiscriminatorReward(disc),
        update_every_frames=256,
        max_updates_per_call=2,
    )
    batch = TensorDict(
        {
            "observation": torch.randn(32, OBS),
            "action": torch.rand(32, N),
            ("next", "reward"): torch.zeros(32, 1),
        },
        batch_size=[32],
    )
    # The backlog at 1024 frames (3 due) drains two per call.
    for frames, expected in [(100, 0), (256, 1), (300, 1), (1024, 3), (1024, 4), (1100, 4)]:
        updater(batch.clone(), frames)
        assert updater.num_updates == expected
    state = updater.state_dict()
    fresh = AdversarialRewardUpdater(
        DiscriminatorLoss(disc),
        torch.optim.Adam(disc.parameters()),
        _expert_buffer(),
        DiscriminatorReward(disc),
    )
    fresh.load_state_dict(state)
    assert fresh.num_updates == 4


def test_metric_means_average_the_updates_between_pops():
    disc = Discriminator(OBS, N, num_cells=(8,))
    updater = AdversarialRewardUpdater(
        DiscriminatorLoss(disc),
        torch.optim.Adam(disc.parameters(), 1e-2),
        _expert_buffer(),
        DiscriminatorReward(disc),
        update_every_frames=10,
    )
    batch = TensorDict(
        {"observation": torch.randn(32, OBS), "action": torch.rand(32, N)}, batch_size=[32]
    )
    updater.maybe_update(batch, 10)
    assert updater.metric_means is None  # off unless a caller asks for it
    updater.metric_means = ScalarMeans()
    for rounds in ((20, 30, 40), (50, 60)):
        seen = []
        for frames in rounds:
            updater.maybe_update(batch, frames)
            seen.append(updater.last_metrics.clone())
        means = updater.metric_means.pop()
        assert set(means) == set(seen[0].keys()) and "loss_discriminator" in means
        for key, value in means.items():
            expected = torch.stack([s[key].float().mean() for s in seen]).mean()
            assert value == pytest.approx(float(expected), rel=1e-5)
    assert updater.metric_means.pop() == {}


def test_learning_rate_decays_linearly_with_the_frames_each_update_is_due_at():
    """``lr_decay_frames``: every group's rate falls from its initial value to 0."""
    disc = Discriminator(OBS, N, num_cells=(8,))
    groups = [{"params": list(disc.parameters()), "lr": 1e-3}]
    updater = AdversarialRewardUpdater(
        DiscriminatorLoss(disc),
        torch.optim.Adam(groups),
        _expert_buffer(),
        DiscriminatorReward(disc),
        update_every_frames=10,
        lr_decay_frames=40,
    )
    batch = TensorDict(
        {"observation": torch.randn(32, OBS), "action": torch.rand(32, N)}, batch_size=[32]
    )
    rates, moved = [], []
    for frames in (10, 20, 30, 40, 50):
        before = [p.detach().clone() for p in disc.parameters()]
        updater.maybe_update(batch, frames)
        rates.append(updater.optimizer.param_groups[0]["lr"])
        moved.append(any(not torch.equal(a, b) for a, b in zip(before, disc.parameters())))
    assert rates == pytest.approx([7.5e-4, 5e-4, 2.5e-4, 0.0, 0.0])
    assert moved == [True, True, True, False, False]  # a zero rate leaves the weights alone
    with pytest.raises(ValueError, match="lr_decay_frames must be >= 1"):
        AdversarialRewardUpdater(
            DiscriminatorLoss(disc),
            torch.optim.Adam(disc.parameters()),
            _expert_buffer(),
            DiscriminatorReward(disc),
            lr_decay_frames=0,
        )


@pytest.mark.parametrize("loss_class", [SACLoss, FastSACLoss])
def test_hook_runs_inside_torchrl_sac_trainer(loss_class):
    torch.manual_seed(0)
    cvae = ActionCVAE(OBS, N, latent_dim=LAT, num_cells=(16,)).requires_grad_(False)
    env = TransformedEnv(ArmReachEnv(N, batch_size=[4], seed=0), LatentActionTransform(cvae))
    actor = make_sac_actor(OBS, env.action_spec[0], num_cells=(16,))
    critic = make_sac_critic(OBS, LAT, num_cells=(16,))
    loss = loss_class(actor, critic, action_spec=env.action_spec[0])
    loss.make_value_estimator(gamma=0.99)
    disc = Discriminator(OBS, LAT, num_cells=(16,))
    before = [p.clone() for p in disc.parameters()]
    reward_transform = Compose(
        LatentActionTransform(cvae, decode=False),
        DiscriminatorReward(disc, action_key="latent_action"),
    )
    updater = AdversarialRewardUpdater(
        DiscriminatorLoss(disc, action_encoder=cvae),
        torch.optim.Adam(disc.parameters(), 1e-3),
        _expert_buffer(),
        reward_transform,
        update_every_frames=16,
        agent_action_key=("next", "env_action"),
    )
    seen = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer = SACTrainer(
            collector=Collector(env, actor, frames_per_batch=32, total_frames=128),
            total_frames=128,
            frame_skip=1,
            optim_steps_per_batch=2,
            loss_module=loss,
            optimizer=torch.optim.Adam(loss.parameters(), 3e-4),
            replay_buffer=TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=32),
            target_net_updater=SoftUpdate(loss, tau=0.01),
            enable_logging=False,
            progress_bar=False,
            save_trainer_file=None,
        )
    DiscriminatorHook(updater).register(trainer)
    trainer.register_op("process_optim_batch", lambda td: seen.append(td) or td)
    trainer.train()
    assert updater.num_updates == 128 // 16
    assert any(not torch.equal(a, b) for a, b in zip(before, disc.parameters()))
    # Every batch reaching the loss was relabelled by the discriminator of that moment.
    assert len(seen) == 2 * 128 // 32
    last = seen[-1]
    with torch.no_grad():
        z = cvae.encode(last["observation"], last["next", "env_action"])
        expected = -torch.nn.functional.softplus(-disc(last["observation"], z))  # log D
    torch.testing.assert_close(last["next", "reward"], expected)
    assert (last["next", "env_reward"] <= 0).all()
