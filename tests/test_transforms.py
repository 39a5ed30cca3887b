from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, ParallelEnv, RewardSum, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_lapal import (
    ActionCVAE,
    ArmReachEnv,
    Discriminator,
    DiscriminatorReward,
    LatentActionTransform,
)

N, OBS, LAT = 5, 16, 2


@pytest.fixture
def cvae():
    return ActionCVAE(OBS, N, latent_dim=LAT, num_cells=(32,))


def test_single_env_specs_and_decoded_action_kept(cvae):
    env = TransformedEnv(ArmReachEnv(N, batch_size=[3], seed=0), LatentActionTransform(cvae))
    assert env.action_spec.shape == (3, LAT)
    assert torch.all(env.action_spec.space.high == cvae.latent_bound)
    data = env.rollout(6)
    decoded = cvae.decode(data["observation"], data["action"])
    torch.testing.assert_close(data["next", "env_action"], decoded)
    # The base env really received the decoded action: replay it on a fresh copy.
    base = ArmReachEnv(N, batch_size=[3], seed=0)
    td = base.reset()
    for t in range(6):
        td["action"] = data["next", "env_action"][:, t]
        td = base.step(td)
        torch.testing.assert_close(td["next", "observation"], data["next", "observation"][:, t])
        td = td["next"].clone()
    check_env_specs(env)


def test_inside_compose_with_other_transforms(cvae):
    t = Compose(StepCounter(), LatentActionTransform(cvae), RewardSum())
    env = TransformedEnv(ArmReachEnv(N, batch_size=[2], seed=0), t)
    check_env_specs(env)
    data = env.rollout(4)
    assert data["next", "env_action"].shape == (2, 4, N)
    assert data["next", "step_count"][:, -1].eq(4).all()


def test_serial_env(cvae):
    env = TransformedEnv(SerialEnv(2, lambda: ArmReachEnv(N, seed=1)), LatentActionTransform(cvae))
    check_env_specs(env)
    assert env.rollout(3)["next", "env_action"].shape == (2, 3, N)
    env.close()


def test_serial_env_with_transform_inside_workers(cvae):
    env = SerialEnv(2, lambda: TransformedEnv(ArmReachEnv(N, seed=1), LatentActionTransform(cvae)))
    check_env_specs(env)
    env.close()


def test_parallel_env(cvae):
    env = TransformedEnv(
        ParallelEnv(2, lambda: ArmReachEnv(N, seed=1), mp_start_method="fork"),
        LatentActionTransform(cvae),
    )
    try:
        check_env_specs(env)
        data = env.rollout(3)
        torch.testing.assert_close(
            data["next", "env_action"], cvae.decode(data["observation"], data["action"])
        )
    finally:
        env.close()


def test_collector_keeps_env_action(cvae):
    env = TransformedEnv(ArmReachEnv(N, batch_size=[4], seed=0), LatentActionTransform(cvae))
    collector = Collector(env, None, frames_per_batch=40, total_frames=80)
    for data in collector:
        assert data["action"].shape[-1] == LAT
        assert data["next", "env_action"].shape[-1] == N
        torch.testing.assert_close(
            data["next", "env_action"], cvae.decode(data["observation"], data["action"])
        )
    collector.shutdown()


def test_wrong_action_dimension_is_a_clear_error():
    cvae = ActionCVAE(OBS, N + 1, latent_dim=LAT, num_cells=(8,))
    with pytest.raises(ValueError, match="CVAE decodes"):
        _ = TransformedEnv(ArmReachEnv(N, seed=0), LatentActionTransform(cvae)).action_spec


def test_replay_buffer_encodes_expert_and_agent_alike_inside_support(cvae):
    for p in cvae.encoder.parameters():
        p.data.mul_(30)  # large means: unsquashed latents would leave the box
    obs, act = torch.randn(64, OBS), torch.rand(64, N) * 2 - 1
    agent = TensorDict({"observation": obs, ("next", "env_action"): act}, batch_size=[64])
    expert = TensorDict({"observation": obs, "action": act}, batch_size=[64])
    rb_agent = TensorDictReplayBuffer(
        storage=LazyTensorStorage(64),
        batch_size=64,
        transform=LatentActionTransform(cvae, decode=False),
    )
    rb_expert = TensorDictReplayBuffer(
        storage=LazyTensorStorage(64),
        batch_size=64,
        transform=LatentActionTransform(cvae, decode=False, encode_action_key="action"),
    )
    rb_agent.extend(agent)
    rb_expert.extend(expert)
    torch.testing.assert_close(rb_agent[:]["latent_action"], rb_expert[:]["latent_action"])
    z = rb_agent.sample()["latent_action"]
    assert z.abs().max() < cvae.latent_bound
    # Neither extend (inverse path) nor sampling or indexing (forward path) touched storage.
    stored = rb_agent.storage.get(slice(None))
    assert "latent_action" not in stored.keys() and stored["next", "env_action"].equal(act)  # noqa: SIM118


def test_discriminator_reward_uses_current_discriminator_at_sample_time():
    disc = Discriminator(
        OBS, N, num_cells=(16,), logit_clip=None
    )  # a bias shift moves logits exactly
    data = TensorDict(
        {
            "observation": torch.randn(32, OBS),
            "action": torch.rand(32, N),
            ("next", "reward"): torch.full((32, 1), 7.0),
        },
        batch_size=[32],
    )
    rb = TensorDictReplayBuffer(
        storage=LazyTensorStorage(32),
        batch_size=32,
        transform=DiscriminatorReward(disc, form="airl"),
    )
    rb.extend(data)
    first = rb.sample()
    torch.testing.assert_close(
        first["next", "reward"], disc(first["observation"], first["action"]).detach()
    )
    assert first["next", "env_reward"].eq(7.0).all()
    with torch.no_grad():
        disc.net[-1].bias.add_(1.0)
    second = rb.sample()
    after = disc(second["observation"], second["action"]).detach()
    torch.testing.assert_close(second["next", "reward"], after)
    with torch.no_grad():
        disc.net[-1].bias.sub_(1.0)
    torch.testing.assert_close(
        second["next", "reward"], disc(second["observation"], second["action"]) + 1.0
    )
    assert rb[:]["next", "reward"].shape == (
        32,
        1,
    )  # indexing returns storage views: still untouched
    stored = rb.storage.get(slice(None))
    assert stored["next", "reward"].eq(7.0).all() and "env_reward" not in stored["next"].keys()  # noqa: SIM118


def test_discriminator_reward_relabelling_twice_keeps_env_reward():
    disc = Discriminator(OBS, N, num_cells=(16,))
    t = DiscriminatorReward(disc)
    td = TensorDict(
        {
            "observation": torch.randn(4, OBS),
            "action": torch.rand(4, N),
            ("next", "reward"): torch.full((4, 1), 3.0),
        },
        batch_size=[4],
    )
    out = t(t(td))
    assert out["next", "env_reward"].eq(3.0).all()
    assert "env_reward" not in td["next"].keys()  # noqa: SIM118 - the input is left as it was


def test_discriminator_reward_on_env(cvae):
    disc = Discriminator(OBS, LAT, num_cells=(16,))
    env = TransformedEnv(
        ArmReachEnv(N, batch_size=[2], seed=0),
        Compose(
            LatentActionTransform(cvae), DiscriminatorReward(disc, action_encoder=cvae, form="gail")
        ),
    )
    check_env_specs(env)
    data = env.rollout(3)
    # On an env the reward reads the action the base env received: the decoded env action.
    latent = cvae.encode(data["observation"], data["next", "env_action"])
    expected = torch.nn.functional.softplus(disc(data["observation"], latent)).detach()
    torch.testing.assert_close(data["next", "reward"], expected)
    assert (data["next", "env_reward"] <= 0).all()  # ArmReach's own reward is a negative distance


def test_bad_reward_form():
    with pytest.raises(ValueError, match="Unknown reward form"):
        DiscriminatorReward(Discriminator(3, 2), form="nope")
