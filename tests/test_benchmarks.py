"""Smoke tests of benchmark scripts that need no long run."""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_examples import TINY, _run, _script

ROOT = Path(__file__).resolve().parents[1]


def test_door_experts_report(tmp_path):
    for name, kwargs, returns in (
        ("jv", "{}", [10.0, 50.0, 40.0]),
        ("jp", '{"arm_controller": "JOINT_POSITION"}', [12.0, 80.0, 160.0]),
    ):
        run = tmp_path / name
        run.mkdir()
        (run / "config.json").write_text(json.dumps({"env": "Door-Panda-v0", "env_kwargs": kwargs}))
        rows = ["env_frames,return_mean,return_std,success_rate"]
        rows += [f"{20000 * (i + 1)},{r},1.0,{0.2 * i:.1f}" for i, r in enumerate(returns)]
        (run / "eval.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "door_experts.py"), "--out", str(out)]
    cmd += ["--runs", str(tmp_path / "jv"), str(tmp_path / "jp")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    table = (out / "table.md").read_text().splitlines()
    assert table[2] == "| Door-Panda-v0 (JOINT_VELOCITY) | 60000 | 40.0 | 50.0 | 0.40 |"
    assert table[3] == "| Door-Panda-v0 (JOINT_POSITION) | 60000 | 160.0 | 160.0 | 0.40 |"
    assert len((out / "results.csv").read_text().splitlines()) == 7
    assert (out / "curves.png").stat().st_size > 5000


def _benchmark(script: str, *args) -> subprocess.CompletedProcess:
    """Runs ``benchmarks/<script>`` with ``args`` and checks that it succeeded."""
    cmd = [sys.executable, str(ROOT / "benchmarks" / script), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


@pytest.mark.slow  # a benchmark script end to end (30-80 s): python -m pytest -m slow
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


@pytest.mark.slow  # a benchmark script end to end (30-80 s): python -m pytest -m slow
def test_imitation_harness_runs_a_grid_and_reports(tmp_path):
    """``benchmarks/imitation.py run`` (tidy CSVs, resumable) then ``report`` (figure, table)."""
    script = str(ROOT / "benchmarks" / "imitation.py")
    tiny = [
        t
        for t in TINY
        if not t.startswith(("env=", "collector.total_frames=", "eval.every_frames="))
    ]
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
    from imitation import CURVE_KEYS, write_tidy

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
    (tmp_path / "runs" / "E__gail__0" / "eval.csv").unlink()  # a summary with no curve
    results, curves = write_tidy(tmp_path)
    assert len(results) == 2 and [c["algo"] for c in curves] == ["lapal"]
    (tmp_path / "runs" / "E__lapal__0" / "eval.csv").unlink()  # no curve at all
    results, curves = write_tidy(tmp_path)
    assert len(results) == 2 and curves == []
    text = (tmp_path / "curves.csv").read_text()  # a header a reader can parse, no rows
    assert text.splitlines() == [",".join(CURVE_KEYS)]


def test_tidy_curves_include_unfinished_runs_but_not_their_results(tmp_path, capsys):
    """A run stopped by hand (eval.csv, config.json, no summary) is drawn, not tabulated; so
    is one whose summary.json was cut off mid-write (a crash), rather than failing the report."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import write_tidy

    done, stopped, bare, torn = (
        tmp_path / "runs" / f"E__{a}__{s}"
        for a, s in (("lapal", 0), ("lapal", 1), ("gail", 0), ("lapal", 2))
    )
    for run in (done, stopped, bare, torn):
        run.mkdir(parents=True)
        (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.0\n100,0.5\n")
    (done / "summary.json").write_text(json.dumps({"env": "E", "seed": 0, "wall_s": 1.0}))
    (stopped / "config.json").write_text(json.dumps({"env": {"name": "E"}, "seed": 1}))
    (torn / "config.json").write_text(json.dumps({"env": {"name": "E"}, "seed": 2}))
    (torn / "summary.json").write_text('{"env": "E", "seed": 2, "wa')
    results, curves = write_tidy(tmp_path)
    assert [r["run"] for r in results] == ["E__lapal__0"]
    assert sorted((c["algo"], c["seed"], c["env_frames"]) for c in curves) == [
        ("lapal", 0, "0"),
        ("lapal", 0, "100"),
        ("lapal", 1, "0"),
        ("lapal", 1, "100"),
        ("lapal", 2, "0"),
        ("lapal", 2, "100"),
    ]
    err = capsys.readouterr().err
    assert "E__lapal__1 is unfinished" in err and "up to 100 frames" in err
    assert "E__lapal__2 is unfinished (no readable summary.json)" in err
    assert "E__gail__0 has no readable summary.json and no readable config.json" in err


def test_runs_stopped_by_the_wall_clock_are_unfinished_and_resumed(tmp_path, monkeypatch, capsys):
    """A summary with ``stopped_by_max_wall_s`` short of the frames: curve only, resumed."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    runs = {s: tmp_path / "runs" / f"E__lapal__{s}" for s in (0, 1, 2)}
    frames = {0: 1000, 1: 400, 2: 1000}  # seed 2: out of time at its very last evaluation
    for seed, run in runs.items():
        run.mkdir(parents=True)
        (run / "eval.csv").write_text(f"env_frames,normalized_return\n0,0.0\n{frames[seed]},0.5\n")
        (run / "config.json").write_text(
            json.dumps({"env": {"name": "E"}, "seed": seed, "collector": {"total_frames": 1000}})
        )
        summary = {"env": "E", "seed": seed, "wall_s": 9.0, "env_frames": frames[seed]}
        summary["stopped_by_max_wall_s"] = seed > 0
        (run / "summary.json").write_text(json.dumps(summary))
        (run / "checkpoint.pt").write_bytes(b"")
    assert [imitation.finished(r) for r in runs.values()] == [True, False, True]
    old = tmp_path / "runs" / "E__gail__3"  # an older, flat config.json, stopped short
    old.mkdir()
    (old / "eval.csv").write_text("env_frames,normalized_return\n0,0.0\n300,0.25\n")
    (old / "config.json").write_text(json.dumps({"env": "E", "seed": 3, "total_frames": 1000}))
    (old / "summary.json").write_text(
        json.dumps({"env": "E", "seed": 3, "env_frames": 300, "stopped_by_max_wall_s": True})
    )
    assert not imitation.finished(old)
    results, curves = imitation.write_tidy(tmp_path)
    assert sorted(r["run"] for r in results) == ["E__lapal__0", "E__lapal__2"]
    assert sorted(
        (c["seed"], c["algo"], c["finished"]) for c in curves if c["env_frames"] != "0"
    ) == [(0, "lapal", 1), (1, "lapal", 0), (2, "lapal", 1), (3, "gail", 0)]
    # finished runs' curves first, then the unfinished ones, each in folder order
    assert [(c["seed"], c["finished"]) for c in curves if c["env_frames"] != "0"] == [
        (0, 1),
        (2, 1),
        (3, 0),
        (1, 0),
    ]
    assert "E__lapal__1 is unfinished (stopped by collector.max_wall_s)" in capsys.readouterr().err
    launched = []
    monkeypatch.setattr(imitation.subprocess, "Popen", lambda cmd, **kw: launched.append(cmd))
    args = imitation.parser().parse_args(
        ["run", "--env", "E", "--frames", "1000", "--eval-every", "500", "--out", str(tmp_path)]
    )
    for seed in (0, 1, 2):
        imitation.launch(tmp_path, "E", "lapal", seed, args)
    assert len(launched) == 1 and "seed=1" in launched[0] and "run.resume=true" in launched[0]
    assert (
        "E__lapal__1 was stopped by collector.max_wall_s at 400 frames" in capsys.readouterr().out
    )
    args.overrides = ["collector.max_wall_s=9"]  # no room left under the same limit
    assert imitation.launch(tmp_path, "E", "lapal", 1, args) is None and len(launched) == 1
    assert "pass a collector.max_wall_s above 9 to continue it" in capsys.readouterr().out
    args.overrides = ["collector.max_wall_s=9", "collector.max_wall_s=20"]  # the last one counts
    imitation.launch(tmp_path, "E", "lapal", 1, args)
    assert len(launched) == 2
    (runs[1] / "checkpoint.pt").unlink()  # nothing to continue from: its files are kept
    assert imitation.launch(tmp_path, "E", "lapal", 1, args) is None and len(launched) == 2
    out = capsys.readouterr().out  # resumed (the larger limit), then left as it is
    assert "400 frames after 9 s: resuming it" in out and "no checkpoint.pt" in out
    assert (runs[1] / "eval.csv").is_file()


def test_arm_reach_sweeps_resume_seeds_the_wall_clock_stopped_short(tmp_path, capsys):
    """``arm_reach_table.py`` leaves out finished seeds, starts the others over and resumes
    those ``collector.max_wall_s`` stopped short where the limit leaves room."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import arm_reach_table

    for seed, frames, stopped in ((0, 1000, False), (1, 400, True), (3, 300, True)):
        run = tmp_path / "runs" / f"ArmReach-2__lapal__{seed}"  # seed 2: no run yet
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"collector": {"total_frames": 1000}}))
        summary = {"env_frames": frames, "stopped_by_max_wall_s": stopped, "total_wall_s": 9.0}
        (run / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "runs" / "ArmReach-2__lapal__1" / "checkpoint.pt").write_bytes(b"")
    args = argparse.Namespace(frames=1000, eval_every=500, threads=1, overrides=[])
    (fresh, log), (resumed, resumed_log) = arm_reach_table.sweeps(
        tmp_path, 2, "lapal", [0, 1, 2, 3], args
    )
    assert (
        "seed=2" in fresh and "run.overwrite=true" in fresh and log.name == "ArmReach-2__lapal.log"
    )
    assert "seed=1" in resumed and "run.resume=true" in resumed
    assert resumed_log.name == "ArmReach-2__lapal.resume.log"
    assert "ArmReach-2__lapal__3 was stopped" in capsys.readouterr().out  # no checkpoint: kept
    args.overrides = ["collector.max_wall_s=9"]  # no room left under the same limit
    assert arm_reach_table.sweeps(tmp_path, 2, "lapal", [0, 1], args) == []
    assert "collector.max_wall_s above 9" in capsys.readouterr().out


def test_scalars_tabulates_each_scalars_mean_since_the_previous_evaluation(tmp_path):
    run = tmp_path / "runs" / "E__lapal__0"
    scalars = run / "logs" / "scalars"
    (scalars / "sac").mkdir(parents=True)
    (scalars / "sac" / "alpha.csv").write_text("100,1.0\n200,3.0\n300,5.0\n400,8.0\n")
    (scalars / "cvae").mkdir()
    (scalars / "cvae" / "kl.csv").write_text("0,1.0\n")  # pre-training: not in the table
    evals = "env_frames,return_mean,expert_return,random_return,normalized_return\n"
    evals += "0,1.0,11.0,1.0,0.0\n200,5.0,11.0,1.0,0.4\n400,3.0,11.0,1.0,0.2\n"
    (run / "eval.csv").write_text(evals)
    crashed = tmp_path / "runs" / "E__gail__0"  # logs made, nothing logged, no eval.csv
    (crashed / "logs" / "scalars").mkdir(parents=True)
    cmd = [sys.executable, str(ROOT / "benchmarks" / "imitation.py"), "scalars"]
    proc = subprocess.run([*cmd, "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "E__gail__0 left out" in proc.stderr
    rows = (tmp_path / "scalars" / "E__lapal__0.md").read_text().splitlines()
    assert rows[2] == "| frames | normalized return | sac/alpha |"
    assert rows[4:7] == ["| 0 | 0.000 |  |", "| 200 | 0.400 | 2 (2) |", "| 400 | 0.200 | 6.5 (2) |"]
    assert "Command: `python benchmarks/imitation.py scalars --out" in rows[-1]
    assert (tmp_path / "scalars" / "E__lapal__0.png").stat().st_size > 5000
    assert not (tmp_path / "scalars" / "E__gail__0.md").exists()
    proc = subprocess.run(
        [*cmd, "--out", str(tmp_path), "--runs", "E__gail__0"], capture_output=True, text=True
    )
    assert proc.returncode != 0 and "no scalar rows yet" in proc.stderr  # named: an error
    proc = subprocess.run([*cmd, "--out", str(tmp_path / "none")], capture_output=True, text=True)
    assert proc.returncode != 0 and "has CSV training scalars" in proc.stderr


def test_reevaluate_replays_a_runs_own_evaluations_and_draws_fresh_ones(tmp_path, capsys):
    """``benchmarks/reevaluate.py``: at the run's evaluation seed it reproduces eval.csv."""
    name = "ArmReach-4__lapal__0"
    # demos.noise=0: a deterministic demonstrator, so its reference return can be replayed
    proc = _script(*TINY, "demos.noise=0", f"run.dir={tmp_path / 'runs'}", f"run.name={name}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import reevaluate

    run = tmp_path / "runs" / name
    summary = json.loads((run / "summary.json").read_text())
    best = json.loads((run / "best_policy.json").read_text())
    own = {s: reevaluate.reevaluate_run(run, s, 4, seed_offset=2000) for s in ("final", "best")}
    assert own["final"]["frames"] == summary["env_frames"] == 512
    assert own["final"]["normalized_return"] == pytest.approx(
        summary["normalized_return"], abs=1e-4
    )
    evals = {int(r["env_frames"]): r for r in csv.DictReader((run / "eval.csv").open())}
    assert float(evals[best["frames"]]["normalized_return"]) == max(
        float(r["normalized_return"]) for r in evals.values()
    )
    assert own["best"]["normalized_return"] == pytest.approx(
        float(evals[best["frames"]]["normalized_return"]), abs=1e-4
    )
    expert = reevaluate.expert_on_episodes(run, 4, seed_offset=2000)  # the run's reference
    assert expert == pytest.approx(summary["expert_return"], rel=1e-5)
    reevaluate.main(["--out", str(tmp_path), "--episodes", "8", "--snapshots", "final"])
    rows = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    assert [(r["run"], r["snapshot"], r["episodes"]) for r in rows] == [(name, "final", "8")]
    expert8, rand = float(rows[0]["expert_same_episodes"]), summary["random_return"]
    against = (float(rows[0]["return_mean"]) - rand) / (expert8 - rand)
    assert float(rows[0]["normalized_same_expert"]) == pytest.approx(against, abs=1e-3)
    fresh = reevaluate.reevaluate_run(run, "final", 4)  # the default seed offset: new episodes
    assert fresh["normalized_return"] != pytest.approx(own["final"]["normalized_return"])
    assert (
        "| ArmReach-4__lapal__0 | lapal | final | 512 |" in (tmp_path / "reevaluate.md").read_text()
    )
    reevaluate.main(["--out", str(tmp_path), "--episodes", "4", "--no-expert"])
    assert "expert on these episodes" not in (tmp_path / "reevaluate.md").read_text()
    with pytest.raises(ValueError, match="episodes must be >= 2"):
        reevaluate.reevaluate_run(run, "final", 1)
    # --runs redoes the named runs and keeps the other runs' rows measured the same way
    earlier = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    other = [{**r, "run": "ArmReach-4__gail__7", "algo": "gail"} for r in earlier]
    with open(tmp_path / "reevaluate.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(earlier[0]))
        writer.writeheader()
        writer.writerows(earlier + other)
    import shutil

    shutil.copytree(run, tmp_path / "runs" / "ArmReach-4__gail__7")  # finished, not redone
    redo = ["--out", str(tmp_path), "--runs", name, "--no-expert", "--snapshots", "final"]
    capsys.readouterr()
    reevaluate.main([*redo, "--episodes", "4"])
    assert "unfinished" not in capsys.readouterr().err  # a kept run is not called unfinished
    rows = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    assert sorted((r["run"], r["snapshot"]) for r in rows) == [
        ("ArmReach-4__gail__7", "best"),
        ("ArmReach-4__gail__7", "final"),
        (name, "final"),
    ]
    kept = "(the rows of ArmReach-4__gail__7 kept from an earlier run of it)"  # and no other
    assert kept in (tmp_path / "reevaluate.md").read_text()
    with pytest.raises(SystemExit, match="re-evaluated over 4 episodes"):
        reevaluate.main([*redo, "--episodes", "5"])
    with pytest.raises(SystemExit, match="no such finished run"):
        reevaluate.main(["--out", str(tmp_path), "--runs", "nope"])
    (run / "best_policy.pt").unlink()
    with pytest.raises(FileNotFoundError, match=r"no best_policy\.pt"):
        reevaluate.reevaluate_run(run, "best", 4)


def test_reevaluate_replays_the_averaged_and_the_online_actor_of_a_run(tmp_path):
    """A run with sac.actor_average_decay saves both actors; each replays its own evaluations."""
    name = "ArmReach-4__lapal__0"
    proc = _script(
        *TINY,
        "demos.noise=0",
        "sac.actor_average_decay=0.9",
        f"run.dir={tmp_path / 'runs'}",
        f"run.name={name}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import reevaluate

    run = tmp_path / "runs" / name
    summary = json.loads((run / "summary.json").read_text())
    own = {s: reevaluate.reevaluate_run(run, s, 4, seed_offset=2000) for s in ("final", "online")}
    assert own["final"]["normalized_return"] == pytest.approx(
        summary["normalized_return"], abs=1e-4
    )
    assert own["online"]["normalized_return"] == pytest.approx(
        summary["online_normalized_return"], abs=1e-4
    )
    assert own["online"]["frames"] == summary["env_frames"]
    reevaluate.main(["--out", str(tmp_path), "--episodes", "4", "--no-expert"])
    rows = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    assert [r["snapshot"] for r in rows] == ["final", "best", "online"]  # each one it saved


def test_reevaluate_standard_error_is_the_sample_std_over_root_n(tmp_path, monkeypatch):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import reevaluate

    from torchrl_lapal.trainers.evaluation import EpisodeStats

    run = tmp_path / "runs" / "E__gail__0"
    run.mkdir(parents=True)
    summary = {"env_frames": 100, "normalized_return": 0.5, "expert_return": 11.0}
    (run / "summary.json").write_text(json.dumps({**summary, "random_return": 1.0}))
    config = {"seed": 0, "env": {"name": "ArmReach-2", "max_episode_steps": 5}}
    (run / "config.json").write_text(json.dumps(config))
    (run / "policy.pt").write_bytes(b"")
    monkeypatch.setattr(reevaluate, "load_policy", lambda path: None)
    returns = torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64)
    monkeypatch.setattr(reevaluate, "evaluate_episodes", lambda *a, **k: EpisodeStats(returns))
    row = reevaluate.reevaluate_run(run, "final", 4, expert_return=6.0)
    assert row["return_mean"] == 2.5 and row["return_se"] == pytest.approx(0.65, abs=0.01)
    assert row["normalized_return"] == pytest.approx(0.15)  # (2.5 - 1) / (11 - 1)
    assert row["normalized_se"] == pytest.approx(0.0645, abs=1e-3)
    assert row["normalized_same_expert"] == pytest.approx(0.3)  # (2.5 - 1) / (6 - 1)


def test_reevaluate_takes_the_harness_verdict_on_stopped_and_torn_runs(
    tmp_path, monkeypatch, capsys
):
    """A run the clock stopped short is skipped unless named; a torn summary is unfinished."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import reevaluate

    from torchrl_lapal.trainers.evaluation import EpisodeStats

    frames = {0: 200, 1: 100, 2: 200}
    for seed, reached in frames.items():
        run = tmp_path / "runs" / f"E__gail__{seed}"
        run.mkdir(parents=True)
        config = {"seed": seed, "env": {"name": "ArmReach-2", "max_episode_steps": 5}}
        (run / "config.json").write_text(json.dumps({**config, "collector": {"total_frames": 200}}))
        (run / "eval.csv").write_text(f"env_frames,normalized_return\n0,0.0\n{reached},0.5\n")
        (run / "policy.pt").write_bytes(b"")
        summary = {"env_frames": reached, "normalized_return": 0.5, "expert_return": 11.0}
        summary |= {"random_return": 1.0, "stopped_by_max_wall_s": seed == 1}
        (run / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "runs" / "E__gail__2" / "summary.json").write_text('{"env_frames": 2')  # torn
    monkeypatch.setattr(reevaluate, "load_policy", lambda path: None)
    returns = torch.tensor([2.0, 4.0], dtype=torch.float64)
    monkeypatch.setattr(reevaluate, "evaluate_episodes", lambda *a, **k: EpisodeStats(returns))
    reevaluate.main(["--out", str(tmp_path), "--episodes", "2", "--no-expert"])
    rows = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    assert [(r["run"], r["frames"]) for r in rows] == [("E__gail__0", "200")]
    err = capsys.readouterr().err
    assert "skipped: " + str(tmp_path / "runs" / "E__gail__1") + " was stopped" in err
    assert "at 100 frames" in err and "E__gail__2 is unfinished (no readable summary" in err
    named = ["--out", str(tmp_path), "--episodes", "2", "--no-expert", "--runs", "E__gail__1"]
    reevaluate.main(named)  # named, the stopped run is re-evaluated at the frames it reached
    rows = list(csv.DictReader((tmp_path / "reevaluate.csv").open()))
    assert sorted((r["run"], r["frames"]) for r in rows) == [
        ("E__gail__0", "200"),
        ("E__gail__1", "100"),
    ]
    err = capsys.readouterr().err
    assert "E__gail__1 was stopped by collector.max_wall_s at 100 frames: its snapshots" in err
    assert "E__gail__2 is unfinished" in err and "E__gail__0" not in err
    assert "their frames differ: 100 to 200" in (tmp_path / "reevaluate.md").read_text()
    reevaluate.main([*named[:-1], "E__gail__0"])  # the stopped run's row is kept, not skipped
    err = capsys.readouterr().err
    assert "E__gail__1" not in err and "E__gail__2 is unfinished" in err
    with pytest.raises(SystemExit, match="no such finished run"):
        reevaluate.main([*named[:-1], "E__gail__2"])
    with pytest.raises(FileNotFoundError, match=r"no readable summary\.json"):
        reevaluate.reevaluate_run(tmp_path / "runs" / "E__gail__2", "final", 2)
    for seed in (0, 1):  # nothing finished: the exit names the stopped runs
        (tmp_path / "runs" / f"E__gail__{seed}" / "summary.json").unlink()
    (tmp_path / "runs" / "E__gail__2" / "summary.json").write_text(
        json.dumps({"env_frames": 100, "stopped_by_max_wall_s": True})
    )
    with pytest.raises(SystemExit, match=r"1 stopped by collector\.max_wall_s: name them"):
        reevaluate.main(["--out", str(tmp_path), "--episodes", "2", "--no-expert"])


def test_tidy_curves_recompute_the_normalized_return_from_the_returns(tmp_path):
    """eval.csv rounds to 4 decimals; the tables' 3 come from the returns, not from that."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import write_tidy

    run = tmp_path / "runs" / "E__lapal__0"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({"env": "E", "seed": 0, "wall_s": 1.0}))
    (run / "eval.csv").write_text(
        "env_frames,return_mean,normalized_return,expert_return,random_return\n"
        "0,2281.8034,0.5545,4049.1202,81.9839\n"  # 0.554511...: 0.555, where 0.5545 gives 0.554
        "1,5.0,0.25,,\n"  # no references: eval.csv's own value
    )
    _, curves = write_tidy(tmp_path)
    assert f"{float(curves[0]['normalized_return']):.3f}" == "0.555"
    assert curves[1]["normalized_return"] == "0.25"


def _finished_run(out, rows, algo="lapal", seed=0, env="E", frames=200):
    """A harness run folder with a summary.json and an eval.csv of ``rows``."""
    run = out / "runs" / f"{env}__{algo}__{seed}"
    run.mkdir(parents=True)
    summary = {"env": env, "algo": algo, "seed": seed, "wall_s": 10.0, "env_frames": frames}
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "eval.csv").write_text("env_frames,normalized_return\n" + rows)
    return run


def test_report_counts_a_run_continued_since_the_last_tidy_csvs(tmp_path):
    """``report`` reads the run folders, not CSVs left from an earlier ``run``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    run = _finished_run(tmp_path, "0,0.0\n100,0.5\n")
    imitation.write_tidy(tmp_path)  # what `run` leaves behind
    (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.0\n100,0.5\n200,0.9\n")
    imitation.main(["report", "--out", str(tmp_path), "--budgets", "200"])  # continued by hand
    assert "| lapal | 0.900 (n=1) |" in (tmp_path / "table.md").read_text()
    assert "200,0.9" in (tmp_path / "curves.csv").read_text()


def test_report_adds_the_online_actor_of_a_run_with_an_actor_average(tmp_path):
    """eval_online.csv (sac.actor_average_decay) is a curve of its own, ``<algo>_online``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    run = _finished_run(tmp_path, "0,0.0\n100,0.6\n200,0.9\n")
    (run / "eval_online.csv").write_text("env_frames,normalized_return\n0,0.0\n100,0.7\n200,0.4\n")
    results, curves = imitation.write_tidy(tmp_path)
    assert len(results) == 1  # one run: the online actor is a curve, not another result
    assert [(c["algo"], c["normalized_return"]) for c in curves if c["env_frames"] == "200"] == [
        ("lapal", "0.9"),
        ("lapal_online", "0.4"),
    ]
    imitation.main(["report", "--out", str(tmp_path), "--budgets", "200"])
    table = (tmp_path / "table.md").read_text()
    assert "| lapal | 0.900 (n=1) | 0.000 (n=1) | seed 0: 0.000 |" in table
    assert "| lapal_online | 0.400 (n=1) | 0.300 (n=1) | seed 0: 0.300 |" in table
    assert table.index("| lapal |") < table.index("| lapal_online |")  # each after its own
    assert imitation.report_order({"gail", "lapal_online", "lapal", "gail_online"}) == [
        "lapal",
        "lapal_online",
        "gail",
        "gail_online",
    ]
    assert imitation.report_order({"lapal_online"}) == ["lapal_online"]  # without its base


def test_report_reads_a_folder_whose_runs_are_all_unfinished(tmp_path):
    """A run stopped by hand (no summary.json) is tabulated, and named as unfinished."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    run = tmp_path / "runs" / "E__lapal_task_aware__0"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"env": {"name": "E"}, "seed": 0}))
    (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.1\n100,0.4\n200,0.3\n")
    (tmp_path / "results.csv").write_text("run,env\nstale,E\n")  # left from an earlier run
    imitation.main(["report", "--out", str(tmp_path), "--budgets", "200"])
    table = (tmp_path / "table.md").read_text()
    assert "| lapal_task_aware | 0.300 (n=1) | 0.100 (n=1) |" in table
    assert "Unfinished runs" in table and "lapal_task_aware seed 0 (to 200)" in table
    assert "stale" not in (tmp_path / "results.csv").read_text()


def test_report_includes_another_folders_curves_up_to_a_frame_budget(tmp_path):
    """``report --include``: a reference run made elsewhere joins the table, cut at ``--up-to``."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    def finished(out, algo, rows, env="E"):
        _finished_run(out, rows, algo, env=env, frames=300)
        imitation.write_tidy(out)

    here, there, elsewhere = tmp_path / "here", tmp_path / "there", tmp_path / "elsewhere"
    finished(here, "lapal_task_aware", "0,0.0\n100,0.2\n200,0.3\n")
    finished(there, "lapal", "0,0.0\n100,0.6\n200,0.8\n300,0.1\n")  # falls after the budget
    finished(elsewhere, "lapal", "0,0.0\n", env="F")
    imitation.main(
        [
            "report",
            "--out",
            str(here),
            "--budgets",
            "200",
            "--include",
            str(there),
            "--up-to",
            "200",
        ]
    )
    table = (here / "table.md").read_text()
    assert "| lapal_task_aware | 0.300 (n=1) | 0.000 (n=1) |" in table
    assert "| lapal | 0.800 (n=1) | 0.000 (n=1) |" in table  # the 0.1 at 300 is cut
    assert f"`{there}` (lapal seed 0)" in table and "after 200 frames are left out" in table
    assert "lapal,0" not in (here / "curves.csv").read_text()  # its own CSVs stay its own
    with pytest.raises(SystemExit, match="holds \\['F'\\], this report \\['E'\\]"):
        imitation.main(["report", "--out", str(here), "--include", str(elsewhere)])
    with pytest.raises(SystemExit, match="is here too"):
        imitation.main(["report", "--out", str(here), "--include", str(here)])


def test_compare_tabulates_each_seed_beside_the_other_folders(tmp_path):
    """``compare``: per evaluation, seed by seed, with this folder's logged D accuracy."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import imitation

    def finished(out, algo, seed, rows):
        run = _finished_run(out, rows, algo, seed, frames=300)
        imitation.write_tidy(out)
        return run

    here, there = tmp_path / "here", tmp_path / "there"
    run = finished(here, "lapal_task_aware", 0, "0,0.0\n100,0.2\n150,0.5\n")
    finished(here, "lapal_task_aware", 1, "0,0.1\n100,0.4\n")
    logs = run / "logs" / "scalars" / "discriminator"
    logs.mkdir(parents=True)
    # logged every 40 frames, evaluated every 50: the last line up to each evaluation
    (logs / "accuracy_agent.csv").write_text("60,0.6\n100,0.9\n140,0.95\n170,0.99\n")
    (logs / "accuracy_expert.csv").write_text("60,0.5\n100,0.8\n140,0.85\n150,0.")  # torn
    finished(there, "lapal_task_aware", 0, "0,0.0\n100,0.1\n200,0.7\n")
    finished(there, "lapal_task_aware", 2, "0,0.0\n")  # no seed 2 here: left out
    imitation.main(
        ["compare", "--out", str(here), "--against", str(there), "--names", "new", "old"]
    )
    table = (here / "compare.md").read_text()
    assert (
        "| frames | seed 0, new | seed 0, old | D accuracy agent / expert, new, seed 0 |" in table
    )
    assert "| 100 | 0.200 | 0.100 | 0.900 / 0.800 |" in table
    assert "| 150 | 0.500 |  | 0.950 / 0.850 |" in table and "| 200 |  | 0.700 |  |" in table
    assert "| 0 | 0.000 | 0.000 |  |" in table  # nothing logged up to frame 0
    assert "seed 1" not in table and "seed 2" not in table  # only the seeds both have
    # the mean after frame 0 stops at the earlier last evaluation (150 here, 200 there)
    assert "- seed 0, to 150: new 0.350 (2 evaluations), old 0.100 (1)" in table
    # unsorted frames, a repeated one, and one with nothing logged since the previous (120)
    assert imitation._at_evaluations(run, ("accuracy_agent",), [150, 0, 100, 100, 120]) == [
        {100: 0.9, 150: 0.95}
    ]
    assert imitation._at_evaluations(run, ("loss_discriminator",), [100]) == [{}]  # not logged
    # several --against folders join their seeds: seed 1 from a folder of kept curves alone
    kept = tmp_path / "kept"
    finished(kept, "lapal_task_aware", 1, "0,0.1\n100,0.3\n")
    shutil.rmtree(kept / "runs")
    imitation.main(["compare", "--out", str(here), "--against", str(there), str(kept)])
    table = (here / "compare.md").read_text()
    assert f"against `{there}` and `{kept}` (there)" in table
    assert "| 100 | 0.200 | 0.100 | 0.400 | 0.300 | 0.900 / 0.800 |" in table
    assert "D accuracy agent / expert, here, seed 1" not in table  # nothing logged for seed 1
    assert "- seed 1, to 100: here 0.400 (1 evaluations), there 0.300 (1)" in table
    also = tmp_path / "also"
    finished(also, "lapal_task_aware", 1, "0,0.1\n")
    with pytest.raises(SystemExit, match=re.escape(f"seed 1 is in both {kept} and {also}")):
        imitation.main(["compare", "--out", str(here), "--against", str(kept), str(also)])
    gail = tmp_path / "gail"
    finished(gail, "gail", 3, "0,0.1\n")
    with pytest.raises(SystemExit, match="hold different algorithms"):
        imitation.main(["compare", "--out", str(here), "--against", str(there), str(gail)])
    other = tmp_path / "other"
    finished(other, "lapal_task_aware", 5, "0,0.0\n")
    with pytest.raises(SystemExit, match="no seed is in both"):
        imitation.main(["compare", "--out", str(here), "--against", str(other)])
    finished(other, "gail", 0, "0,0.0\n")
    with pytest.raises(SystemExit, match="pick one with --algo"):
        imitation.main(["compare", "--out", str(here), "--against", str(other)])
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "runs" / "F__lapal_task_aware__0").mkdir(parents=True)
    run = elsewhere / "runs" / "F__lapal_task_aware__0"
    summary = {"env": "F", "algo": "lapal_task_aware", "seed": 0, "wall_s": 1.0, "env_frames": 1}
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.0\n")
    with pytest.raises(SystemExit, match="one env each, the same"):
        imitation.main(["compare", "--out", str(here), "--against", str(elsewhere)])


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


def test_drop_after_reaching_half_the_expert_counts_only_from_there():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from imitation import drop_after_reaching

    def curve(algo, seed, values):
        return [
            {"algo": algo, "seed": seed, "env_frames": str(f), "normalized_return": str(v)}
            for f, v in zip((0, 100, 200, 300, 400), values, strict=True)
        ]

    curves = curve("lapal", "0", [0.0, 0.4, 0.1, 0.6, 0.55])  # the 0.3 fall is before 0.5
    curves += curve("lapal", "1", [0.0, 0.5, 0.9, 0.6, 0.95])  # falls 0.3 after reaching 0.5
    curves += curve("gail", "0", [0.9, 0.2, 0.3, 0.4, 0.45])  # frame 0 does not count
    drops = drop_after_reaching(curves, 400)
    assert drops["lapal"][0] == ("0", pytest.approx(0.05))
    assert drops["lapal"][1] == ("1", pytest.approx(0.3))
    assert drops["gail"] == [("0", None)]  # never reached 0.5 after frame 0
    assert drop_after_reaching(curves, 200)["lapal"][0] == ("0", None)  # 0.6 comes at 300
    assert drop_after_reaching(curves, 400, level=0.95)["lapal"][1] == ("1", 0.0)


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
    # an evaluation off the grid that only one seed has, between full ones, is left out
    assert seed_segments({0: [0.0, 0.1], 50: [0.9], 100: [0.4, 0.5]}) == (2, [0, 100], [])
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


def test_humanoid_cvae_authority_is_zero_for_a_latent_blind_decoder():
    """The latent's authority: decoded variance over random latents / expert action variance."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from humanoid_cvae import latent_authority

    from torchrl_lapal.modules import ActionCVAE

    torch.manual_seed(0)
    obs, act = torch.randn(256, 5), torch.rand(256, 3) * 2 - 1
    cvae = ActionCVAE(5, 3, latent_dim=2, num_cells=(16,))
    seeing = latent_authority(cvae, obs, act)
    assert seeing == latent_authority(cvae, obs, act)  # seeded latents: it repeats
    assert seeing["action_variance"] == pytest.approx(float(act.var(0).mean()))
    assert seeing["authority"] == pytest.approx(
        seeing["decoded_variance_over_latents"] / seeing["action_variance"]
    )
    assert seeing["authority"] > 1e-3
    with torch.no_grad():  # zero the weights that read the latent (the last inputs)
        cvae.decoder[0].weight[:, 5:] = 0
    blind = latent_authority(cvae, obs, act)
    assert blind["authority"] == pytest.approx(0.0, abs=1e-10)
    # at the box's centre the latent's weights multiply zeros: the same action either way
    assert blind["centre_latent_mse"] == pytest.approx(seeing["centre_latent_mse"])


def test_humanoid_cvae_curves_read_each_folders_lapal_seeds(tmp_path):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from humanoid_cvae import imitation_curves, plot_curves

    header = "env,algo,seed,env_frames,normalized_return\n"
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "curves.csv").write_text(
        header + "H,lapal,0,50,0.2\nH,lapal,0,0,0.1\nH,gail,0,0,0.9\nH,lapal,1,0,0.3\n"
    )
    curves = imitation_curves({"a": tmp_path / "a"})
    assert curves == {("a", 0): [(0, 0.1), (50, 0.2)], ("a", 1): [(0, 0.3)]}
    plot_curves(curves, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000
    with pytest.raises(FileNotFoundError, match=r"curves\.csv not found"):
        imitation_curves({"b": tmp_path / "b"})


DIAGNOSE = [sys.executable, str(ROOT / "benchmarks" / "diagnose.py")]


@pytest.mark.slow  # a benchmark script end to end (30-80 s): python -m pytest -m slow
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
    assert (
        metrics["pairs"] > 0
        and 0 < metrics["reconstruction_mse"] < metrics["action_mse_uniform_latent"]
    )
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


def test_default_job_report_judges_each_variant_against_the_goal(tmp_path):
    """``benchmarks/variants.py report``: final >= 0.9 on 3 seeds, no fall > 0.1 after 0.8."""
    import csv

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from variants import VARIANTS, main

    frames = (0, 10_016, 20_032, 30_016)  # the last evaluation comes just past 30k frames
    seeds = {
        "every16": [[0.5, 0.85, 0.95, 0.93], [0.5, 0.9, 0.92, 0.91], [0.4, 0.7, 0.9, 0.95]],
        "every4": [[0.5, 0.85, 0.7, 0.95], [0.5, 0.9, 0.92, 0.91], [0.4, 0.8, 0.9, 0.95]],
        "gp10": [[0.5, 0.85, 0.95, 0.93]],  # meets the goal on one seed only: "so far"
    }
    assert set(seeds) <= set(VARIANTS)
    for name, curves in seeds.items():
        out = tmp_path / name
        out.mkdir()
        with open(out / "curves.csv", "w", newline="") as f:
            w = csv.DictWriter(
                f, fieldnames=["env", "algo", "seed", "env_frames", "normalized_return"]
            )
            w.writeheader()
            for seed, values in enumerate(curves):
                for fr, v in zip(frames, values, strict=True):
                    w.writerow(
                        {
                            "env": "ArmReach-10",
                            "algo": "lapal",
                            "seed": seed,
                            "env_frames": fr,
                            "normalized_return": v,
                        }
                    )
        with open(out / "results.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["algo", "seed", "wall_s"])
            w.writeheader()
            w.writerows({"algo": "lapal", "seed": s, "wall_s": 200 + s} for s in range(len(curves)))
    main(["report", "--out", str(tmp_path), "--budgets", "10016"])
    rows = {
        r.split(" | ")[0].strip("| "): r
        for r in (tmp_path / "table.md").read_text().splitlines()
        if r.startswith("| ")
    }
    assert rows["every16"].endswith("| yes |")  # every seed ends >= 0.9, no fall after 0.8
    assert rows["every4"].endswith("| no |") and "| 0.150, 0.010, 0.000 |" in rows["every4"]
    assert rows["gp10"].endswith("| so far |")
    assert "| 200-202 |" in rows["every16"]
    assert "| at 10,016 frames |" in (tmp_path / "table.md").read_text()
    assert "| 3 | 0.850, 0.900, 0.700 | 0.930, 0.910, 0.950 |" in rows["every16"]
    assert (tmp_path / "curves.png").stat().st_size > 1000
