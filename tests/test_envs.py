"""``make_base_env``: gymnasium vector envs without their info dicts, final observations intact."""

from __future__ import annotations

import pytest
import torch

from torchrl_lapal.envs import make_base_env


def _actions(steps: int) -> torch.Tensor:
    return torch.linspace(-0.9, 0.9, steps * 12).reshape(steps, 2, 6)


def _rollout(env, steps: int):
    i = iter(_actions(steps))
    return env.rollout(steps, lambda td: td.set("action", next(i)), break_when_any_done=False)


def test_vector_env_drops_info_but_keeps_the_final_observation():
    pytest.importorskip("mujoco")
    kwargs = {"max_episode_steps": 3}  # episodes end by truncation every 3 steps
    lean = _rollout(make_base_env("HalfCheetah-v5", num_envs=2, seed=5, env_kwargs=kwargs), 5)
    full = _rollout(
        make_base_env("HalfCheetah-v5", num_envs=2, seed=5, env_kwargs=kwargs, keep_info=True), 5
    )
    assert "x_position" in full["next"].keys() and "x_position" not in lean["next"].keys()  # noqa: SIM118
    assert lean["next", "truncated"][:, 2].all() and not lean["next", "truncated"][:, 1].any()
    for key in ("observation", ("next", "observation"), ("next", "reward")):
        torch.testing.assert_close(lean[key], full[key])  # same data with or without the info
    # at the truncation, "next" holds the episode's last observation, not the reset one:
    # replay sub-env 0's first episode in a plain gymnasium env started from its state
    import gymnasium as gym
    import numpy as np

    raw = gym.make("HalfCheetah-v5").unwrapped
    raw.reset(seed=0)
    first = lean["observation"][0, 0].double().numpy()  # qpos[1:] (8) then qvel (9)
    raw.set_state(np.concatenate([[0.0], first[:8]]), first[8:])
    for t in range(3):
        final, *_ = raw.step(_actions(5)[t, 0].numpy())
    np.testing.assert_allclose(lean["next", "observation"][0, 2].numpy(), final, atol=1e-4)
    assert not torch.allclose(lean["next", "observation"][:, 2], lean["observation"][:, 3])
    torch.testing.assert_close(lean["next", "observation"][:, 1], lean["observation"][:, 2])


@pytest.mark.parametrize("name", ["ArmReach-10", "HalfCheetah-v5"])
def test_a_seeded_evaluation_replays_the_same_episodes(name):
    """``evaluate_episodes(seed=...)``: same seed, same episodes; unseeded, the next draws."""
    if name.startswith("HalfCheetah"):
        pytest.importorskip("mujoco")
    from torchrl.envs import StepCounter, TransformedEnv

    from torchrl_lapal.trainers import evaluate_episodes

    env = TransformedEnv(
        make_base_env(name, num_envs=4 if "Arm" in name else 1, seed=5), StepCounter()
    )

    def zero(td):
        return td.set("action", env.action_spec.zero())

    kw = {"num_episodes": 4, "max_steps": 30}
    first = evaluate_episodes(env, zero, seed=7, **kw).returns
    assert len(set(first.tolist())) == 4  # four different episodes
    again = evaluate_episodes(env, zero, seed=7, **kw).returns
    torch.testing.assert_close(again, first, rtol=0, atol=0)
    drawn = evaluate_episodes(env, zero, **kw).returns
    assert not torch.equal(drawn, first)
