"""Latent-policy transfer: the library function and ``examples/transfer.py`` on ArmReach."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torchrl.data import Bounded

from torchrl_lapal import ActionCVAE
from torchrl_lapal.data import collect_demonstrations
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.modules.sac import make_sac_actor
from torchrl_lapal.trainers import (
    TRANSFER_ROWS,
    evaluate_episodes,
    make_expert_policy,
    train_cvae,
    transfer_latent_policy,
)

ROOT = Path(__file__).resolve().parents[1]
TARGET = {"link_lengths": [0.5, 0.3, 0.2], "max_joint_speed": 2.0}


def _env(kwargs=None, batch=8, seed=7):
    return make_base_env("ArmReach-3", num_envs=batch, seed=seed, env_kwargs=kwargs or {})


@pytest.fixture(scope="module")
def setup():
    torch.manual_seed(0)
    source_demos = collect_demonstrations(
        _env(), make_expert_policy("ArmReach-3", _env(), noise_std=0.03), 8, max_steps=50
    )
    obs_dim = source_demos["observation"].shape[-1]
    source_cvae = ActionCVAE(obs_dim, 3, latent_dim=2, num_cells=(32, 32))
    train_cvae(source_cvae, source_demos, iterations=200, lr=3e-3, progress=False)
    target_expert = make_expert_policy("ArmReach-3", _env(TARGET), noise_std=0.0)
    target_demos = collect_demonstrations(_env(TARGET), target_expert, 16, max_steps=50)
    actor = make_sac_actor(obs_dim, Bounded(-1, 1, shape=(2,)), num_cells=(16,))
    result = transfer_latent_policy(
        actor,
        source_cvae.requires_grad_(False),
        target_demos,
        lambda: _env(TARGET),
        target_expert,
        episodes=8,
        max_steps=50,
        cvae_iterations=300,
        seed=0,
        progress=False,
    )
    return result, target_expert, target_demos, source_cvae, actor


def test_every_row_is_evaluated_from_the_same_initial_states(setup):
    result, target_expert, *_ = setup
    assert tuple(result.rows) == TRANSFER_ROWS
    again = evaluate_episodes(_env(TARGET), target_expert, num_episodes=8, max_steps=50)
    assert torch.allclose(result.rows["target_expert"].returns, again.returns)
    # The expert is far above random actions; normalisation maps them to 1 and 0.
    assert result.normalized("target_expert") == pytest.approx(1.0)
    assert result.normalized("random") == pytest.approx(0.0)
    assert result.rows["target_expert"].mean > result.rows["random"].mean + 5


def test_target_cvae_and_cloning_are_trained_on_the_target_demos(setup):
    result, _, target_demos, source_cvae, _ = setup
    cvae = result.target_cvae
    assert cvae.num_cells == source_cvae.num_cells and cvae.latent_dim == source_cvae.latent_dim
    with torch.no_grad():
        obs, act = target_demos["observation"], target_demos["action"]
        variance = float(act.var(0).mean())
        recon = cvae.decode(obs, cvae.encode(obs, act))
        bc = result.behaviour_cloning(target_demos.select("observation").clone())["action"]
    assert float((recon - act).pow(2).mean()) < 0.5 * variance
    assert result.bc_metrics["mse"] < variance
    assert float((bc - act).pow(2).mean()) == pytest.approx(result.bc_metrics["mse"], rel=1e-4)


def test_report_files_and_verdicts(setup, tmp_path):
    result, *_ = setup
    result.write(tmp_path, title="ArmReach-3 transfer")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["rows"]) == set(TRANSFER_ROWS)
    assert summary["verdict_measure"] == "normalized_return"  # ArmReach returns are negative
    assert summary["rows"]["random"]["success_rate"] is None
    verdicts = result.verdicts()
    assert len(verdicts) == 5
    expected = result.normalized("transferred") >= 0.85
    assert verdicts["transferred_at_least_0.85_of_expert"] is expected
    table = (tmp_path / "table.md").read_text()
    assert table.count("\n|") == len(TRANSFER_ROWS) + 2 and "(`transferred`)" in table
    assert (tmp_path / "transfer.png").stat().st_size > 1000


def test_a_target_cvae_started_from_the_source_keeps_its_weights_and_the_target_bounds(setup):
    """``target_init="source"``: fine-tuning starts from the source CVAE's weights."""
    _, target_expert, target_demos, source_cvae, actor = setup
    args = (actor, source_cvae, target_demos, lambda: _env(TARGET), target_expert)
    kw = {"episodes": 8, "max_steps": 50, "cvae_iterations": 1, "cvae_lr": 1e-12, "seed": 0}
    result = transfer_latent_policy(*args, target_init="source", progress=False, **kw)
    target = result.target_cvae.state_dict()
    for key, value in source_cvae.state_dict().items():
        if key not in ("action_loc", "action_scale"):  # one step at lr 1e-12: the source's
            torch.testing.assert_close(target[key], value, rtol=0, atol=1e-8)
    # the same decoder behind the same latent policy: transferred plays like source_direct
    torch.testing.assert_close(
        result.rows["transferred"].returns, result.rows["source_direct"].returns, rtol=0, atol=1e-4
    )
    scratch = transfer_latent_policy(*args, target_init="scratch", progress=False, **kw)
    assert not torch.equal(scratch.target_cvae.decoder[0].weight, source_cvae.decoder[0].weight)
    with pytest.raises(ValueError, match="target_init must be 'scratch' or 'source'"):
        transfer_latent_policy(*args, target_init="copy", **kw)


def test_mismatched_state_layout_is_refused(setup):
    _, target_expert, target_demos, _, actor = setup
    wrong = ActionCVAE(5, 3, latent_dim=2, num_cells=(8,))
    with pytest.raises(ValueError, match="share the state layout"):
        transfer_latent_policy(
            actor, wrong, target_demos, lambda: _env(TARGET), target_expert, cvae_iterations=1
        )


def _run(*args, timeout=300):
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_transfer_script_end_to_end(tmp_path):
    tiny = [
        "env=ArmReach-3",
        "demos.num=8",
        "collector.total_frames=256",
        "collector.frames_per_batch=64",
        "collector.num_envs=4",
        "collector.init_random_frames=128",
        "sac.utd=0.25",
        "cvae.iterations=50",
        "eval.every_frames=256",
        "eval.episodes=4",
        "sac.batch_size=32",
        "sac.actor_cells=[16,16]",
        "sac.critic_cells=[16,16]",
        "run.progress=false",
        "compute.compile=false",
        "logger.backend=none",
        f"run.dir={tmp_path}",
    ]
    # the source run keeps a moving average of its actor, so it has an online_policy.* too
    proc = _run(
        str(ROOT / "examples" / "lapal_sac.py"),
        *tiny,
        "run.name=src",
        "sac.actor_average_decay=0.9",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    # transfer the source run's best-evaluated policy (best_policy.*, best_cvae.*)
    best = json.loads((tmp_path / "src" / "best_policy.json").read_text())

    def transfer(source_policy, *extra):
        """transfer.py of the source run's ``source_policy`` onto the target, tiny budgets."""
        return _run(
            str(ROOT / "examples" / "transfer.py"),
            f"source_run={tmp_path / 'src'}",
            f"source_policy={source_policy}",
            "env=ArmReach-3",
            *(f"+env.kwargs.{k}={json.dumps(v).replace(' ', '')}" for k, v in TARGET.items()),
            f"demos_path={tmp_path / 'target_demos'}",
            "num_demos=8",
            "episodes=4",
            "env.max_episode_steps=50",
            "progress=false",
            *extra,
        )

    proc = transfer("best")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "src" / "transfer" / "armreach-3"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cvae_iterations"] == 50  # the source run's budget by default
    assert summary["source_policy"] == "best"
    assert summary["source_files"] == ["best_policy", "best_cvae"]
    assert summary["source_policy_at_frames"] == best["frames"]
    assert summary["target_env_kwargs"] == TARGET
    for name in ("table.md", "transfer.png", "target_cvae.pt", "target_cvae.json"):
        assert (out / name).is_file(), name
    assert (tmp_path / "target_demos" / "demonstrations.json").is_file()
    # the online actor (online_policy.*, online_cvae.*: the final latent space), same target demos
    online = json.loads((tmp_path / "src" / "online_policy.json").read_text())
    proc = transfer("online", f"out_dir={tmp_path / 'online'}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "online" / "summary.json").read_text())
    assert summary["source_policy"] == "online"
    assert summary["source_files"] == ["online_policy", "online_cvae"]  # not the averaged policy.*
    assert summary["source_policy_at_frames"] == online["frames"]

    proc = _run(str(ROOT / "examples" / "lapal_sac.py"), *tiny, "algo=gail", "run.name=gail")
    assert proc.returncode == 0, proc.stderr[-3000:]
    proc = _run(str(ROOT / "examples" / "transfer.py"), f"source_run={tmp_path / 'gail'}")
    assert proc.returncode != 0 and "GAIL runs have no latent space" in proc.stderr
    plain = tmp_path / "no_average"  # a LAPAL run without the average: no online actor
    plain.mkdir()
    for name in ("policy.json", "cvae.json", "config.json"):
        (plain / name).write_text((tmp_path / "src" / name).read_text())
    proc = _run(
        str(ROOT / "examples" / "transfer.py"), f"source_run={plain}", "source_policy=online"
    )
    assert proc.returncode != 0 and "needs a run with sac.actor_average_decay" in proc.stderr
