"""Fault injection: bad values from the env, the demos and a restored replay buffer."""

from __future__ import annotations

import shutil

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Transform, TransformedEnv

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import (
    DemonstrationError,
    NonFiniteError,
    load_demonstrations,
    load_replay_buffer,
    restore_replay,
    save_demonstrations,
    save_replay_buffer,
)
from torchrl_lapal.trainers import OffPolicyLoop, make_collector


class _Poison(Transform):
    """Writes ``value`` into one sub-env's observation at one step (counted per env step)."""

    def __init__(self, env_index: int, at_step: int, value: float) -> None:
        super().__init__(in_keys=["observation"], out_keys=["observation"])
        self.env_index, self.at_step, self.value, self.steps = env_index, at_step, value, 0

    def _step(self, tensordict, next_tensordict):
        self.steps += 1
        if self.steps == self.at_step:
            obs = next_tensordict["observation"].clone()
            obs[self.env_index, 0] = self.value
            next_tensordict["observation"] = obs
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        return tensordict_reset


def _random_actor(env):
    class Uniform(torch.nn.Module):
        def forward(self, obs):
            return torch.rand(*obs.shape[:-1], env.action_spec.shape[-1]) * 2 - 1

    return TensorDictModule(Uniform(), in_keys=["observation"], out_keys=["action"])


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 1e30])
def test_a_bad_observation_from_one_sub_env_stops_the_loop_before_any_checkpoint(value):
    env = TransformedEnv(
        ArmReachEnv(3, batch_size=[4], seed=0), _Poison(2, at_step=21, value=value)
    )
    collector = make_collector(
        env,
        _random_actor(env),
        frames=0,
        total_frames=512,
        frames_per_batch=64,
        init_random_frames=0,
        resumed=False,
    )
    checkpoints = []
    loop = OffPolicyLoop(
        collector,
        lambda data: None,
        lambda frames: TensorDict({"loss": torch.tensor(0.0)}),
        lambda loop: checkpoints.append(loop.frames),
        frames=0,
        total_frames=512,
        utd=1.0,
        eval_every_frames=64,
        progress=False,
    )
    with pytest.raises(NonFiniteError) as err:
        loop.run()
    # 16 steps per batch of 4 envs: env step 21 is the 5th step of the second batch, and the
    # poisoned next-observation is also the observation of the step after it.
    message = str(err.value)
    assert (
        "after 64 env frames" in message and "'next.observation' at batch index (2, 4)" in message
    )
    assert checkpoints == [64]  # the first batch was fine; nothing after the bad one


def test_non_finite_losses_stop_the_loop():
    env = ArmReachEnv(3, batch_size=[4], seed=0)
    collector = make_collector(
        env,
        _random_actor(env),
        frames=0,
        total_frames=256,
        frames_per_batch=64,
        init_random_frames=0,
        resumed=False,
    )
    loop = OffPolicyLoop(
        collector,
        lambda data: None,
        lambda frames: TensorDict({"loss_qvalue": torch.tensor(float("nan"))}),
        lambda loop: pytest.fail("evaluated after a NaN loss"),
        frames=0,
        total_frames=256,
        utd=1.0,
        eval_every_frames=64,
        progress=False,
    )
    with pytest.raises(NonFiniteError, match=r"update at 64 env frames: 'loss_qvalue'"):
        loop.run()


def test_huge_values_in_demonstrations_are_refused(tmp_path, arm_demos):
    bad = arm_demos.clone()
    bad["next", "reward"][7, 0] = 1e30
    with pytest.raises(DemonstrationError, match=r"1e\+30"):  # never written
        save_demonstrations(bad, tmp_path / "refused")
    save_demonstrations(arm_demos, tmp_path / "demos")
    shutil.rmtree(tmp_path / "demos" / "data")  # the tensors replaced behind the metadata
    bad.memmap(tmp_path / "demos" / "data")
    with pytest.raises(
        DemonstrationError, match=r"'next.reward' at batch index \(7,\) holds 1e\+30"
    ):
        load_demonstrations(tmp_path / "demos")


def test_a_restored_replay_segment_with_nan_stops_the_resume(tmp_path):
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(32))
    rb.extend(TensorDict({"observation": torch.randn(8, 3)}, [8]))
    save_replay_buffer(rb, tmp_path / "replay", frames=8)
    rb.extend(TensorDict({"observation": torch.randn(8, 3)}, [8]))
    save_replay_buffer(rb, tmp_path / "replay", frames=16)  # the second write is a segment
    segment = sorted((tmp_path / "replay").glob("seg*"))[-1]
    from tensordict import TensorDict as TD

    rows = TD.load_memmap(segment).to_tensordict()
    rows["observation"][3, 1] = float("nan")
    rows.memmap(segment, num_threads=0, existsok=True)
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(32))
    with pytest.raises(NonFiniteError, match=r"'observation' at batch index \(3,\) holds nan"):
        restore_replay(fresh, tmp_path / "replay", frames=16)
    assert len(fresh) == 0  # nothing half-loaded is trained on
    with pytest.raises(NonFiniteError):
        load_replay_buffer(fresh, tmp_path / "replay", frames=16)


def test_malformed_demonstration_metadata_is_a_demonstration_error(tmp_path, arm_demos):
    save_demonstrations(arm_demos, tmp_path / "demos")
    meta_file = tmp_path / "demos" / "demonstrations.json"
    good = meta_file.read_text()
    for content, message in (
        (b"[1, 2]", "must be a JSON object, got a list"),
        (b"\xff\xfe{}", "not UTF-8"),
        (b"{", "not valid JSON"),
    ):
        meta_file.write_bytes(content)
        with pytest.raises(DemonstrationError, match=message):
            load_demonstrations(tmp_path / "demos")
    import json

    meta = json.loads(good)
    del meta["sha256"]["action"]  # a file without its checksums cannot be verified
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(DemonstrationError, match=r"no SHA-256 checksum for \['action'\]"):
        load_demonstrations(tmp_path / "demos")


def test_cached_demonstrations_must_fit_the_env_before_any_training(tmp_path, arm_demos):
    from torchrl_lapal.data import load_or_collect_demonstrations

    save_demonstrations(arm_demos, tmp_path / "demos")  # 10-joint arm demos
    with pytest.raises(DemonstrationError, match="'observation' has dimension 26, expected 14"):
        load_or_collect_demonstrations(tmp_path / "demos", ArmReachEnv(4), None, 1, max_steps=5)
    wild = arm_demos.clone()
    wild["action"][17, 2] = 3.5  # beyond the arm's joint-speed bound
    save_demonstrations(wild, tmp_path / "wild")
    env = ArmReachEnv(10)
    with pytest.raises(DemonstrationError, match=r"action 2 of transition 17 is 3\.5, outside"):
        load_or_collect_demonstrations(tmp_path / "wild", env, None, 1, max_steps=5)


def test_a_run_draws_the_same_numbers_whether_its_demos_were_cached(tmp_path):
    from torchrl_lapal.data import load_or_collect_demonstrations

    env = ArmReachEnv(3, batch_size=[4], seed=0)
    expert = TensorDictModule(
        ArmReachExpert(env.link_lengths, noise_std=0.05), ["observation"], ["action"]
    )
    draws = []
    for _ in range(2):  # first collected, then loaded from the cache
        torch.manual_seed(7)
        load_or_collect_demonstrations(tmp_path / "demos", env, expert, 4, max_steps=10)
        draws.append(torch.rand(3))
    assert torch.equal(draws[0], draws[1])


def test_an_unused_expert_path_is_refused():
    from torchrl_lapal.trainers.configs import EnvConfig

    with pytest.raises(ValueError, match=r"env\.expert_path='x' is not used on ArmReach"):
        EnvConfig(name="ArmReach", expert_path="x")
