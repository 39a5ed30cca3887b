"""``examples/lapal_sac.py`` with tiny budgets: it runs, writes what it promises, resumes, refuses bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torchrl_lapal.data import load_demonstrations

ROOT = Path(__file__).resolve().parents[1]
SLOW = pytest.mark.slow  # long or covered elsewhere by default: python -m pytest -m slow
TINY = [
    "env=ArmReach-4",
    "demos.num=8",
    "collector.total_frames=512",
    "collector.frames_per_batch=64",
    "collector.num_envs=4",
    "collector.init_random_frames=128",
    "sac.utd=0.25",
    "cvae.iterations=50",
    "eval.every_frames=256",
    "eval.episodes=4",
    "sac.batch_size=32",
    "sac.actor_cells=[32,32]",
    "sac.critic_cells=[32,32]",
    "run.progress=false",
    "compute.compile=false",  # one test below runs the compiled step; compiling costs ~10 s per run
]


def _script(*args, timeout=300, env=None):
    """Runs ``examples/lapal_sac.py`` with Hydra overrides (``group.key=value``)."""
    cmd = [sys.executable, str(ROOT / "examples" / "lapal_sac.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def _run(tmp_path, *args, env=None):
    """The tiny ArmReach budget in ``<tmp_path>/run`` (later arguments override)."""
    return _script(*TINY, f"run.dir={tmp_path}", "run.name=run", *args, env=env)


@pytest.mark.parametrize(
    ("algo", "sac_loss", "compile"),
    [("lapal", "fast", "true"), ("gail", "fast", "false"), ("lapal", "torchrl", "false")],
)
def test_example_runs_and_writes_its_outputs(tmp_path, algo, sac_loss, compile):
    proc = _run(tmp_path, f"algo={algo}", f"sac.loss={sac_loss}", f"compute.compile={compile}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = tmp_path / "run"
    summary = json.loads((run / "summary.json").read_text())
    for key in (
        "algo",
        "env",
        "env_frames",
        "wall_s",
        "expert_return",
        "final_return",
        "normalized_return",
    ):
        assert key in summary
    assert summary["algo"] == algo and summary["env_frames"] >= 512
    assert summary["sac_loss"] == sac_loss and summary["compiled"] == (compile == "true")
    assert summary["expert_return"] > summary["random_return"]
    lines = (run / "eval.csv").read_text().strip().splitlines()
    assert lines[0].startswith("env_frames,return_mean") and len(lines) >= 3
    assert (run / "learning_curve.png").stat().st_size > 1000
    assert (run / "checkpoint.pt").is_file()
    assert any((run / "logs").rglob("*.csv"))
    assert load_demonstrations(run / "demos").batch_size[0] == 8 * 50  # cached demos, valid
    # the best-evaluated policy is kept beside the final one, at the first best evaluation
    with open(run / "eval.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    best = max(rows, key=lambda r: float(r["return_mean"]))  # max() keeps the first of ties
    meta = json.loads((run / "best_policy.json").read_text())
    assert meta["frames"] == int(best["env_frames"])
    assert meta["return_mean"] == pytest.approx(float(best["return_mean"]), abs=1e-4)
    assert "own reward" in meta["selected_by"]
    assert (run / "best_cvae.json").is_file() == (algo == "lapal")
    assert json.loads((run / "policy.json").read_text())["frames"] == summary["env_frames"]


def test_example_rejects_unknown_options(tmp_path):
    proc = _run(tmp_path, "cvae.latnet_dim=3")
    assert proc.returncode != 0 and "Key 'latnet_dim' not in 'CVAEConfig'" in proc.stderr
    proc = _run(tmp_path, "sac.batch_size=many")  # a wrong type, refused before anything runs
    assert proc.returncode != 0 and "could not be converted to Integer" in proc.stderr
    assert not (tmp_path / "run").exists()


def test_example_help_lists_options():
    proc = _script("--help", timeout=120)
    assert proc.returncode == 0 and "cvae.latent_dim=4" in proc.stdout


def test_example_runs_on_a_mujoco_env_given_an_expert_file(tmp_path, cheetah_expert):
    # An untrained "expert" is enough to check the wiring end to end.
    proc = _script(
        "env=HalfCheetah-v5",
        f"env.expert_path={cheetah_expert}",
        "demos.num=2",
        "env.max_episode_steps=40",
        "collector.total_frames=256",
        "collector.num_envs=2",
        "collector.frames_per_batch=32",
        "collector.init_random_frames=64",
        "sac.utd=0.25",
        "cvae.iterations=20",
        "eval.every_frames=128",
        "eval.episodes=2",
        "sac.batch_size=32",
        "sac.actor_cells=[32,32]",
        "sac.critic_cells=[32,32]",
        "run.progress=false",
        f"run.dir={tmp_path}",
        "run.name=cheetah",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "cheetah" / "summary.json").read_text())
    assert summary["env"] == "HalfCheetah-v5" and summary["env_frames"] >= 256


# The task-agnostic resume runs with -m slow: tests/test_faults.py resumes a killed
# task-agnostic run by default. The task-aware one is the default task-aware script run.
@pytest.mark.parametrize("mode", [pytest.param("task_agnostic", marks=SLOW), "task_aware"])
def test_example_resumes_from_its_checkpoint(tmp_path, mode):
    first = _run(tmp_path, f"mode={mode}")
    assert first.returncode == 0, first.stderr[-3000:]
    first_summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert first_summary["mode"] == mode
    assert first_summary["algo"] == ("lapal_task_aware" if mode == "task_aware" else "lapal")
    rows_before = (tmp_path / "run" / "eval.csv").read_text().strip().splitlines()
    saved = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    second = _run(tmp_path, f"mode={mode}", "run.resume=true", "collector.total_frames=768")
    assert second.returncode == 0, second.stderr[-3000:]
    assert "resumed at 512 env frames" in second.stdout
    assert "replay buffer restored: 512 transitions" in second.stdout
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["resumed"] and summary["env_frames"] >= 768
    assert summary["total_wall_s"] > summary["wall_s"]  # the first session's time counts
    resumed = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    moved = any(
        not torch.equal(saved["cvae"][k], resumed["cvae"][k]) for k in saved["cvae"] if "coder" in k
    )
    assert moved == (mode == "task_aware")  # task-aware: the restored CVAE kept training
    if mode == "task_aware":  # both optimisers carry their extra parameter group
        names = [g["name"] for g in resumed["sac_optimizer"]["param_groups"]]
        assert names == ["actor", "critic", "alpha", "decoder"]
        disc_groups = resumed["discriminator_updater"]["optimizer"]["param_groups"]
        assert [g["name"] for g in disc_groups] == ["discriminator", "encoder"]
    # Counters continue from the checkpoint instead of restarting.
    assert summary["sac_updates"] > first_summary["sac_updates"]
    assert summary["discriminator_updates"] > first_summary["discriminator_updates"]
    assert (tmp_path / "run" / "config.resume-512.json").is_file()
    rows_after = (tmp_path / "run" / "eval.csv").read_text().strip().splitlines()
    assert rows_after[: len(rows_before)] == rows_before and len(rows_after) > len(rows_before)


def test_max_wall_s_stops_with_an_evaluation_and_a_summary(tmp_path):
    proc = _run(tmp_path, "collector.total_frames=100000", "collector.max_wall_s=2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by_max_wall_s"] and summary["env_frames"] < 100000
    with open(tmp_path / "run" / "eval.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    assert int(last["env_frames"]) == summary["env_frames"] and float(last["wall_s"]) >= 2


@pytest.mark.parametrize(
    ("args", "message"),
    # One case runs by default; the other two are refused in-process as well
    # (tests/test_configs.py, tests/test_builder.py) and run here with -m slow.
    [
        pytest.param(["mode=task_aware", "sac.loss=torchrl"], "needs sac.loss=fast", marks=SLOW),
        (["algo=gail", "mode=task_aware"], "mode applies to algo=lapal"),
        pytest.param(["mode=aware"], "mode must be one of", marks=SLOW),
    ],
)
def test_example_rejects_inconsistent_modes(tmp_path, args, message):
    proc = _run(tmp_path, *args)
    assert proc.returncode != 0 and message in proc.stderr


def test_resume_without_a_checkpoint_is_a_clear_error(tmp_path):
    proc = _run(tmp_path, "run.resume=true", "run.name=never_ran")
    assert proc.returncode != 0 and "checkpoint.pt" in proc.stderr


def test_example_logs_to_wandb_offline(tmp_path):
    pytest.importorskip("wandb")
    import os

    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_SILENT": "true"}
    proc = _run(
        tmp_path, "run.name=wb", "logger.backend=wandb", "logger.wandb_mode=offline", env=env
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert list((tmp_path / "wb" / "wandb").glob("offline-run-*"))


def test_training_scalars_are_logged_as_means_every_n_frames(tmp_path):
    proc = _run(tmp_path, "logger.every_frames=128")
    assert proc.returncode == 0, proc.stderr[-3000:]
    scalars = tmp_path / "run" / "logs" / "scalars"

    def steps(name):
        rows = (scalars / f"{name}.csv").read_text().split()
        return [int(row.split(",")[0]) for row in rows]

    # Updates start at 128 frames (the random ones); batches of 64 frames up to 512. Every
    # 128 frames a mean over the updates since the last; nothing more at the evaluations.
    assert steps("sac/loss_qvalue") == [128, 256, 384, 512]
    assert steps("discriminator/loss_discriminator") == [128, 256, 384, 512]
    assert steps("eval/normalized_return") == [256, 512]


@pytest.mark.slow
def test_lapal_learns_arm_reach(tmp_path):
    """Behaviour, not wiring: 12k env frames of the default LAPAL set-up on ArmReach-10.

    The default job's seeds reached 0.72-0.81 normalized return after 10k frames
    (benchmarks/default_job); the bound leaves room for seed noise while a broken pipeline
    (about 0.1-0.4: untrained or random policy) fails.
    """
    proc = _script(
        "collector.total_frames=12000",
        "eval.every_frames=4000",
        "run.progress=false",
        f"run.dir={tmp_path}",
        "run.name=learn",
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "learn" / "summary.json").read_text())
    assert summary["best_normalized_return"] > 0.6, summary


def test_example_reuses_cached_demos_and_rejects_corrupt_ones(tmp_path):
    first = _run(tmp_path, "algo=gail", "collector.total_frames=256", "run.name=a")
    assert first.returncode == 0, first.stderr[-3000:]
    demos = tmp_path / "a" / "demos"
    second = _run(
        tmp_path, "algo=gail", "collector.total_frames=256", "run.name=b", f"demos.path={demos}"
    )
    assert second.returncode == 0, second.stderr[-3000:]
    assert not (tmp_path / "b" / "demos").exists()
    target = next(demos.rglob("observation.memmap"))
    target.write_bytes(target.read_bytes()[:64])
    third = _run(
        tmp_path, "algo=gail", "collector.total_frames=256", "run.name=c", f"demos.path={demos}"
    )
    assert third.returncode != 0 and "DemonstrationError" in third.stderr


def test_a_run_folder_is_never_reused_silently(tmp_path):
    first = _run(tmp_path, "discriminator.reward_form=gail")
    assert first.returncode == 0, first.stderr[-3000:]
    again = _run(tmp_path)  # same run.name, no resume: refused, nothing touched
    assert again.returncode != 0 and "already holds a run" in again.stderr
    assert "run.resume=true" in again.stderr and "run.overwrite=true" in again.stderr
    # Resume continues with the run's saved options: those not given now come from it...
    resumed = _run(tmp_path, "run.resume=true", "collector.total_frames=640")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    config = json.loads((tmp_path / "run" / "config.resume-512.json").read_text())
    assert config["discriminator"]["reward_form"] == "gail"
    assert config["collector"]["total_frames"] == 640  # a budget may change
    # ...and a changed option that the saved state depends on is refused by name.
    changed = _run(tmp_path, "run.resume=true", "cvae.latent_dim=3")
    assert changed.returncode != 0
    assert "cvae.latent_dim (the run has 4, now 3)" in changed.stderr
    fresh = _run(tmp_path, "run.overwrite=true")  # explicit: delete and start over
    assert fresh.returncode == 0, fresh.stderr[-3000:]
    assert not (tmp_path / "run" / "config.resume-512.json").exists()


def test_two_processes_cannot_write_one_run(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "run").mkdir()
        (tmp_path / "run" / ".lock").write_text(str(holder.pid))
        proc = _run(tmp_path)
        assert proc.returncode != 0
        assert f"is being written by process {holder.pid}" in proc.stderr
    finally:
        holder.kill()
        holder.wait()
    # A lock whose writer is gone is taken over (tests/test_faults.py: a SIGKILLed run resumes).
    from torchrl_lapal.data import RunLock

    lock = RunLock(tmp_path / "run").acquire()
    assert (tmp_path / "run" / ".lock").read_text() != str(holder.pid)
    lock.release()


def test_actor_average_is_evaluated_saved_and_resumed(tmp_path):
    """With sac.actor_average_decay the averaged actor is what eval.csv, the saved policy and
    the checkpoint hold; the online actor is evaluated on the same schedule beside it."""
    first = _run(tmp_path, "sac.actor_average_decay=0.9", "sac.utd=1")
    assert first.returncode == 0, first.stderr[-3000:]
    run = tmp_path / "run"
    frames = [r.split(",")[0] for r in (run / "eval.csv").read_text().splitlines()]
    online = [r.split(",")[0] for r in (run / "eval_online.csv").read_text().splitlines()]
    assert online == frames and len(frames) >= 3  # header and one row per evaluation
    summary = json.loads((run / "summary.json").read_text())
    assert summary["actor_average_decay"] == 0.9 and "online_normalized_return" in summary
    ckpt = torch.load(run / "checkpoint.pt", weights_only=True)
    average = ckpt["actor_average"]
    assert average["num_updates"] == summary["sac_updates"] and average["decay"] == 0.9
    saved = torch.load(run / "policy.pt", weights_only=True)
    assert json.loads((run / "policy.json").read_text())["actor_average_decay"] == 0.9
    for key, value in saved.items():  # the saved policy is the average, not the online actor
        assert torch.equal(value, average["module"][key]), key
    # An average of moving weights lags the online actor's (the checkpoint's loss holds those).
    lags = [not torch.equal(v, ckpt["sac"][f"actor_network_params.{k}"]) for k, v in saved.items()]
    assert len(lags) == len(saved) > 0 and any(lags)
    online_saved = torch.load(run / "online_policy.pt", weights_only=True)  # the online actor
    for key, value in online_saved.items():
        assert torch.equal(value, ckpt["sac"][f"actor_network_params.{key}"]), key
    assert "actor_average_decay" not in json.loads((run / "online_policy.json").read_text())
    second = _run(
        tmp_path,
        "sac.actor_average_decay=0.9",
        "sac.utd=1",
        "run.resume=true",
        "collector.total_frames=768",
    )
    assert second.returncode == 0, second.stderr[-3000:]
    resumed = torch.load(run / "checkpoint.pt", weights_only=True)["actor_average"]
    assert resumed["num_updates"] > average["num_updates"]  # restored, not restarted
    assert len((run / "eval_online.csv").read_text().splitlines()) > len(online)
