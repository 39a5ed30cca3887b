"""robosuite Door (``Door-<arm>-v0``): specs, dims, horizon, seeding, the joint-velocity controller."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("robosuite")

from torchrl.envs.utils import check_env_specs

from torchrl_lapal.envs import DoorEnv, door_opened, make_base_env, make_success_fn
from torchrl_lapal.envs.door import DOOR_ARMS, door_controller_config
from torchrl_lapal.trainers import evaluate_episodes


@pytest.fixture(scope="module")
def panda():
    env = DoorEnv("Panda", horizon=50)
    yield env
    env.close()


def test_specs_through_make_base_env():
    env = make_base_env("Door-Panda-v0", seed=0, env_kwargs={"horizon": 20})
    check_env_specs(env)
    vec = make_base_env("Door-Sawyer-v0", num_envs=2, seed=0, env_kwargs={"horizon": 20})
    check_env_specs(vec)
    assert vec.batch_size == torch.Size([2])


@pytest.mark.parametrize("arm", sorted(DOOR_ARMS))
def test_dims_for_each_arm(arm):
    env = DoorEnv(arm, gripper=DOOR_ARMS[arm], horizon=10)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (46,) == env.observation_space.shape
    assert env.action_space.shape == (8,)
    np.testing.assert_array_equal(env.action_space.low, -1)
    np.testing.assert_array_equal(env.action_space.high, 1)
    env.close()


def test_iiwa_default_gripper_is_refused_clearly():
    with pytest.raises(ValueError, match="54-dim state, not 46"):
        DoorEnv("IIWA", gripper="default")


def test_horizon_is_a_truncation_not_a_termination():
    env = make_base_env("Door-Panda-v0", seed=0, env_kwargs={"horizon": 5})
    data = env.rollout(12, break_when_any_done=False)
    truncated = data["next", "truncated"].squeeze(-1)
    assert truncated.nonzero().squeeze(-1).tolist() == [4, 9]
    assert not data["next", "terminated"].any()
    assert torch.equal(data["next", "done"], data["next", "truncated"])


def test_seeded_resets_are_identical(panda):
    first, _ = panda.reset(seed=3)
    panda.step(np.full(8, 0.7))
    again, _ = panda.reset(seed=3)
    other, _ = panda.reset(seed=4)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first - other).max() > 1e-3
    actions = np.random.default_rng(0).uniform(-1, 1, (10, 8))

    def run(seed):
        panda.reset(seed=seed)
        return np.stack([panda.step(a)[0] for a in actions])

    np.testing.assert_array_equal(run(5), run(5))


def test_joint_velocity_controller_tracks_commands_and_compensates_gravity(panda):
    from robosuite.controllers.parts.generic.joint_vel import JointVelocityController

    arm = panda._env.robots[0].composite_controller.part_controllers["right"]
    assert isinstance(arm, JointVelocityController) and arm.gravity_compensation
    assert np.allclose(arm.torque_compensation, arm.sim.data.qfrc_bias[arm.qvel_index])
    panda.reset(seed=0)
    for _ in range(20):
        obs, *_ = panda.step(np.zeros(8))
    still = obs[28:35]  # joint velocities
    assert np.abs(still).max() < 0.05, still
    command = np.zeros(8)
    command[0] = 1.0  # +1 is the controller's output_max, 0.5 rad/s
    for _ in range(20):
        obs, *_ = panda.step(command)
    assert 0.3 < obs[28] < 0.6, obs[28:35]


def test_robosuite_controllers_are_left_unchanged():
    from robosuite.controllers.composite.composite_controller import (
        REGISTERED_COMPOSITE_CONTROLLERS_DICT,
        CompositeController,
    )

    door_controller_config("Panda")  # registers ours
    assert REGISTERED_COMPOSITE_CONTROLLERS_DICT["BASIC"] is CompositeController
    import robosuite

    config = door_controller_config("Panda")
    config["type"] = "BASIC"  # robosuite's own composite with its own JOINT_VELOCITY
    with pytest.raises(AttributeError):
        robosuite.make(
            "Door",
            robots="Panda",
            controller_configs=config,
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
        )


def test_success_is_the_open_door(panda):
    obs, _ = panda.reset(seed=0)
    _, _, _, _, info = panda.step(np.zeros(8))
    assert info["success"] is False and not door_opened(torch.as_tensor(obs))
    env = make_base_env("Door-Panda-v0", seed=0, env_kwargs={"horizon": 10})
    stats = evaluate_episodes(
        env,
        lambda td: td.set("action", torch.zeros(8)),
        num_episodes=2,
        max_steps=10,
        success_fn=make_success_fn("Door-Panda-v0"),
    )
    assert stats.success_rate == 0.0 and stats.returns.shape == (2,)


@pytest.mark.slow  # about 45 s of robosuite; the scripts run on ArmReach by default
def test_lapal_run_and_transfer_on_door(tmp_path):
    """The Door ids through examples/lapal_sac.py and examples/transfer.py (tiny budgets)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    from torchrl.data import Bounded

    from torchrl_lapal.data import save_policy
    from torchrl_lapal.modules.sac import make_sac_actor

    root = Path(__file__).resolve().parents[1]
    for arm in ("panda", "sawyer"):  # stand-in experts: untrained policies
        actor = make_sac_actor(46, Bounded(-1, 1, shape=(8,)), num_cells=(16,))
        save_policy(actor, tmp_path / arm / "expert", observation_dim=46, num_cells=(16,))
    env = {**os.environ, "MUJOCO_GL": "egl"}

    def run(script, *args):
        cmd = [sys.executable, str(root / "examples" / script), *args]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=root, env=env)
        assert proc.returncode == 0, proc.stderr[-3000:]

    run(
        "lapal_sac.py",
        "env=Door-Panda-v0",
        f"env.expert_path={tmp_path / 'panda' / 'expert'}",
        "+env.kwargs.horizon=20",
        "demos.num=4",
        "collector.total_frames=128",
        "collector.frames_per_batch=64",
        "collector.num_envs=2",
        "collector.init_random_frames=64",
        "sac.utd=0.25",
        "cvae.iterations=20",
        "eval.every_frames=128",
        "eval.episodes=2",
        "sac.batch_size=32",
        "sac.actor_cells=[16,16]",
        "sac.critic_cells=[16,16]",
        "run.progress=false",
        "compute.compile=false",
        "logger.backend=none",
        f"run.dir={tmp_path}",
        "run.name=src",
    )
    summary = json.loads((tmp_path / "src" / "summary.json").read_text())
    assert summary["final_success_rate"] == 0.0  # a random-ish policy never opens the door
    assert "success_rate" in (tmp_path / "src" / "eval.csv").read_text().splitlines()[0]
    run(
        "transfer.py",
        f"source_run={tmp_path / 'src'}",
        "env=Door-Sawyer-v0",
        "+env.kwargs.horizon=20",
        f"env.expert_path={tmp_path / 'sawyer' / 'expert'}",
        f"demos_path={tmp_path / 'sawyer_demos'}",
        "num_demos=2",
        "episodes=2",
        "env.max_episode_steps=20",
        "render=true",
        "progress=false",
    )
    out = tmp_path / "src" / "transfer" / "door-sawyer"
    rows = json.loads((out / "summary.json").read_text())["rows"]
    assert rows["transferred"]["success_rate"] == 0.0 and rows["random"]["episodes"] == 2
    assert (out / "frames.png").stat().st_size > 10_000
    assert (out / "episodes.gif").stat().st_size > 10_000
