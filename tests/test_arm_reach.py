from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.envs.arm_reach import arm_kinematics
from torchrl_lapal.trainers import evaluate_policy, random_policy


@pytest.mark.parametrize("n", [2, 10, 30])
def test_specs_and_expert_beats_random(n):
    env = ArmReachEnv(n, batch_size=[16], seed=0)
    check_env_specs(env)
    expert = TensorDictModule(ArmReachExpert(env.link_lengths), ["observation"], ["action"])
    expert_ret, _ = evaluate_policy(env, expert, num_episodes=16, max_steps=50)
    random_ret, _ = evaluate_policy(env, random_policy(env), num_episodes=16, max_steps=50)
    assert expert_ret > random_ret + 15
    data = env.rollout(50, expert)
    assert data["next", "reward"][:, -1].mean() > -0.03  # ends within 3% of the reach


def test_jacobian_matches_finite_differences():
    lengths = torch.rand(5, dtype=torch.float64) + 0.1
    q = torch.randn(5, dtype=torch.float64)
    _, jac = arm_kinematics(q, lengths)
    num = torch.autograd.functional.jacobian(lambda x: arm_kinematics(x, lengths)[0], q)
    torch.testing.assert_close(jac, num)


def test_expert_actions_lie_in_a_two_dimensional_state_dependent_subspace():
    env = ArmReachEnv(10, batch_size=[32], seed=1)
    expert = ArmReachExpert(env.link_lengths)
    obs = env.reset()["observation"]
    action = expert(obs)
    n = 10
    q = torch.atan2(obs[:, n : 2 * n], obs[:, :n])
    _, jac = arm_kinematics(q, env.link_lengths)
    # Project onto the row space of J: the residual is zero for every state.
    proj = jac.transpose(-1, -2) @ torch.linalg.solve(
        jac @ jac.transpose(-1, -2), jac @ action.unsqueeze(-1)
    )
    torch.testing.assert_close(proj.squeeze(-1), action, atol=1e-4, rtol=1e-4)
    assert action.abs().max() <= 1.0


def test_partial_reset_only_resets_masked_envs():
    env = ArmReachEnv(3, batch_size=[4], seed=0)
    td = env.reset()
    td = env.rand_step(td)
    before = td["next", "observation"].clone()
    mask = torch.tensor([True, False, False, True]).unsqueeze(-1)
    out = env.reset(step_mdp(td).set("_reset", mask))
    assert torch.equal(out["observation"][1:3], before[1:3])
    assert not torch.equal(out["observation"][0], before[0])


def test_truncates_at_horizon():
    env = ArmReachEnv(3, batch_size=[2], horizon=7, seed=0)
    data = env.rollout(20, break_when_any_done=True)
    assert data.shape[-1] == 7
    assert data["next", "truncated"][:, -1].all() and not data["next", "terminated"].any()


@pytest.mark.parametrize(
    "kwargs", [{"num_joints": 0}, {"num_joints": 3, "link_lengths": [1.0, 2.0]}]
)
def test_bad_arguments(kwargs):
    with pytest.raises(ValueError):
        ArmReachEnv(**kwargs)
