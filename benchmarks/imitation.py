"""Imitation benchmark harness: run {LAPAL, task-aware LAPAL, GAIL} on one env, then report.

Usage::

    # runs examples/lapal_sac.py once per (algo, seed); resumable (finished runs are skipped)
    python benchmarks/imitation.py run --env HalfCheetah-v5 --frames 300000 --eval-every 20000 \\
        --seeds 0 1 2 --out benchmarks/mujoco/halfcheetah \\
        demos.path=demos/halfcheetah
    # figure (mean ± std over seeds, expert at 1) and table of normalized return at budgets
    python benchmarks/imitation.py report --out benchmarks/mujoco/halfcheetah --budgets 100000 300000

``--algos`` picks among ``lapal`` (task-agnostic), ``lapal_task_aware`` and ``gail``, and
two oracle references trained on the env's own reward (``sac.env_reward=true``, no
discriminator): ``sac_env_reward`` (SAC on env actions: how far the budget takes an
agent that knows the reward) and ``lapal_env_reward`` (SAC on the frozen CVAE's latent
actions: what the latent action space allows). They are drawn dashed.
``run`` writes ``<out>/runs/<env>__<algo>__<seed>/`` (the example's run folders) and
the tidy ``<out>/results.csv`` (one row per finished run: its ``summary.json``; a run
that ``collector.max_wall_s`` stopped short of its frames is unfinished, and ``run``
resumes it where the command's ``collector.max_wall_s``, which counts the whole run's
wall time, leaves room) and
``<out>/curves.csv`` (one row per evaluation, unfinished runs' included: env, algo, seed, env_frames,
return_mean, return_std, normalized_return). ``report`` rewrites those two CSVs from
``<out>/runs`` where it exists (a run resumed by hand counts), reads them
and writes ``<out>/curves.png`` and ``<out>/table.md``; at each budget a run counts
with its last evaluation at or before the budget, and runs that have not reached
the budget yet are left out of that column (its ``n`` says how many seeds count).
``report --include <folder>`` adds another folder's curves (same env) to the table and
figure, and ``--up-to <frames>`` leaves out later evaluations, so runs made elsewhere
are compared at equal frames.
``compare --out <folder> --against <other> [<other> ...]`` writes ``<out>/compare.md``: per
evaluation, each seed's normalized return here beside the same seed's in the other
folder(s) (several join their curves, e.g. a folder's runs and the kept curves of runs whose
folders are gone: the same algorithm in each, and a seed in two of them is an error; one
algorithm each, or ``--algo``), with this folder's discriminator accuracy on agent /
expert batches where its runs' training logs are present, and each seed's mean over its
evaluations after frame 0 in each folder, up to the earlier of the two last ones.
Extra ``group.key=value`` arguments after ``run``'s options go to ``examples/lapal_sac.py``
(Hydra overrides, e.g. ``discriminator.gradient_penalty=10``).
``scalars --out <folder> [--runs NAME ...]`` writes ``<out>/scalars/<run>.png`` (the
normalized evaluation return above the run's logged training scalars) and
``<out>/scalars/<run>.md`` (per evaluation, each scalar's mean over the values logged
since the previous one); with ``logger.every_frames`` those values are means over the
updates in between, so the table shows what went before a fall.
"""

from __future__ import annotations

import argparse
import bisect
import csv
import json
import shlex
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULT_KEYS = [
    "run",
    "env",
    "algo",
    "seed",
    "env_frames",
    "sac_updates",
    "wall_s",
    "expert_return",
    "random_return",
    "final_return",
    "normalized_return",
    "best_normalized_return",
]


#: The algorithms the harness runs, as options of examples/lapal_sac.py.
ALGO_OPTIONS = {
    "lapal": ["algo=lapal", "mode=task_agnostic"],
    "lapal_task_aware": ["algo=lapal", "mode=task_aware"],
    "gail": ["algo=gail"],
    "sac_env_reward": ["algo=gail", "sac.env_reward=true"],
    "lapal_env_reward": ["algo=lapal", "mode=task_agnostic", "sac.env_reward=true"],
}


def env_overrides(env: str) -> list[str]:
    """``env=<preset>`` where ``examples/configs/env/<env>.yaml`` exists, else the generic preset."""
    if (ROOT / "examples" / "configs" / "env" / f"{env}.yaml").is_file():
        return [f"env={env}"]
    return ["env=gym", f"env.name={env}"]


def example_command(
    env: str, algo: str, seed: int | list[int], out: Path, name: str, args, *extra: str
) -> list[str]:
    """The ``examples/lapal_sac.py`` command of one run (``args``: frames, eval_every, threads, overrides).

    A list of seeds gives one Hydra ``--multirun`` sweep over them; ``name`` may then
    hold ``${seed}``, which each run fills with its own seed.
    """
    if algo not in ALGO_OPTIONS:
        raise ValueError(f"unknown algo {algo!r}; expected one of {sorted(ALGO_OPTIONS)}")
    sweep = isinstance(seed, list)
    seeds = ["--multirun", "seed=" + ",".join(map(str, seed))] if sweep else [f"seed={seed}"]
    return [
        sys.executable,
        str(ROOT / "examples" / "lapal_sac.py"),
        *seeds,
        *env_overrides(env),
        *ALGO_OPTIONS[algo],
        f"collector.total_frames={args.frames}",
        f"eval.every_frames={args.eval_every}",
        f"compute.threads={args.threads}",
        "run.progress=false",
        f"run.dir={out / 'runs'}",
        f"run.name={name}",
        *extra,
        *args.overrides,
    ]


def read_summary(run: Path) -> dict | None:
    """A run folder's ``summary.json`` as a dict, or None where there is none or it is unreadable."""
    try:
        summary = json.loads((run / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if isinstance(summary, dict) else None


def wall_stopped(run: Path, summary: dict | None) -> dict | None:
    """The summary of a run that ``collector.max_wall_s`` stopped short of its frames, else None.

    Such a run wrote a ``summary.json`` (``stopped_by_max_wall_s: true``) but is not finished:
    the harness resumes it and leaves it out of ``results.csv``, like a run without a summary.
    ``summary`` is what :func:`read_summary` gave for the run.
    """
    if summary is None or not summary.get("stopped_by_max_wall_s"):
        return None
    # Only for such a summary: the configs module pulls in torch, which the harness otherwise
    # does without.
    from torchrl_lapal.trainers.configs import flat_config

    try:  # stopped by the clock at its very last evaluation: finished after all
        total = flat_config(json.loads((run / "config.json").read_text()))["total_frames"]
        if int(summary.get("env_frames", 0)) >= int(total):
            return None
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return summary


def max_wall_s(overrides: list[str]) -> float | None:
    """The ``collector.max_wall_s`` a command line's overrides give (the last one), else None."""
    value = None
    for o in overrides:
        key, _, v = o.partition("=")
        if key.lstrip("+~") == "collector.max_wall_s":
            value = None if v.strip().lower() in ("null", "none", "") else float(v)
    return value


def run_state(run: Path) -> tuple[dict | None, dict | None]:
    """``(summary, stopped)`` of a run folder: ``summary`` is its summary where the run
    finished (a summary that the clock did not stop short), else None; ``stopped`` is
    :func:`wall_stopped`'s summary (or None). The summary is read once. A summary that cannot
    be read (cut off mid-write by a crash) counts as none: the run is unfinished, resumed from
    its checkpoint by ``run`` (or started over where there is none) and drawn, not tabulated."""
    summary = read_summary(run)
    stopped = wall_stopped(run, summary)
    return (summary if stopped is None else None), stopped


def finished(run: Path) -> bool:
    """Whether a run folder holds a finished run: a summary, not one stopped by the clock."""
    return run_state(run)[0] is not None


def continue_stopped(run: Path, stopped: dict, overrides: list[str]) -> bool:
    """Whether to resume a run that ``collector.max_wall_s`` stopped short (its summary
    ``stopped``): only where the command's limit, which counts the whole run's wall time,
    leaves room and a checkpoint is there to continue from. Says which, either way."""
    spent = float(stopped.get("total_wall_s", stopped.get("wall_s", 0.0)))
    limit = max_wall_s(overrides)
    where = f"{run.name} was stopped by collector.max_wall_s at {stopped.get('env_frames')} frames"
    if limit is not None and limit <= spent:
        print(
            f"note: {where} after {spent:.0f} s: left as it is; pass a "
            f"collector.max_wall_s above {spent:.0f} to continue it",
            flush=True,
        )
        return False
    if not (run / "checkpoint.pt").is_file():  # e.g. a committed curve: never start over
        print(f"note: {where} and has no checkpoint.pt to continue from: left as it is")
        return False
    print(f"note: {where} after {spent:.0f} s: resuming it", flush=True)
    return True


def launch(out: Path, env: str, algo: str, seed: int, args) -> subprocess.Popen | None:
    name = f"{env}__{algo}__{seed}"
    run = out / "runs" / name
    done, stopped = run_state(run)
    if done is not None or (
        stopped is not None and not continue_stopped(run, stopped, args.overrides)
    ):
        return None
    if (run / "checkpoint.pt").is_file():  # crashed or stopped by the clock: continue
        resume = ["run.resume=true"]
    else:  # crashed before its first checkpoint (or never started): start over
        resume = ["run.overwrite=true"] if run.exists() else []
    cmd = example_command(env, algo, seed, out, name, args, *resume)
    log = open(out / "runs" / f"{name}.log", "a")  # noqa: SIM115 - closed with the process
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)


def renormalized(row: dict) -> str:
    """An eval.csv row's normalized return, from its return and references (6 decimals).

    eval.csv rounds the normalized return to 4 decimals; rounding that again to the
    tables' 3 would be off by one at ties, so it is computed afresh where it can be.
    """
    try:
        ret, expert, rand = (
            float(row[k]) for k in ("return_mean", "expert_return", "random_return")
        )
    except (KeyError, TypeError, ValueError):  # no references: eval.csv's own value
        return row["normalized_return"]
    if expert == rand:
        return row["normalized_return"]
    return f"{(ret - rand) / (expert - rand):.6f}"


#: curves.csv's columns where no run has an eval.csv yet (each run's rows add its eval.csv's).
CURVE_KEYS = ["env", "algo", "seed", "env_frames", "normalized_return", "finished"]


#: The label suffix of an online actor's curve (``eval_online.csv``, beside the averaged
#: actor's ``eval.csv`` in a run with ``sac.actor_average_decay``): ``lapal_online``.
ONLINE = "_online"


def _run_curve(run: Path, env: str, algo: str, seed, finished: bool) -> list[dict]:
    """A run folder's ``eval.csv`` as curves.csv rows (normalized return recomputed), and its
    ``eval_online.csv`` where it has one, as the rows of algo ``<algo>_online``."""
    rows = _curve_rows(run / "eval.csv", env, algo, seed, finished)
    if (run / "eval_online.csv").is_file():
        rows += _curve_rows(run / "eval_online.csv", env, algo + ONLINE, seed, finished)
    return rows


def _curve_rows(path: Path, env: str, algo: str, seed, finished: bool) -> list[dict]:
    with open(path) as f:
        return [
            {
                "env": env,
                "algo": algo,
                "seed": seed,
                **r,
                "normalized_return": renormalized(r),
                "finished": int(finished),
            }
            for r in csv.DictReader(f)
        ]


def _unfinished_label(run: Path, config: dict) -> str:
    """The algorithm label of a run without a summary: its snapshots record it, else config."""
    for meta in ("best_policy.json", "policy.json"):
        try:
            return str(json.loads((run / meta).read_text())["algo"])
        except (OSError, ValueError, KeyError):
            continue
    return str(config.get("algo", ""))


def run_algo(run: Path, default: str) -> str:
    """The algorithm label in a harness run folder's name, else ``default``."""
    parts = run.name.split("__")  # the harness names runs <env>__<algo>__<seed>
    return parts[1] if len(parts) == 3 else default


def write_tidy(out: Path) -> tuple[list[dict], list[dict]]:
    """``results.csv`` and ``curves.csv`` from the runs under ``<out>/runs``.

    A finished run (its ``summary.json``) gives a results row and its curve; an unfinished
    one (an ``eval.csv`` and ``config.json`` but no summary: running, stopped by hand or
    crashed; or a summary of a run ``collector.max_wall_s`` stopped short of its frames)
    gives its curve alone, so it can be drawn and compared up to where it got. A run with
    ``sac.actor_average_decay`` adds its online actor's curve as algo ``<algo>_online``.
    """
    results, curves, unfinished = [], [], []
    runs = {
        p.parent
        for pattern in ("*/summary.json", "*/eval.csv")
        for p in (out / "runs").glob(pattern)
    }
    for run in sorted(runs):
        done, stopped = run_state(run)
        if done is not None:
            row = {**done, "run": run.name}
            # A resumed run's summary has the last session's wall_s and the whole run's total.
            row["wall_s"] = row.get("total_wall_s", row["wall_s"])
            row["algo"] = run_algo(run, row.get("algo", ""))
            results.append(row)
            if not (run / "eval.csv").is_file():  # a summary alone: no curve to draw
                print(f"warning: {run} has a summary.json but no eval.csv", file=sys.stderr)
                continue
            curves += _run_curve(run, row["env"], row["algo"], row["seed"], True)
            continue
        if not (run / "eval.csv").is_file():
            continue
        if stopped is not None:  # its summary says what it ran
            env, seed, algo = (
                stopped["env"],
                stopped["seed"],
                run_algo(run, stopped.get("algo", "")),
            )
            why = "stopped by collector.max_wall_s"
        else:
            try:
                config = json.loads((run / "config.json").read_text())
                env, seed = config["env"]["name"], config["seed"]
            except (OSError, ValueError, KeyError, TypeError) as err:
                print(
                    f"warning: {run} has no readable summary.json and no readable config.json ({err}): "
                    "left out",
                    file=sys.stderr,
                )
                continue
            algo, why = run_algo(run, _unfinished_label(run, config)), "no readable summary.json"
        curve = _run_curve(run, env, algo, seed, False)
        if curve:
            print(
                f"note: {run.name} is unfinished ({why}): its curve up to "
                f"{curve[-1]['env_frames']} frames joins curves.csv, not results.csv",
                file=sys.stderr,
            )
        unfinished += curve
    curves += unfinished  # finished runs' curves first, then those of unfinished runs
    for name, rows, keys in (
        ("results.csv", results, RESULT_KEYS),
        ("curves.csv", curves, list(curves[0]) if curves else CURVE_KEYS),
    ):
        if curves or results:  # results.csv: a header alone where no run has finished yet
            with open(out / name, "w", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
    return results, curves


def cmd_run(args) -> None:
    (args.out / "runs").mkdir(parents=True, exist_ok=True)
    running: list[subprocess.Popen] = []
    t0 = time.time()
    failed = []
    for seed in args.seeds:
        for algo in args.algos:
            while len(running) >= args.jobs:
                failed += [r for r in running if r.poll() not in (None, 0)]
                running = [r for r in running if r.poll() is None]
                time.sleep(2)
            proc = launch(args.out, args.env, algo, seed, args)
            if proc is not None:
                print(
                    f"[{time.time() - t0:7.0f}s] started {args.env} {algo} seed {seed}", flush=True
                )
                running.append(proc)
    for r in running:
        if r.wait() != 0:
            failed.append(r)
    results, _ = write_tidy(args.out)
    print(f"{len(results)} finished runs in {args.out}; {len(failed)} failed (see runs/*.log)")
    if failed:
        sys.exit(1)


def read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: run `benchmarks/imitation.py run` first")
    with open(path) as f:
        return list(csv.DictReader(f))


def _seeds_reaching(
    curves: list[dict], budget: int
) -> dict[tuple[str, str], list[tuple[int, float]]]:
    """Each (algo, seed)'s sorted (frames, normalized return) points, for curves reaching ``budget``."""
    runs: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for c in curves:
        point = (int(c["env_frames"]), float(c["normalized_return"]))
        runs.setdefault((c["algo"], c["seed"]), []).append(point)
    return {
        key: sorted(points, key=lambda p: p[0])
        for key, points in sorted(runs.items())
        if max(f for f, _ in points) >= budget
    }


def at_budget(curves: list[dict], budget: int) -> dict[str, list[float]]:
    """Per algo: each seed's normalized return at its last evaluation <= budget."""
    out: dict[str, list[float]] = {}
    for (algo, _seed), points in _seeds_reaching(curves, budget).items():
        inside = [value for frames, value in points if frames <= budget]
        if inside:
            out.setdefault(algo, []).append(inside[-1])
    return out


def largest_drop(curves: list[dict], budget: int) -> dict[str, list[float]]:
    """Per algo: each seed's largest fall of normalized return below its own running best.

    Over the evaluations after frame 0 and up to ``budget``, for the seeds whose curve
    reaches ``budget``; 0 for a curve that never falls (a monotonic one).
    """
    out: dict[str, list[float]] = {}
    for (algo, _seed), points in _seeds_reaching(curves, budget).items():
        inside = [value for frames, value in points if 0 < frames <= budget]
        if not inside:  # no evaluation to judge between frame 0 and the budget
            continue
        out.setdefault(algo, []).append(_fall_below_running_best(inside))
    return out


def _fall_below_running_best(values: list[float]) -> float:
    """The largest ``best so far - value`` over ``values`` (0 for a non-decreasing list)."""
    best, drop = values[0], 0.0
    for value in values:
        best = max(best, value)
        drop = max(drop, best - value)
    return drop


def drop_after_reaching(
    curves: list[dict], budget: int, level: float = 0.5
) -> dict[str, list[tuple[str, float | None]]]:
    """Per algo: ``(seed, drop)`` for each seed, the stability measure of the report.

    ``drop`` is the largest fall of the seed's normalized return below its running best,
    counted from its first evaluation at or above ``level`` (a fraction of the expert's
    return) up to ``budget``; ``None`` where the seed never reached ``level`` by then.
    A near-monotonic curve has a drop close to 0.
    """
    out: dict[str, list[tuple[str, float | None]]] = {}
    for (algo, seed), points in _seeds_reaching(curves, budget).items():
        inside = [value for frames, value in points if 0 < frames <= budget]
        reached = next((i for i, value in enumerate(inside) if value >= level), None)
        drop = None if reached is None else _fall_below_running_best(inside[reached:])
        out.setdefault(algo, []).append((seed, drop))
    return out


def _per_seed(pairs: list[tuple[str, float | None]]) -> str:
    if not pairs:
        return "-"
    return ", ".join(
        f"seed {seed}: " + ("not reached" if drop is None else f"{drop:.3f}")
        for seed, drop in pairs
    )


def _mean_std(v: list[float]) -> str:
    if len(v) > 1:
        return f"{statistics.mean(v):.3f} ± {statistics.pstdev(v):.3f} (n={len(v)})"
    return f"{v[0]:.3f} (n=1)" if v else "-"  # one seed has no spread to report


def cmd_report(args) -> None:
    if (args.out / "runs").is_dir():  # a run resumed by hand since the last `run` counts too
        write_tidy(args.out)
    curves = read_csv(args.out / "curves.csv")
    results = read_csv(args.out / "results.csv")
    envs = sorted({c["env"] for c in curves})
    included: list[str] = []
    for other in args.include:  # another folder's finished runs, drawn and tabulated beside these
        theirs = read_csv(other / "curves.csv")
        if {c["env"] for c in theirs} != set(envs):
            raise SystemExit(
                f"--include {other} holds {sorted({c['env'] for c in theirs})}, this report {envs}"
            )
        runs = {(c["algo"], c["seed"]) for c in theirs}
        clash = runs & {(c["algo"], c["seed"]) for c in curves}
        if clash:
            raise SystemExit(f"--include {other}: (algo, seed) {sorted(clash)} is here too")
        curves += theirs
        included.append(f"`{other}` ({', '.join(f'{a} seed {s}' for a, s in sorted(runs))})")
    if args.up_to is not None:
        curves = [c for c in curves if int(c["env_frames"]) <= args.up_to]
    algos = report_order({c["algo"] for c in curves})
    budgets = sorted(args.budgets or [max(int(c["env_frames"]) for c in curves)])
    lines = [
        f"Normalized return (expert = 1, random = 0), mean ± std over seeds (n = seeds), "
        f"{', '.join(envs)}.",
        "",
        "| algo | "
        + " | ".join(f"{b:,} frames" for b in budgets)
        + f" | largest drop below the running best, to {budgets[-1]:,} "
        + "| drop after first reaching 0.5, per seed |",
        "|---|" + "---|" * (len(budgets) + 2),
    ]
    for algo in algos:
        cells = [_mean_std(at_budget(curves, b).get(algo, [])) for b in budgets]
        cells.append(_mean_std(largest_drop(curves, budgets[-1]).get(algo, [])))
        cells.append(_per_seed(drop_after_reaching(curves, budgets[-1]).get(algo, [])))
        lines.append(f"| {algo} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Largest drop: the biggest fall of a seed's normalized return below the best it had "
        "reached at an earlier evaluation (after frame 0); 0 for a monotonic curve. "
        "Drop after first reaching 0.5: the same, counted from the seed's first evaluation "
        "at half the expert's return or more (the stability measure: near-monotonic "
        "learning keeps it close to 0); 'not reached' if it never got there.",
    ]
    walls = [float(r["wall_s"]) for r in results]
    if walls:
        lines += [
            "",
            f"Runs: {len(results)}, wall time per run {min(walls):.0f}-{max(walls):.0f} s.",
        ]
    unfinished = sorted({(c["algo"], c["seed"]) for c in curves if c.get("finished", "1") == "0"})
    if unfinished:
        last = {
            key: max(int(c["env_frames"]) for c in curves if (c["algo"], c["seed"]) == key)
            for key in unfinished
        }
        lines += [
            "",
            "Unfinished runs (no summary.json: stopped, crashed or still running; or stopped "
            "by collector.max_wall_s), counted in "
            "the columns they reach: "
            + ", ".join(f"{a} seed {s} (to {frames_label(last[a, s])})" for a, s in unfinished)
            + ".",
        ]
    if included:
        lines += [
            "",
            "Curves included from " + "; ".join(included) + " (wall times in their own tables).",
        ]
    if args.up_to is not None:
        lines += ["", f"Evaluations after {args.up_to:,} frames are left out."]
    lines += ["", "Command: `python benchmarks/imitation.py " + " ".join(sys.argv[1:]) + "`", ""]
    (args.out / "table.md").write_text("\n".join(lines))
    print("\n".join(lines))
    plot(args.out / "curves.png", curves, envs, algos)


def report_order(algos: set[str]) -> list[str]:
    """Report rows and legend order: lapal before gail, each online actor after its own."""
    bases = sorted({a.removesuffix(ONLINE) for a in algos}, reverse=True)
    return [a for b in bases for a in (b, b + ONLINE) if a in algos]


def frames_label(frames: int) -> str:
    """``50000`` -> ``50k``, ``1000000`` -> ``1M``, ``781312`` -> ``781k``.

    >>> [frames_label(f) for f in (0, 150, 50048, 781312, 1000000)]
    ['0', '150', '50k', '781k', '1M']
    """
    if frames >= 1_000_000 and frames % 1_000_000 < 1000:
        return f"{frames // 1_000_000}M"
    return f"{round(frames / 1000)}k" if frames >= 1000 else str(frames)


def _one_algo(
    curves: list[dict], algo: str | None, folder: Path
) -> tuple[str, dict[str, dict[int, float]]]:
    """``algo`` (the folder's only one by default) and, per seed, frames -> normalized return."""
    algos = sorted({c["algo"] for c in curves})
    if algo is None:
        if len(algos) != 1:
            raise SystemExit(f"{folder} holds {algos}: pick one with --algo")
        algo = algos[0]
    seeds: dict[str, dict[int, float]] = {}
    for c in curves:
        if c["algo"] == algo:
            seeds.setdefault(c["seed"], {})[int(c["env_frames"])] = float(c["normalized_return"])
    if not seeds:
        raise SystemExit(f"{folder} has no {algo} runs (it holds {algos})")
    return algo, seeds


def _at_evaluations(run: Path, names: tuple[str, ...], frames: list[int]) -> list[dict[int, float]]:
    """A run's logged discriminator scalars ``discriminator/<name>`` at its evaluation frames.

    At each evaluation the value is the last one logged after the previous evaluation and
    up to this one (with ``logger.every_frames``, the mean over the updates since the
    logger's previous line; without, the last update's value), so the
    column is filled whether or not ``logger.every_frames`` divides the evaluation interval,
    and left empty where nothing was logged in between. Read once per run with
    :func:`torchrl_lapal.viz.read_scalars` (torn last lines and resumed logs handled);
    empty for a name the run did not log as a CSV scalar.
    """
    if not (run / "logs" / "scalars" / "discriminator").is_dir():
        return [{} for _ in names]
    from torchrl_lapal.viz import read_scalars  # torch: imported only for a run with logs

    try:
        scalars = read_scalars(run / "logs")
    except ValueError:  # no rows in them yet
        return [{} for _ in names]
    out, ordered = [], sorted(frames)
    for name in names:
        steps, values = scalars.get(f"discriminator/{name}", ([], []))
        at = {}
        for step, value in zip(steps, values):  # in logged order: the last one wins
            i = bisect.bisect_left(ordered, step)  # the first evaluation at or after it
            if i < len(ordered):
                at[ordered[i]] = value
        out.append(at)
    return out


def cmd_compare(args) -> None:
    for folder in (args.out, *args.against):
        if (folder / "runs").is_dir():  # runs resumed by hand since the last `run` count
            write_tidy(folder)
    here = read_csv(args.out / "curves.csv")
    envs = {c["env"] for c in here}
    if len(envs) != 1:
        raise SystemExit(f"{args.out} holds {sorted(envs)}: one env, the same as --against's")
    algo, mine = _one_algo(here, args.algo, args.out)
    theirs: dict[str, dict[int, float]] = {}
    where: dict[str, Path] = {}  # seed -> the --against folder that holds it
    algos_there = set()
    for folder in args.against:  # several: one folder's runs and another's kept curves
        there = read_csv(folder / "curves.csv")
        if {c["env"] for c in there} != envs:
            raise SystemExit(
                f"{args.out} holds {sorted(envs)}, {folder} {sorted({c['env'] for c in there})}:"
                " one env each, the same"
            )
        algo_there, seeds = _one_algo(there, args.algo, folder)
        algos_there.add(algo_there)
        if len(algos_there) > 1:
            raise SystemExit(
                f"--against folders hold different algorithms {sorted(algos_there)}: "
                "pick one with --algo"
            )
        if clash := sorted(set(theirs) & set(seeds), key=int):
            raise SystemExit(
                f"--against: seed {clash[0]} is in both {where[clash[0]]} and {folder}"
            )
        theirs.update(seeds)
        where.update(dict.fromkeys(seeds, folder))
    seeds = sorted(set(mine) & set(theirs), key=int)
    if not seeds:
        against = ", ".join(str(f) for f in args.against)
        raise SystemExit(f"no seed is in both {args.out} ({sorted(mine)}) and {against}")
    name_here, name_there = args.names
    env = here[0]["env"]
    accuracy = {}  # this folder's discriminator accuracy at evaluation frames, where logged
    for seed in seeds:
        run = args.out / "runs" / f"{env}__{algo}__{seed}"
        agent, expert = _at_evaluations(
            run, ("accuracy_agent", "accuracy_expert"), sorted(mine[seed])
        )
        if agent and expert:
            accuracy[seed] = (agent, expert)
    header = ["frames"]
    for seed in seeds:
        header += [f"seed {seed}, {name_here}", f"seed {seed}, {name_there}"]
    header += [f"D accuracy agent / expert, {name_here}, seed {seed}" for seed in accuracy]
    lines = [
        f"Normalized return (expert = 1, random = 0) per evaluation, {env}: `{args.out}` "
        f"({name_here}) against {' and '.join(f'`{f}`' for f in args.against)} ({name_there}), "
        "the same seeds.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    every = sorted({f for s in seeds for f in (*mine[s], *theirs[s])})
    for frames in every:
        cells = [frames_label(frames)]
        for seed in seeds:
            for curve in (mine[seed], theirs[seed]):
                cells.append(f"{curve[frames]:.3f}" if frames in curve else "")
        for agent, expert in accuracy.values():
            both = frames in agent and frames in expert
            cells.append(f"{agent[frames]:.3f} / {expert[frames]:.3f}" if both else "")
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Mean over each folder's evaluations after frame 0, up to the earlier of the two last ones:",
    ]
    for seed in seeds:
        last = min(max(mine[seed]), max(theirs[seed]))
        a = [v for f, v in mine[seed].items() if 0 < f <= last]
        b = [v for f, v in theirs[seed].items() if 0 < f <= last]
        if a and b:
            lines.append(
                f"- seed {seed}, to {frames_label(last)}: {name_here} {statistics.mean(a):.3f} "
                f"({len(a)} evaluations), {name_there} {statistics.mean(b):.3f} ({len(b)})"
            )
    lines += ["", f"Command: `python benchmarks/imitation.py {shlex.join(sys.argv[1:])}`", ""]
    (args.out / "compare.md").write_text("\n".join(lines))
    print("\n".join(lines))


def seed_segments(by_frames: dict[int, list[float]]) -> tuple[int, list[int], list[int]]:
    """``(n, full, fewer)``: the most seeds at any evaluation, the frames up to the last
    evaluation that has them all, and the frames after it (where some seeds have stopped).

    Between two evaluations that have every seed, one that only some seeds have (a run
    stopped by its wall-time budget evaluates off the grid, and keeps that point when
    resumed) is left out of ``full``: a mean over fewer seeds there would draw a spike.

    >>> seed_segments({10: [0.1, 0.2], 20: [0.3, 0.4], 30: [0.5]})
    (2, [10, 20], [30])
    >>> seed_segments({10: [0.1, 0.2], 15: [0.9], 20: [0.3, 0.4]})
    (2, [10, 20], [])
    """
    xs = sorted(by_frames)
    n = max(len(v) for v in by_frames.values())
    complete = [x for x in xs if len(by_frames[x]) == n]
    first, last = complete[0], complete[-1]
    full = [x for x in xs if x < first or (x <= last and len(by_frames[x]) == n)]
    return n, full, [x for x in xs if x > last]


def plot(path: Path, curves: list[dict], envs: list[str], algos: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=110)
    for algo in algos:
        by_frames: dict[int, list[float]] = {}
        by_seed: dict[str, dict[int, float]] = {}
        for c in curves:
            if c["algo"] == algo:
                frames, value = int(c["env_frames"]), float(c["normalized_return"])
                by_frames.setdefault(frames, []).append(value)
                by_seed.setdefault(str(c.get("seed", "")), {})[frames] = value
        if not by_frames:
            continue
        n, full, fewer = seed_segments(by_frames)
        m = [statistics.mean(by_frames[x]) for x in full]
        s = [statistics.pstdev(by_frames[x]) for x in full]
        style = "--" if algo.endswith("_env_reward") else "-"  # oracle references dashed
        (line,) = ax.plot(full, m, style, label=f"{algo} (n={n})")
        ax.fill_between(
            full, [a - b for a, b in zip(m, s)], [a + b for a, b in zip(m, s)], alpha=0.2
        )
        # Where some seeds have stopped: each remaining seed's own curve, dotted, from the
        # last evaluation every seed has (a mean over a changing set of seeds would jump).
        label = (
            f"{algo} (fewer seeds: n={min(len(by_frames[x]) for x in fewer)})" if fewer else None
        )
        for points in by_seed.values():
            tail = sorted(x for x in points if x >= full[-1])
            if len(tail) > 1:
                ax.plot(tail, [points[x] for x in tail], ":", color=line.get_color(), label=label)
                label = None
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="expert")
    ax.set_title(", ".join(envs))
    ax.set_xlabel("env frames")
    ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1000:.0f}k")
    ax.set_ylabel("normalized return")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def cmd_scalars(args) -> None:
    """Per run: its training scalars under its evaluations (figure), and their means between
    evaluations beside each evaluation's normalized return (table)."""
    from torchrl_lapal.viz import plot_training_scalars, read_scalars

    named = args.runs is not None
    if named:
        runs = [args.out / "runs" / name for name in args.runs]
    else:
        runs = sorted(p.parents[1] for p in (args.out / "runs").glob("*/logs/scalars"))
    written = 0
    for run in runs:
        try:
            scalars = read_scalars(run / "logs")
            evals = read_csv(run / "eval.csv")
            if not evals:
                raise ValueError(f"{run / 'eval.csv'} holds no evaluations")
            png = args.out / "scalars" / f"{run.name}.png"
            png.parent.mkdir(parents=True, exist_ok=True)
            plot_training_scalars(run, png)
        except (OSError, ValueError) as err:
            if named:
                raise SystemExit(f"{run}: {err}") from err
            print(f"note: {run.name} left out: {err}", file=sys.stderr)
            continue
        # Every training scalar (the CVAE's pre-training, evaluations and counters aside).
        shown = [n for n in sorted(scalars) if n.split("/", 1)[0] in ("sac", "discriminator")]
        lines = [
            f"`{run.name}`: the normalized return of each evaluation, then each training "
            "scalar's mean over the values logged after the previous evaluation up to and "
            "including this one (in brackets: how many values; a logged mean whose updates "
            "straddle an evaluation counts in the next row).",
            "",
            "| frames | normalized return | " + " | ".join(shown) + " |",
            "|" + "---|" * (len(shown) + 2),
        ]
        previous = -1.0
        for row in evals:
            frames = float(row["env_frames"])
            norm = row.get("normalized_return")
            cells = [frames_label(int(frames)), f"{float(renormalized(row)):.3f}" if norm else ""]
            for name in shown:
                steps, values = scalars[name]
                window = [v for st, v in zip(steps, values) if previous < st <= frames]
                cells.append(f"{statistics.mean(window):.4g} ({len(window)})" if window else "")
            lines.append("| " + " | ".join(cells) + " |")
            previous = frames
        lines += [
            "",
            f"Figure: `{png.name}`. Command: "
            f"`python benchmarks/imitation.py {shlex.join(sys.argv[1:])}`",
            "",
        ]
        png.with_suffix(".md").write_text("\n".join(lines))
        print(f"wrote {png} and {png.with_suffix('.md')}")
        written += 1
    if not written:
        raise SystemExit(f"no run under {args.out / 'runs'} has CSV training scalars to show")


def parser() -> argparse.ArgumentParser:
    """The command line of ``run``, ``report``, ``compare`` and ``scalars``."""
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the (algo, seed) grid on one env")
    r.add_argument("--env", required=True)
    r.add_argument("--algos", nargs="+", default=["lapal", "gail"], choices=sorted(ALGO_OPTIONS))
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--frames", type=int, required=True, help="env frames per run")
    r.add_argument("--eval-every", type=int, required=True, help="env frames between evaluations")
    r.add_argument("--jobs", type=int, default=1, help="runs at a time")
    r.add_argument("--threads", type=int, default=2, help="torch threads per run")
    r.add_argument("--out", type=Path, required=True)
    r.add_argument(
        "overrides", nargs="*", help="group.key=value overrides for examples/lapal_sac.py"
    )
    q = sub.add_parser("report", help="figure and table of <out>/runs (via its tidy CSVs)")
    q.add_argument("--out", type=Path, required=True)
    q.add_argument("--budgets", type=int, nargs="*", default=None)
    q.add_argument(
        "--include",
        type=Path,
        nargs="*",
        default=[],
        help="other benchmark folders (same env) whose curves.csv joins this table and figure",
    )
    q.add_argument(
        "--up-to", type=int, default=None, help="leave out evaluations after this many frames"
    )
    c = sub.add_parser(
        "compare", help="per-evaluation table of <out> against other folders' same seeds"
    )
    c.add_argument("--out", type=Path, required=True)
    c.add_argument(
        "--against",
        type=Path,
        nargs="+",
        required=True,
        help="the other benchmark folder(s); several join their curves (no seed in two)",
    )
    c.add_argument("--algo", default=None, help="the algorithm to compare (default: the only one)")
    c.add_argument(
        "--names",
        nargs=2,
        default=["here", "there"],
        metavar=("OUT", "AGAINST"),
        help="column names of the two folders",
    )
    t = sub.add_parser(
        "scalars", help="training scalars of runs beside their evaluations (<out>/scalars/)"
    )
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--runs", nargs="+", default=None, help="run folder names (default: all)")
    return p


def main(argv=None) -> None:
    args = parser().parse_args(argv)
    commands = {
        "run": cmd_run,
        "report": cmd_report,
        "compare": cmd_compare,
        "scalars": cmd_scalars,
    }
    commands[args.command](args)


if __name__ == "__main__":
    main()
