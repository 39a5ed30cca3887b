"""Smoke tests of the example script with tiny budgets: it runs and writes what it promises."""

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
TINY = [
    "env=ArmReach-4",
    "num_demos=8",
    "total_frames=512",
    "frames_per_batch=64",
    "num_envs=4",
    "init_random_frames=128",
    "utd=0.25",
    "cvae_iterations=50",
    "eval_every_frames=256",
    "eval_episodes=4",
    "batch_size=32",
    "actor_cells=32,32",
    "critic_cells=32,32",
    "progress=false",
    "compile=false",  # one test below runs the compiled step; compiling costs ~10 s per run
]


def _script(*args, timeout=300, env=None):
    """Runs ``examples/lapal_sac.py`` with ``key=value`` arguments."""
    cmd = [sys.executable, str(ROOT / "examples" / "lapal_sac.py"), *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=env)


def _run(tmp_path, *args, env=None):
    """The tiny ArmReach budget in ``<tmp_path>/run`` (later arguments override)."""
    return _script(*TINY, f"run_dir={tmp_path}", "exp_name=run", *args, env=env)


@pytest.mark.parametrize(
    ("algo", "sac_loss", "compile"),
    [("lapal", "fast", "true"), ("gail", "fast", "false"), ("lapal", "torchrl", "false")],
)
def test_example_runs_and_writes_its_outputs(tmp_path, algo, sac_loss, compile):
    proc = _run(tmp_path, f"algo={algo}", f"sac_loss={sac_loss}", f"compile={compile}")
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


def test_example_rejects_unknown_options(tmp_path):
    proc = _run(tmp_path, "latnet_dim=3")
    assert proc.returncode != 0 and "unknown option 'latnet_dim'" in proc.stderr


def test_example_help_lists_options():
    proc = _script("--help", timeout=120)
    assert proc.returncode == 0 and "latent_dim=4" in proc.stdout


def test_example_runs_on_a_mujoco_env_given_an_expert_file(tmp_path):
    pytest.importorskip("mujoco")
    from torchrl.data import Bounded

    from torchrl_lapal.data import save_policy
    from torchrl_lapal.modules.sac import make_sac_actor

    # An untrained "expert" is enough to check the wiring end to end.
    actor = make_sac_actor(17, Bounded(-1, 1, shape=(6,)), num_cells=(32, 32))
    save_policy(
        actor,
        tmp_path / "expert",
        observation_dim=17,
        num_cells=(32, 32),
        metadata={"env": "HalfCheetah-v5"},
    )
    proc = _script(
        "env=HalfCheetah-v5",
        f"expert_path={tmp_path / 'expert'}",
        "num_demos=2",
        "max_episode_steps=40",
        "total_frames=256",
        "num_envs=2",
        "frames_per_batch=32",
        "init_random_frames=64",
        "utd=0.25",
        "cvae_iterations=20",
        "eval_every_frames=128",
        "eval_episodes=2",
        "batch_size=32",
        "actor_cells=32,32",
        "critic_cells=32,32",
        "progress=false",
        f"run_dir={tmp_path}",
        "exp_name=cheetah",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "cheetah" / "summary.json").read_text())
    assert summary["env"] == "HalfCheetah-v5" and summary["env_frames"] >= 256


@pytest.mark.parametrize("mode", ["task_agnostic", "task_aware"])
def test_example_resumes_from_its_checkpoint(tmp_path, mode):
    first = _run(tmp_path, f"mode={mode}")
    assert first.returncode == 0, first.stderr[-3000:]
    first_summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert first_summary["mode"] == mode
    assert first_summary["algo"] == ("lapal_task_aware" if mode == "task_aware" else "lapal")
    rows_before = (tmp_path / "run" / "eval.csv").read_text().strip().splitlines()
    saved = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=True)
    second = _run(tmp_path, f"mode={mode}", "resume=true", "total_frames=768")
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
    proc = _run(tmp_path, "total_frames=100000", "max_wall_s=2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["stopped_by_max_wall_s"] and summary["env_frames"] < 100000
    with open(tmp_path / "run" / "eval.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    assert int(last["env_frames"]) == summary["env_frames"] and float(last["wall_s"]) >= 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["mode=task_aware", "sac_loss=torchrl"], "needs sac_loss=fast"),
        (["algo=gail", "mode=task_aware"], "mode applies to algo=lapal"),
        (["mode=aware"], "mode must be one of"),
    ],
)
def test_example_rejects_inconsistent_modes(tmp_path, args, message):
    proc = _run(tmp_path, *args)
    assert proc.returncode != 0 and message in proc.stderr


def test_resume_without_a_checkpoint_is_a_clear_error(tmp_path):
    proc = _run(tmp_path, "resume=true", "exp_name=never_ran")
    assert proc.returncode != 0 and "checkpoint.pt" in proc.stderr


def test_example_logs_to_wandb_offline(tmp_path):
    pytest.importorskip("wandb")
    import os

    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_SILENT": "true"}
    proc = _run(tmp_path, "exp_name=wb", "logger=wandb", "wandb_mode=offline", env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert list((tmp_path / "wb" / "wandb").glob("offline-run-*"))


@pytest.mark.slow
def test_lapal_learns_arm_reach(tmp_path):
    """Behaviour, not wiring: 8k env frames of the default LAPAL set-up on ArmReach-10.

    Pilot runs reached 0.75-0.78 normalized return after 5k frames; the bound leaves room
    for seed noise while a broken pipeline (about 0.1-0.4: untrained or random policy) fails.
    """
    proc = _script(
        "total_frames=8000",
        "eval_every_frames=4000",
        "progress=false",
        f"run_dir={tmp_path}",
        "exp_name=learn",
        timeout=1200,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((tmp_path / "learn" / "summary.json").read_text())
    assert summary["best_normalized_return"] > 0.6, summary


def test_example_reuses_cached_demos_and_rejects_corrupt_ones(tmp_path):
    first = _run(tmp_path, "algo=gail", "total_frames=256", "exp_name=a")
    assert first.returncode == 0, first.stderr[-3000:]
    demos = tmp_path / "a" / "demos"
    second = _run(tmp_path, "algo=gail", "total_frames=256", "exp_name=b", f"demos_path={demos}")
    assert second.returncode == 0, second.stderr[-3000:]
    assert not (tmp_path / "b" / "demos").exists()
    target = next(demos.rglob("observation.memmap"))
    target.write_bytes(target.read_bytes()[:64])
    third = _run(tmp_path, "algo=gail", "total_frames=256", "exp_name=c", f"demos_path={demos}")
    assert third.returncode != 0 and "DemonstrationError" in third.stderr


def _benchmark(script: str, *args) -> subprocess.CompletedProcess:
    """Runs ``benchmarks/<script>`` with ``args`` and checks that it succeeded."""
    cmd = [sys.executable, str(ROOT / "benchmarks" / script), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_throughput_benchmark_writes_its_tables(tmp_path):
    """``benchmarks/throughput.py --quick``: every section runs and writes its CSV and table."""
    _benchmark(
        "throughput.py", "--quick", "--no-compile", "--envs", "HalfCheetah-v5", "--out", tmp_path
    )
    import csv

    updates = list(csv.DictReader((tmp_path / "updates.csv").open()))
    names = {r["config"] for r in updates}
    assert {"torchrl_sac", "fast_sac", "lapal", "gail", "lapal_eager"} <= names
    if torch.ops.mkldnn._is_mkldnn_bf16_supported():  # timed again with bf16 products
        assert {"fast_sac@bf16", "lapal@bf16", "gail@bf16"} <= names
        assert {r["matmul_precision"] for r in updates} == {"ieee", "bf16"}
    assert all(float(r["updates_per_s_median"]) > 0 for r in updates)
    loop = list(csv.DictReader((tmp_path / "loop.csv").open()))
    assert {"torchrl_sac", "lapal", "gail"} <= {r["config"] for r in loop}
    assert all(float(r["env_frames_per_s"]) > 0 for r in loop)
    collection = list(csv.DictReader((tmp_path / "collection.csv").open()))
    assert len(collection) == 6 and all(float(r["env_frames_per_s"]) > 0 for r in collection)
    assert any(r["method"].startswith("make_base_env") for r in collection)
    table = (tmp_path / "table.md").read_text()
    assert "updates/s" in table and "HalfCheetah-v5" in table


def _expert_script(tmp_path, *args):
    cmd = [
        sys.executable,
        str(ROOT / "examples" / "train_expert.py"),
        "env=HalfCheetah-v5",
        "init_random_frames=200",
        "frames_per_batch=200",
        "eval_every_frames=400",
        "eval_episodes=1",
        "final_episodes=2",
        "max_episode_steps=50",
        "cells=16,16",
        "batch_size=32",
        "compile=false",
        "progress=false",
        f"out_dir={tmp_path / 'expert'}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)


def test_train_expert_writes_a_loadable_expert_and_resumes(tmp_path):
    proc = _expert_script(tmp_path, "total_frames=400")
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = tmp_path / "expert"
    meta = json.loads((out / "expert.json").read_text())
    for key in ("env", "env_kwargs", "training_frames", "wall_s", "seed", "return_mean", "command"):
        assert key in meta
    assert meta["training_frames"] == 400 and meta["episodes"] == 2
    from torchrl_lapal.data import load_policy

    assert load_policy(out / "expert") is not None
    again = _expert_script(tmp_path, "total_frames=400")  # refuses to overwrite a run
    assert again.returncode != 0 and "resume=true" in again.stderr
    resumed = _expert_script(tmp_path, "total_frames=800", "resume=true")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "resumed at 400 env frames" in resumed.stdout
    # The first run's 400 transitions came back with the checkpoint (nothing re-collected).
    assert "replay buffer restored: 400 transitions" in resumed.stdout
    assert json.loads((out / "replay" / "meta.json").read_text())["length"] == 800
    rows = (out / "eval.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [400, 800]
    assert json.loads((out / "expert.json").read_text())["training_frames"] == 800
    assert (out / "learning_curve.png").stat().st_size > 1000
    # Demonstrations from that expert: one command, reproducible from the seed, validated on load.
    demo_args = [
        sys.executable,
        str(ROOT / "examples" / "make_demos.py"),
        "env=HalfCheetah-v5",
        f"expert_path={out / 'expert'}",
        "num_demos=3",
        "num_envs=2",
        "max_steps=30",
    ]
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        made = subprocess.run(
            [*demo_args, f"seed={seed}", f"out_dir={tmp_path / name}"],
            capture_output=True,
            text=True,
            timeout=300,
            cwd=ROOT,
        )
        assert made.returncode == 0, made.stderr[-3000:]
    a, b, c = (load_demonstrations(tmp_path / n) for n in "abc")
    assert a.batch_size[0] == 3 * 30 and int(a["episode"].max()) == 2
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["action"], b["action"])
    assert not torch.equal(a["observation"], c["observation"])
    info = json.loads((tmp_path / "a" / "demonstrations.json").read_text())
    assert info["env_kwargs"] == {} and info["num_episodes"] == 3  # metadata sits at top level
    again = subprocess.run(
        [*demo_args, f"out_dir={tmp_path / 'a'}"], capture_output=True, text=True, cwd=ROOT
    )
    assert again.returncode != 0 and "already holds" in again.stderr


def test_fixed_horizon_kwargs_for_terminating_envs():
    sys.path.insert(0, str(ROOT / "examples"))
    from make_demos import default_env_kwargs

    assert default_env_kwargs("Walker2d-v5") == {"terminate_when_unhealthy": False}
    assert default_env_kwargs("Humanoid-v5") == {"terminate_when_unhealthy": False}
    assert default_env_kwargs("HalfCheetah-v5") == {}


def test_imitation_harness_runs_a_grid_and_reports(tmp_path):
    """``benchmarks/imitation.py run`` (tidy CSVs, resumable) then ``report`` (figure, table)."""
    script = str(ROOT / "benchmarks" / "imitation.py")
    tiny = [t for t in TINY if not t.startswith(("env=", "total_frames=", "eval_every_frames="))]
    run = [sys.executable, script, "run", "--env", "ArmReach-4", "--seeds", "0", "--frames", "512"]
    run += ["--algos", "lapal", "gail", "sac_env_reward"]  # and an oracle reference
    run += ["--eval-every", "256", "--threads", "1", "--out", str(tmp_path), *tiny]
    proc = subprocess.run(run, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    import csv

    results = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert sorted(r["algo"] for r in results) == ["gail", "lapal", "sac_env_reward"]
    oracle = json.loads(
        (tmp_path / "runs" / "ArmReach-4__sac_env_reward__0" / "summary.json").read_text()
    )
    assert oracle["algo"] == "sac_env_reward"  # lapal_sac.py's own label agrees
    curves = list(csv.DictReader((tmp_path / "curves.csv").open()))
    assert {"env", "algo", "seed", "env_frames", "normalized_return"} <= set(curves[0])
    import shutil

    # a run folder named otherwise keeps the algo its summary.json gives
    shutil.copytree(tmp_path / "runs" / "ArmReach-4__gail__0", tmp_path / "runs" / "my_copy")
    again = subprocess.run(run, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert again.returncode == 0 and "started" not in again.stdout  # finished runs are skipped
    copied = [r for r in csv.DictReader((tmp_path / "results.csv").open()) if r["run"] == "my_copy"]
    assert [r["algo"] for r in copied] == ["gail"]
    report = [sys.executable, script, "report", "--out", str(tmp_path), "--budgets", "256", "512"]
    proc = subprocess.run(report, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = (tmp_path / "table.md").read_text()
    assert "| lapal |" in table and "| gail |" in table and "(n=1)" in table
    assert "| sac_env_reward |" in table and "largest drop below the running best" in table
    assert (tmp_path / "curves.png").stat().st_size > 1000


def test_tidy_results_count_a_resumed_runs_whole_wall_time(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import write_tidy

    for name, extra in (("E__lapal__0", {"total_wall_s": 900.0}), ("E__gail__0", {})):
        run = tmp_path / "runs" / name
        run.mkdir(parents=True)
        summary = {"env": "E", "algo": "x", "seed": 0, "wall_s": 100.0, **extra}
        (run / "summary.json").write_text(json.dumps(summary))
        (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.0\n")
    results, curves = write_tidy(tmp_path)
    walls = {r["run"]: r["wall_s"] for r in results}
    assert walls == {"E__lapal__0": 900.0, "E__gail__0": 100.0}  # older summaries: wall_s
    assert sorted(c["algo"] for c in curves) == ["gail", "lapal"]


def test_largest_drop_measures_falls_below_the_running_best():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import largest_drop

    def curve(algo, seed, values):
        return [
            {"algo": algo, "seed": seed, "env_frames": str(f), "normalized_return": str(v)}
            for f, v in zip((0, 100, 200, 300), values, strict=True)
        ]

    curves = curve("lapal", "0", [0.9, 0.2, 0.5, 0.6])  # frame 0 is not a best to fall from
    curves += curve("lapal", "1", [0.0, 0.5, 0.1, 0.7])  # falls 0.4 below 0.5
    curves += curve("gail", "0", [0.0, 0.6, 0.3, 0.2])  # falls 0.4 by 300, 0.3 by 200
    drops = largest_drop(curves, 300)
    assert drops["lapal"] == pytest.approx([0.0, 0.4])
    assert drops["gail"] == pytest.approx([0.4])
    assert largest_drop(curves, 200)["gail"] == pytest.approx([0.3])
    assert largest_drop(curves, 400) == {}  # no curve reaches 400 frames
    sparse = [
        {"algo": "gail", "seed": "1", "env_frames": str(f), "normalized_return": "0.5"}
        for f in (0, 500)
    ]
    assert largest_drop(sparse, 400) == {}  # nothing evaluated in (0, 400]: not "monotonic"


def test_at_budget_takes_each_seeds_last_evaluation_up_to_the_budget():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import at_budget

    curves = [
        {"algo": algo, "seed": seed, "env_frames": str(f), "normalized_return": str(v)}
        for algo, seed, points in (
            ("lapal", "0", ((0, 0.0), (150, 0.4), (300, 0.8))),
            ("lapal", "1", ((300, 0.6), (0, 0.1), (100, 0.3))),  # rows out of order
            ("gail", "0", ((0, 0.0), (100, 0.2))),  # stops before 300 frames
        )
        for f, v in points
    ]
    assert at_budget(curves, 300) == {"lapal": pytest.approx([0.8, 0.6])}
    # 200 frames: the last evaluation at or before it, for the seeds that got past it
    assert at_budget(curves, 200) == {"lapal": pytest.approx([0.4, 0.3])}
    assert at_budget(curves, 100) == {"lapal": pytest.approx([0.0, 0.3]), "gail": [0.2]}


def test_report_figure_ends_the_n_seed_curve_where_a_seed_stops(tmp_path):
    """The curve labelled n=2 covers only frames both seeds reached; the rest is drawn apart."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import plot, seed_segments

    by_frames = {0: [0.0, 0.1], 100: [0.5, 0.7], 200: [0.9], 300: [1.1]}
    assert seed_segments(by_frames) == (2, [0, 100], [200, 300])
    assert seed_segments({0: [0.0], 100: [0.2]}) == (1, [0, 100], [])
    # a seed missing an early evaluation: the full segment still runs to the last full one
    assert seed_segments({0: [0.0], 100: [0.4, 0.5], 200: [0.6]}) == (2, [0, 100], [200])
    curves = [
        {"algo": "lapal", "env_frames": str(f), "normalized_return": str(v)}
        for f, vs in by_frames.items()
        for v in vs
    ]
    plot(tmp_path / "curves.png", curves, ["Walker2d-v5"], ["lapal", "gail"])  # gail: no rows
    assert (tmp_path / "curves.png").stat().st_size > 0


def test_regimes_report_tabulates_return_by_wall_clock(tmp_path):
    """``benchmarks/regimes.py report``: per regime, the last evaluation done by each minute mark."""
    for regime, norms in (("8envs_utd0.125", [0.1, 0.3, 0.5]), ("1env_utd1", [0.1, 0.4, 0.2])):
        run = tmp_path / "runs" / f"HalfCheetah-v5__lapal__{regime}"
        run.mkdir(parents=True)
        summary = {"algo": "lapal", "env": "HalfCheetah-v5", "seed": 0, "env_frames": 3000}
        summary |= {"sac_updates": 100, "total_wall_s": 1500.0, "normalized_return": norms[-1]}
        (run / "summary.json").write_text(json.dumps(summary))
        rows = [
            "env_frames,return_mean,return_std,normalized_return,expert_return,random_return,wall_s"
        ]
        for i, (n, wall) in enumerate(zip(norms, (10.0, 350.0, 1500.0))):
            rows.append(f"{1000 * i},0,0,{n},1,0,{wall}")
        (run / "eval.csv").write_text("\n".join(rows) + "\n")
    script = str(ROOT / "benchmarks" / "regimes.py")
    proc = subprocess.run(
        [sys.executable, script, "report", "--out", str(tmp_path)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = (tmp_path / "table.md").read_text()
    # Evaluations at 10 s, 350 s and 1500 s: by minute 5 only the first is done, by minutes
    # 10-20 the second; the third (25 min) is the final one.
    assert "| `8envs_utd0.125` | 3,000 | 100 | 2 | 0.100 | 0.300 | 0.300 | 0.300 | 0.500" in table
    assert "| `1env_utd1` | 3,000 | 100 | 2 | 0.100 | 0.400 | 0.400 | 0.400 | 0.200" in table
    assert (tmp_path / "curves.png").stat().st_size > 1000


def test_train_expert_confirms_the_target_before_stopping(tmp_path):
    """A target reached by the few-episode evaluation is re-checked over final_episodes."""
    proc = _expert_script(tmp_path, "total_frames=800", "target_return=-1e9")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "400 frames: target check over 2 episodes" in proc.stdout
    meta = json.loads((tmp_path / "expert" / "expert.json").read_text())
    assert meta["stopped_at_target"] and meta["training_frames"] == 400
    assert json.loads((tmp_path / "expert" / "best.json").read_text())["episodes"] == 2


def test_diagnose_measures_what_the_decoder_and_discriminator_read():
    """Latent-blind networks: noise on the latent moves neither the action nor the logit."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from diagnose import diagnose

    from torchrl_lapal.modules import ActionCVAE, Discriminator

    torch.manual_seed(0)
    obs, act = torch.randn(512, 5), torch.rand(512, 3) * 2 - 1
    cvae, disc = ActionCVAE(5, 3, latent_dim=2, num_cells=(16,)), Discriminator(5, 2)
    seeing = diagnose(cvae, disc, obs, act, noise=(0.5,))
    # a noise level's numbers do not depend on which other levels are measured
    both = diagnose(cvae, disc, obs, act, noise=(0.1, 0.5))
    assert both["action_mse_latent_noise_0.5"] == seeing["action_mse_latent_noise_0.5"]
    assert both["action_mse_latent_noise_0.1"] < seeing["action_mse_latent_noise_0.5"]
    with torch.no_grad():  # zero the weights that read the latent (the last inputs)
        cvae.decoder[0].weight[:, 5:] = 0
        disc.net[0].weight[:, 5:] = 0
    blind = diagnose(cvae, disc, obs, act, noise=(0.5,))
    assert blind["action_mse_latent_noise_0.5"] == pytest.approx(blind["reconstruction_mse"])
    assert blind["action_mse_uniform_latent"] == pytest.approx(blind["reconstruction_mse"])
    assert blind["logit_uniform_latent"] == pytest.approx(blind["logit_expert"])
    assert blind["logit_other_states_latent"] == pytest.approx(blind["logit_expert"])
    # the untouched networks do read the latent
    assert seeing["action_mse_uniform_latent"] != pytest.approx(seeing["reconstruction_mse"])
    assert seeing["logit_uniform_latent"] != pytest.approx(seeing["logit_expert"])
    assert seeing["logit_other_states_latent"] != pytest.approx(seeing["logit_expert"])
    assert seeing["action_mse_latent_noise_0.5"] > seeing["reconstruction_mse"]
    assert seeing["pairs"] == 512 and seeing["posterior_std_median"] > 0


DIAGNOSE = [sys.executable, str(ROOT / "benchmarks" / "diagnose.py")]


def test_diagnose_reads_a_run_folder(tmp_path):
    assert _run(tmp_path, "algo=lapal").returncode == 0
    out = tmp_path / "diag.md"
    proc = subprocess.run(
        [*DIAGNOSE, str(tmp_path / "run"), "--noise", "0.1", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    table = out.read_text()
    assert "| action MSE, latent noise std 0.1 |" in table and "| run |" in table
    metrics = json.loads(out.with_suffix(".json").read_text())["run"]["metrics"]
    assert metrics["pairs"] > 0 and metrics["reconstruction_mse"] >= 0
    missing = subprocess.run(
        [*DIAGNOSE, str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert missing.returncode != 0 and "config.json not found" in missing.stderr


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"algo": "gail"}, "not a LAPAL run"),
        ({"algo": "lapal", "mode": "task_aware"}, "only task-agnostic runs"),
        ({"algo": "lapal", "mode": "task_agnostic", "env_reward": True}, "never trained"),
    ],
)
def test_diagnose_rejects_runs_it_cannot_read(tmp_path, config, message):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from diagnose import load_run

    from torchrl_lapal.data import save_checkpoint

    (tmp_path / "config.json").write_text(json.dumps(config))
    save_checkpoint(tmp_path / "checkpoint.pt", {"cvae": {}, "frames": 0})
    with pytest.raises(ValueError, match=message):
        load_run(tmp_path)


@pytest.mark.slow
def test_step_ablation_writes_its_table(tmp_path):
    """``benchmarks/step_ablation.py``: the undone variants build, compile and are timed."""
    _benchmark(
        "step_ablation.py",
        *("--envs", "HalfCheetah-v5", "--variants", "current", "all_undone"),
        *("--repeats", 2, "--updates", 3, "--stored", 2048, "--out", tmp_path),
    )
    import csv

    rows = list(csv.DictReader((tmp_path / "ablation.csv").open()))
    assert [r["variant"] for r in rows] == ["current", "all_undone"]
    assert all(float(r["updates_per_s_median"]) > 0 for r in rows)
    assert "`all_undone`" in (tmp_path / "ablation.md").read_text()
