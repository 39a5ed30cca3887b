"""Collection on Ray vs the local collector, side by side in one run: start-up, env frames/s, memory.

Usage::

    python benchmarks/ray_collection.py                         # ArmReach-10 and Door-Panda-v0
    python benchmarks/ray_collection.py --envs ArmReach-10 --frames 2048 --no-job   # quicker
    python benchmarks/ray_collection.py --quick                 # seconds-scale smoke test

Two sections, written under ``--out`` (default ``benchmarks/ray_collection``):

* ``collection.csv``: for each env, the local ``Collector`` and TorchRL's ``RayCollector``
  with 1 and 2 workers (``collector.backend=ray``), each stepping ``--num-envs`` envs behind
  a ``LatentActionTransform`` (an untrained CVAE of the env's sizes) with a latent SAC
  actor, ``--frames-per-batch`` frames per batch, nothing learning. Per setup: start-up
  (construction, the Ray runtime and the workers included, until the first batch), env
  frames/s over the next ``--frames`` frames (until the last batch arrives), and the
  resident memory of this process and all its descendants (the Ray runtime and workers)
  when the first batch arrives (a sum of RSS, which counts shared pages once per process).
* ``job.csv``: ``examples/lapal_sac.py`` (task-agnostic LAPAL, ArmReach-10, ``--job-frames``
  frames, 8 envs) with the local collector and with 2 Ray workers of 4 envs: the whole
  job's wall time and
  its training loop's (``train_wall_s``), i.e. whether moving collection to workers pays
  when the learner shares the machine.

``table.md`` puts both side by side. Each setup runs in a fresh Python process (so its
memory holds nothing of the others), each Ray setup with its own local runtime.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from torchrl_lapal.envs import LatentActionTransform, make_base_env
from torchrl_lapal.modules import ActionCVAE
from torchrl_lapal.modules.sac import make_sac_actor
from torchrl_lapal.trainers import make_collector
from torchrl_lapal.trainers.distributed import (
    EnvFactory,
    RayOptions,
    make_ray_collector,
    worker_seeds,
)

ROOT = Path(__file__).resolve().parents[1]


def tree_rss_mib(pid: int | None = None) -> float:
    """Resident memory (MiB) of ``pid`` (default: this process) and all its descendants."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/status") as f:
                fields = dict(line.split(":", 1) for line in f if ":" in line)
        except OSError:  # gone meanwhile
            continue
        p = int(entry)
        children.setdefault(int(fields["PPid"]), []).append(p)
        rss[p] = int(fields.get("VmRSS", "0 kB").split()[0])
    total, todo = 0, [pid or os.getpid()]
    while todo:
        p = todo.pop()
        total += rss.get(p, 0)
        todo.extend(children.get(p, []))
    return total / 1024


def latent_parts(env_name: str, seed: int = 0):
    """An untrained CVAE's transform and a latent actor of ``env_name``'s sizes."""
    torch.manual_seed(seed)
    env = make_base_env(env_name, num_envs=1, seed=seed)
    spec = env.action_spec[(0,) * (env.action_spec.ndim - 1)]
    obs_dim = env.observation_spec["observation"].shape[-1]
    cvae = ActionCVAE(
        obs_dim,
        spec.shape[-1],
        latent_dim=4,
        action_low=spec.space.low.reshape(-1)[: spec.shape[-1]],
        action_high=spec.space.high.reshape(-1)[: spec.shape[-1]],
    ).eval()
    cvae.requires_grad_(False)
    transform = LatentActionTransform(cvae)
    actor = make_sac_actor(obs_dim, transform.transform_action_spec(spec.clone()))
    env.close()
    return transform, actor


def time_collection(env_name: str, setup: str, args) -> dict:
    """One setup's start-up, frames/s and memory."""
    transform, actor = latent_parts(env_name)
    total = args.frames + args.frames_per_batch  # the first batch ends the start-up
    budget = {
        "frames": 0,
        "total_frames": total,
        "frames_per_batch": args.frames_per_batch,
        "init_random_frames": 0,
        "resumed": False,
    }
    t0 = time.perf_counter()
    if setup == "local":
        env = make_base_env(env_name, num_envs=args.num_envs, seed=0)
        from torchrl.envs import TransformedEnv

        collector = make_collector(TransformedEnv(env, transform), actor, **budget)
    else:
        workers = int(setup.split("_")[1])
        factories = [
            EnvFactory(env_name, num_envs=args.num_envs, seed=s, transform=transform)
            for s in worker_seeds(0, workers)
        ]
        options = RayOptions(workers=workers, worker_memory_gb=1.0, object_store_gb=0.25)
        collector = make_ray_collector(factories, actor, **budget, options=options)
    assert collector is not None
    frames, t_first, t_last, memory, startup = 0, None, None, 0.0, 0.0
    for batch in collector:
        if t_first is None:  # every worker is up: the memory now, then the clock starts
            startup = time.perf_counter() - t0
            memory = tree_rss_mib()
            t_first = time.perf_counter()
        else:
            frames += batch.numel()
            t_last = time.perf_counter()  # the last batch in, before the collector winds down
    collector.shutdown()
    assert t_first is not None and t_last is not None
    return {
        "env": env_name,
        "setup": setup,
        "num_envs_per_collector": args.num_envs,
        "frames_per_batch": args.frames_per_batch,
        "startup_s": round(startup, 2),
        "frames": frames,
        "frames_per_s": round(frames / (t_last - t_first), 1),
        "rss_mib": round(memory),
    }


def run_single(env_name: str, setup: str, args) -> dict:
    """:func:`time_collection` in a fresh Python process (nothing left from other setups)."""
    cmd = [
        sys.executable,
        __file__,
        "--single",
        env_name,
        setup,
        f"--num-envs={args.num_envs}",
        f"--frames-per-batch={args.frames_per_batch}",
        f"--frames={args.frames}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{env_name} {setup} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_job(backend: str, args) -> dict:
    """``examples/lapal_sac.py`` on ArmReach-10 with ``--job-frames`` frames and one backend."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [
            sys.executable,
            str(ROOT / "examples" / "lapal_sac.py"),
            "env=ArmReach-10",
            f"collector.total_frames={args.job_frames}",
            f"eval.every_frames={args.job_frames}",
            "run.progress=false",
            f"run.dir={tmp}",
            "run.name=job",
            f"collector.backend={backend}",
            # The same 8 envs in all: 2 workers x 4 envs.
            *(["collector.ray_workers=2", "collector.num_envs=4"] if backend == "ray" else []),
        ]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{backend} job failed:\n{proc.stderr[-3000:]}")
        summary = json.loads((Path(tmp) / "job" / "summary.json").read_text())
    return {
        "backend": summary["collector"],
        "env_frames": summary["env_frames"],
        "sac_updates": summary["sac_updates"],
        "wall_s": round(wall, 1),
        "train_wall_s": summary["train_wall_s"],
        "normalized_return": round(summary["normalized_return"], 3),
    }


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def table(collection: list[dict], jobs: list[dict], args) -> str:
    lines = [
        "# Collection on Ray vs the local collector",
        "",
        f"Machine: {os.cpu_count()} CPU cores, torch {torch.__version__}, "
        f"{torch.get_num_threads()} torch threads in the learner process.",
        "",
        "## Collection only",
        "",
        f"{args.num_envs} envs per collector, {args.frames_per_batch} frames per batch, "
        f"{args.frames} frames timed after the first batch; a latent SAC actor behind a "
        "LatentActionTransform, nothing learning.",
        "",
        "| env | setup | start-up (s) | env frames/s | RSS, process tree (MiB) |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['env']} | {r['setup']} | {r['startup_s']} | {r['frames_per_s']} | {r['rss_mib']} |"
        for r in collection
    ]
    if jobs:
        lines += [
            "",
            "## The default job (task-agnostic LAPAL, ArmReach-10)",
            "",
            f"`python examples/lapal_sac.py collector.total_frames={args.job_frames}` with each backend.",
            "",
            "| collector | env frames | SAC updates | wall (s) | training loop (s) | normalized return |",
            "|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {j['backend']} | {j['env_frames']} | {j['sac_updates']} | {j['wall_s']} | "
            f"{j['train_wall_s']} | {j['normalized_return']} |"
            for j in jobs
        ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=["ArmReach-10", "Door-Panda-v0"])
    parser.add_argument("--setups", nargs="+", default=["local", "ray_1", "ray_2"])
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--frames-per-batch", type=int, default=256)
    parser.add_argument("--frames", type=int, default=8192, help="timed frames per setup")
    parser.add_argument("--job-frames", type=int, default=6000)
    parser.add_argument(
        "--no-job", action="store_true", help="skip the job section (the table keeps job.csv)"
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument(
        "--single", nargs=2, metavar=("ENV", "SETUP"), help="time one setup in this process"
    )
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "ray_collection")
    args = parser.parse_args()
    if args.quick:
        args.envs, args.frames, args.frames_per_batch = ["ArmReach-3"], 256, 64
        args.num_envs, args.no_job = 2, True
    if args.single:  # one setup in this fresh process: its row on stdout's last line
        print(json.dumps(time_collection(*args.single, args)), flush=True)
        return
    args.out.mkdir(parents=True, exist_ok=True)
    collection = []
    for env_name in args.envs:
        for setup in args.setups:
            row = run_single(env_name, setup, args)
            print(json.dumps(row), flush=True)
            collection.append(row)
    write_csv(args.out / "collection.csv", collection)
    jobs = []
    if not args.no_job:
        for backend in ("local", "ray"):
            row = run_job(backend, args)
            print(json.dumps(row), flush=True)
            jobs.append(row)
        write_csv(args.out / "job.csv", jobs)
    elif (args.out / "job.csv").is_file() and not args.quick:  # the table keeps the last job rows
        with open(args.out / "job.csv") as f:
            jobs = list(csv.DictReader(f))
    (args.out / "table.md").write_text(table(collection, jobs, args))
    print(table(collection, jobs, args))


if __name__ == "__main__":
    main()
