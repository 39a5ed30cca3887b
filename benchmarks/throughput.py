"""Training throughput, side by side in one run: SAC updates/s, training-loop env frames/s, collection.

Usage::

    python benchmarks/throughput.py                      # everything (~15 min on 2 CPU cores)
    python benchmarks/throughput.py --sections updates   # update rates only
    python benchmarks/throughput.py --quick              # tiny sizes, seconds (a smoke test)

Three sections, each written as a CSV under ``--out`` (default ``benchmarks/throughput``)
and summarised in ``table.md``:

* ``updates``: optimisation steps per second on random data at HalfCheetah-v5 (17 obs,
  6 act) and Humanoid-v5 (348, 17) dimensions, batch 256, 256x256 actor and critics
  (Stable-Baselines3's defaults), 50k stored transitions. Configurations, timed in
  turn within each repeat (round robin), median over repeats:

  - ``torchrl_sac``: TorchRL ``SACLoss`` + ``TensorDictReplayBuffer.sample`` + Adam +
    ``SoftUpdate``, eager (the plain TorchRL loop);
  - ``fast_sac_eager`` / ``fast_sac``: our ``FastSACLoss`` step, eager / compiled;
  - ``lapal``: the task-agnostic LAPAL step of ``examples/lapal_sac.py``: direct storage
    sampling, discriminator reward of the cached latent computed inside the compiled SAC
    step, and discriminator updates at the paper's schedule (one per 256 env frames,
    with 8 envs and one SAC update per vector step: one per 32 SAC updates), each one
    compiled function too (``AdversarialRewardUpdater(compile=True)``);
  - ``lapal_eager``: the same, eager, discriminator updates included (what runs where
    ``torch.compile`` is unavailable);
  - ``lapal_pywrapper``: the same, compiled with Inductor's Python wrapper instead of
    the C++ one (``cpp_wrapper=False`` for the SAC step and the discriminator update;
    the library's CPU default is the C++ wrapper);
  - ``gail``: the same GAIL step (critic and discriminator on the env action);
  - ``sb3``: Stable-Baselines3 ``SAC.train`` on its own replay buffer (if installed:
    ``pip install -e ".[bench]"``).

* ``loop``: env frames/s of whole training loops on the real MuJoCo env in the
  authors' regime (8 envs, one SAC update per vector step; ours collect 64 frames and
  then run 8 updates), after the buffer holds 1024 frames: ours (``torchrl_sac``,
  ``lapal``, ``gail``) and SB3's ``SAC.learn`` on 8 ``DummyVecEnv`` envs.

* ``collection``: env frames/s of 8 envs (each of ``--envs``) stepped by a SAC actor,
  TorchRL ``SerialEnv`` / ``ParallelEnv``, gymnasium ``SyncVectorEnv`` /
  ``AsyncVectorEnv`` behind ``GymWrapper``, a ``MultiSyncCollector`` of two
  ``SerialEnv(4)`` workers, and ``make_base_env`` (what the examples run: the
  ``SyncVectorEnv`` with the sub-envs' info dicts dropped).
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import platform
import warnings

os.environ.setdefault("RL_WARNINGS", "False")  # before torchrl is imported
warnings.filterwarnings("ignore", category=FutureWarning)
warnings.filterwarnings("ignore", message=".*target network updater.*")
warnings.filterwarnings("ignore", message=".*Nested TransformedEnvs.*")
import contextlib
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector, MultiSyncCollector
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import DoubleToFloat, GymEnv, GymWrapper, ParallelEnv, SerialEnv, TransformedEnv
from torchrl.objectives import SACLoss

from torchrl_lapal import LatentActionTransform
from torchrl_lapal.data import TRANSITION_KEYS, UniformStorageSampler
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.objectives import FastSACLoss
from torchrl_lapal.trainers import ImitationStep, SACUpdater, build_imitation, get_algorithm
from torchrl_lapal.utils import MATMUL_PRECISIONS, set_matmul_precision

DIMS = {"HalfCheetah-v5": (17, 6), "Humanoid-v5": (348, 17)}
UPDATE_CONFIGS = (
    "torchrl_sac",
    "fast_sac_eager",
    "fast_sac",
    "lapal",
    "lapal_eager",
    "lapal_pywrapper",
    "gail",
    "sb3",
)
LATENT_DIM = 4
NUM_ENVS = 8
DISC_EVERY_FRAMES = 256  # env frames per discriminator update (the authors' schedule)
WARM_FRAMES = [1024]  # frames stored before a loop's clock starts (--quick lowers it)
RUN: dict = {"device": torch.device("cpu"), "compile_mode": None}  # set from the command line
STORED_KEYS = list(TRANSITION_KEYS)


def has_sb3() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


# ---- building the steps ---------------------------------------------------------------------


def make_loss(obs_dim: int, act_dim: int, fast: bool, cells: tuple[int, ...]) -> SACLoss:
    device = RUN["device"]
    spec = Bounded(-1.0, 1.0, shape=(act_dim,), device=device)
    actor = make_sac_actor(obs_dim, spec, num_cells=cells).to(device)
    critic = make_sac_critic(obs_dim, act_dim, num_cells=cells).to(device)
    loss = (FastSACLoss if fast else SACLoss)(actor, critic, num_qvalue_nets=2, action_spec=spec)
    loss.make_value_estimator(gamma=0.99)
    return loss


def random_transitions(n: int, obs_dim: int, act_dim: int, env_act_dim: int | None) -> TensorDict:
    data = TensorDict(
        {
            "observation": torch.randn(n, obs_dim),
            "action": torch.rand(n, act_dim) * 2 - 1,
            ("next", "observation"): torch.randn(n, obs_dim),
            ("next", "reward"): torch.randn(n, 1),
            ("next", "done"): torch.zeros(n, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(n, 1, dtype=torch.bool),
        },
        batch_size=[n],
    )
    if env_act_dim is not None:  # LAPAL: the policy's action is the latent; keep the env action
        data["next", "env_action"] = torch.rand(n, env_act_dim) * 2 - 1
    return data.to(RUN["device"])


def imitation_step(
    algo: str,
    obs_dim: int,
    act_dim: int,
    *,
    compile: bool,
    cells: tuple[int, ...],
    buffer_data: TensorDict | None,
    demos_n: int = 4096,
    cpp_wrapper: bool | None = None,
    compile_discriminator: bool | None = None,
) -> tuple[ImitationStep, TensorDictReplayBuffer, Callable]:
    """The LAPAL/GAIL step as :func:`~torchrl_lapal.trainers.build_imitation` builds it,
    on the paper's schedule (discriminator lr 3e-5, one update per 256 frames), with
    random demonstrations and an untrained CVAE (speed does not depend on the weights).

    ``compile_discriminator=False`` runs the discriminator update eagerly beside a
    compiled SAC step (default: as ``compile``).
    """
    demos = TensorDict(
        observation=torch.randn(demos_n, obs_dim),
        action=torch.rand(demos_n, act_dim) * 2 - 1,
        batch_size=[demos_n],
    )
    run = build_imitation(
        get_algorithm(algo),
        demos,
        Bounded(-1.0, 1.0, shape=(act_dim,), device=RUN["device"]),
        latent_dim=LATENT_DIM,
        cvae_iterations=0,
        actor_cells=cells,
        critic_cells=cells,
        disc_lr=3e-5,
        disc_every_frames=DISC_EVERY_FRAMES,
        compile=compile,
        compile_discriminator=compile_discriminator,
        compile_mode=RUN["compile_mode"],
        cpp_wrapper=cpp_wrapper,
        device=RUN["device"],
        progress=False,
    )
    if buffer_data is not None:
        run.store(buffer_data)
    return run.step, run.replay, run.store


def sb3_model(obs_dim: int, act_dim: int, cells: tuple[int, ...], env=None):
    import gymnasium as gym
    import numpy as np
    from gymnasium import spaces
    from stable_baselines3 import SAC

    if env is None:

        class Dummy(gym.Env):
            observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
            action_space = spaces.Box(-1, 1, (act_dim,), np.float32)

            def reset(self, seed=None, options=None):
                return np.zeros(obs_dim, np.float32), {}

            def step(self, action):
                return np.zeros(obs_dim, np.float32), 0.0, False, False, {}

        env = Dummy()
    return SAC(
        "MlpPolicy",
        env,
        batch_size=256,
        learning_starts=WARM_FRAMES[0],
        policy_kwargs={"net_arch": list(cells)},
        device=str(RUN["device"]),
        verbose=0,
        seed=0,
    )


def update_fn(
    name: str, obs_dim: int, act_dim: int, cells, stored: int, compile: bool = True
) -> Callable[[int], None]:
    """A closure running ``n`` updates of configuration ``name``."""
    if name == "sb3":
        import numpy as np

        model = sb3_model(obs_dim, act_dim, cells)
        rb = model.replay_buffer
        rng = np.random.default_rng(0)
        obs = rng.standard_normal((stored, 1, obs_dim)).astype(np.float32)
        for i in range(stored):
            rb.add(
                obs[i], obs[i - 1], rng.uniform(-1, 1, (1, act_dim)), np.zeros(1), np.zeros(1), [{}]
            )
        model._setup_learn(10**9)

        def run_sb3(n: int) -> None:
            model.train(gradient_steps=n, batch_size=256)

        return run_sb3
    if name == "torchrl_sac" or name.startswith("fast_sac"):
        loss = make_loss(obs_dim, act_dim, fast=name != "torchrl_sac", cells=cells)
        step = SACUpdater(
            loss, compile=compile and name == "fast_sac", compile_mode=RUN["compile_mode"]
        )
        replay = TensorDictReplayBuffer(
            storage=LazyTensorStorage(1_000_000, device=RUN["device"]), batch_size=256
        )
        replay.extend(random_transitions(stored, obs_dim, act_dim, None))
        sample = (
            replay.sample if name == "torchrl_sac" else UniformStorageSampler(replay, 256).sample
        )

        def run_sac(n: int) -> None:
            for _ in range(n):
                step(sample())

        return run_sac
    algo = name.removesuffix("_eager").removesuffix("_pywrapper")
    data = random_transitions(
        stored,
        obs_dim,
        LATENT_DIM if algo == "lapal" else act_dim,
        act_dim if algo == "lapal" else None,
    )
    step, _, _ = imitation_step(
        algo,
        obs_dim,
        act_dim,
        compile=compile and not name.endswith("_eager"),
        cells=cells,
        buffer_data=data,
        cpp_wrapper=False if name.endswith("_pywrapper") else None,
    )
    return on_schedule(step)


def on_schedule(step: ImitationStep) -> Callable[[int], None]:
    """A closure running ``n`` calls of ``step``, one per vector step of ``NUM_ENVS`` envs.

    Its frame count starts one vector step short of the first discriminator update,
    so that any warm-up of a call or more runs (and compiles) a discriminator update
    too, and then goes on at one per ``DISC_EVERY_FRAMES / NUM_ENVS`` calls.
    """
    frames = [DISC_EVERY_FRAMES - NUM_ENVS]

    def run(n: int) -> None:
        for _ in range(n):
            frames[0] += NUM_ENVS
            step(frames[0])

    return run


def timed_name(config: str, precision: str) -> str:
    """``config`` under full float32 products, ``config@precision`` otherwise."""
    return config if precision == "ieee" else f"{config}@{precision}"


def bench_updates(args) -> list[dict]:
    rows = []
    configs = [c for c in args.configs if c != "sb3" or has_sb3()]
    if not has_sb3():
        print("stable-baselines3 not installed: skipping sb3 (pip install -e '.[bench]')")
    # Each config is timed under full float32 products ("ieee") and, for the configs in
    # --precision-configs, under each other --precisions entry (key "<config>@<precision>"),
    # all built once and timed in the same round robin.
    timed = [(name, "ieee") for name in configs]
    timed += [
        (name, p)
        for p in args.precisions
        if p != "ieee"
        for name in configs
        if name in args.precision_configs
    ]
    for env_id in args.envs:
        obs_dim, act_dim = DIMS[env_id]
        fns = {}
        for name in configs:
            t0 = time.perf_counter()
            fns[name] = update_fn(
                name, obs_dim, act_dim, tuple(args.cells), args.stored, not args.no_compile
            )
            fns[name](args.warmup)  # compile, allocate, fill caches
            print(f"[{env_id}] {name}: built and warmed up in {time.perf_counter() - t0:.1f} s")
        rates: dict[tuple[str, str], list[float]] = {key: [] for key in timed}
        for r in range(args.repeats):
            for name, precision in timed:
                with set_matmul_precision(precision):
                    t0 = time.perf_counter()
                    fns[name](args.updates)
                    rates[(name, precision)].append(args.updates / (time.perf_counter() - t0))
            print(
                f"[{env_id}] repeat {r + 1}/{args.repeats}: "
                + ", ".join(f"{timed_name(*k)} {v[-1]:.0f}" for k, v in rates.items())
            )
        for (name, precision), values in rates.items():
            rows.append(
                {
                    "env_dims": env_id,
                    "obs_dim": obs_dim,
                    "act_dim": act_dim,
                    "config": timed_name(name, precision),
                    "matmul_precision": precision,
                    "updates_per_s_median": round(statistics.median(values), 1),
                    "updates_per_s_min": round(min(values), 1),
                    "updates_per_s_max": round(max(values), 1),
                    "repeats": len(values),
                    "updates_per_repeat": args.updates,
                    "updates_per_s_each_repeat": " ".join(f"{v:.1f}" for v in values),
                }
            )
    return rows


# ---- whole training loops on the real env ---------------------------------------------------


def bench_loop(args) -> list[dict]:
    rows = []
    configs = ["torchrl_sac", "lapal", "gail"] + (["sb3"] if has_sb3() else [])
    for env_id in args.envs:
        obs_dim, act_dim = DIMS[env_id]
        for name in configs:
            fps = loop_fps(
                name,
                env_id,
                obs_dim,
                act_dim,
                tuple(args.cells),
                args.loop_frames,
                compile=not args.no_compile,
            )
            print(f"[{env_id}] loop {name}: {fps:.0f} env frames/s")
            rows.append(
                {
                    "env": env_id,
                    "config": name,
                    "env_frames_per_s": round(fps, 1),
                    "timed_frames": args.loop_frames,
                    "num_envs": NUM_ENVS,
                    "updates_per_frame": 1 / NUM_ENVS,
                }
            )
    return rows


def loop_fps(
    name: str, env_id: str, obs_dim: int, act_dim: int, cells, frames: int, compile: bool = True
) -> float:
    warm = WARM_FRAMES[0]
    if name == "sb3":
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env

        class Clock(BaseCallback):
            start: float | None = None

            def _on_step(self) -> bool:
                if self.start is None and self.num_timesteps >= warm + 256:
                    self.start, self.frames0 = time.perf_counter(), self.num_timesteps
                return True

        env = make_vec_env(env_id, n_envs=NUM_ENVS, seed=0)
        model = sb3_model(obs_dim, act_dim, cells, env=env)
        clock = Clock()
        model.learn(total_timesteps=warm + 256 + frames, callback=clock)
        elapsed = time.perf_counter() - clock.start
        env.close()
        return (model.num_timesteps - clock.frames0) / elapsed
    base = make_base_env(env_id, num_envs=NUM_ENVS, seed=0, device=RUN["device"])
    if name == "torchrl_sac":
        loss = make_loss(obs_dim, act_dim, fast=False, cells=cells)
        sac_step = SACUpdater(loss)
        replay = TensorDictReplayBuffer(
            storage=LazyTensorStorage(1_000_000, device=RUN["device"]), batch_size=256
        )
        step = ImitationStep(sac_step, replay.sample)
        env = base

        def store(data):
            replay.extend(data.select(*STORED_KEYS))

    else:
        step, replay, store = imitation_step(
            name, obs_dim, act_dim, compile=compile, cells=cells, buffer_data=None
        )
        loss = step.sac_step.loss
        env = base
        if name == "lapal":  # the policy acts in the latent space; the decoder maps to the env
            env = TransformedEnv(base, LatentActionTransform(step.adversarial.encode.cvae))
    # the loss's actor shares its parameters with the module the collector runs
    collector = Collector(
        env,
        loss.actor_network,
        frames_per_batch=64,
        total_frames=-1,
        init_random_frames=warm,
        device=RUN["device"],
    )
    collected, start, timed0 = 0, None, 0
    for data in collector:
        data = data.reshape(-1)
        store(data)
        collected += data.numel()
        if collected >= warm:
            for _ in range(data.numel() // NUM_ENVS):
                step(collected)
        if start is None and collected >= warm + 256:  # compiled and warm
            start, timed0 = time.perf_counter(), collected
        elif start is not None and collected - timed0 >= frames:
            break
    elapsed = time.perf_counter() - start
    collector.shutdown()
    return (collected - timed0) / elapsed


# ---- collection ----------------------------------------------------------------------------


def bench_collection(args) -> list[dict]:
    rows = []
    for env_id in args.envs:
        rows += bench_collection_env(env_id, args)
    return rows


def bench_collection_env(env_id: str, args) -> list[dict]:
    """Env frames/s of each way to step 8 ``env_id`` envs with a SAC actor."""
    import gymnasium as gym

    obs_dim, act_dim = DIMS[env_id]
    spec = Bounded(-1.0, 1.0, shape=(act_dim,))

    def one():
        return TransformedEnv(GymEnv(env_id), DoubleToFloat())

    def vector(kind):
        make = [lambda: gym.make(env_id)] * NUM_ENVS
        mode = gym.vector.AutoresetMode.SAME_STEP  # the reset mode TorchRL's wrapper accepts
        cls = gym.vector.SyncVectorEnv if kind == "sync" else gym.vector.AsyncVectorEnv
        vec = cls(make, autoreset_mode=mode)
        return TransformedEnv(GymWrapper(vec), DoubleToFloat())

    makers = {
        "SerialEnv(8)": lambda: SerialEnv(NUM_ENVS, one),
        "ParallelEnv(8)": lambda: ParallelEnv(NUM_ENVS, one),
        "gymnasium SyncVectorEnv(8)": lambda: vector("sync"),
        "gymnasium AsyncVectorEnv(8)": lambda: vector("async"),
        "MultiSyncCollector(2 x SerialEnv(4))": None,
        # what the examples run: SyncVectorEnv(8) without the sub-envs' info dicts
        "make_base_env(8) (SyncVectorEnv, info dropped)": lambda: make_base_env(
            env_id, num_envs=NUM_ENVS
        ),
    }
    rows = []
    for name, make in makers.items():
        actor = make_sac_actor(obs_dim, spec, num_cells=tuple(args.cells))
        t0 = time.perf_counter()
        if make is None:
            collector = MultiSyncCollector(
                [lambda: SerialEnv(NUM_ENVS // 2, one)] * 2,
                actor,
                frames_per_batch=64,
                total_frames=-1,
            )
        else:
            collector = Collector(make(), actor, frames_per_batch=64, total_frames=-1)
        startup = time.perf_counter() - t0
        collected, start = 0, None
        for data in collector:
            collected += data.numel()
            if start is None:
                start, collected = time.perf_counter(), 0
            elif collected >= args.collect_frames:
                break
        fps = collected / (time.perf_counter() - start)
        collector.shutdown()
        print(f"[collection {env_id}] {name}: {fps:.0f} env frames/s (start-up {startup:.1f} s)")
        rows.append(
            {
                "env": env_id,
                "method": name,
                "env_frames_per_s": round(fps, 1),
                "startup_s": round(startup, 2),
                "timed_frames": collected,
            }
        )
    return rows


# ---- output ---------------------------------------------------------------------------------


def write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        return
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with path.open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:  # numbers back to numbers
        for key, value in row.items():
            with contextlib.suppress(TypeError, ValueError):
                row[key] = float(value)
    return rows


def markdown(update_rows, loop_rows, collection_rows, machine: str, args) -> str:
    lines = [f"# Training throughput\n\nMachine: {machine}. Command: `{' '.join(sys.argv)}`.\n"]
    if update_rows:
        lines.append(
            f"## SAC updates/s (batch 256, {'x'.join(map(str, args.cells))} actor and critics, "
            f"median of {args.repeats} x {args.updates} updates, round robin)\n\n"
            "`<config>@bf16`: the same built step timed with float32 matrix products run by "
            "oneDNN on bfloat16-rounded inputs (float32 accumulation; `compute.matmul_precision=bf16`); "
            "every other row uses full float32 products.\n"
        )
        envs = list(dict.fromkeys(r["env_dims"] for r in update_rows))
        rate = {(r["env_dims"], r["config"]): r["updates_per_s_median"] for r in update_rows}
        header = "| config | " + " | ".join(f"{e} dims" for e in envs) + " |"
        lines += [header, "|---" * (len(envs) + 1) + "|"]
        for config in dict.fromkeys(r["config"] for r in update_rows):
            cells = []
            for e in envs:
                v = rate.get((e, config))
                ratio = []
                if (e, "sb3") in rate and v is not None:
                    ratio.append(f"{v / rate[(e, 'sb3')]:.2f}x SB3")
                same = "sb3@" + config.split("@")[1] if "@" in config else None
                if same and (e, same) in rate and v is not None and config != same:
                    ratio.append(f"{v / rate[(e, same)]:.2f}x {same.replace('sb3', 'SB3')}")
                if v is not None and (e, "torchrl_sac") in rate:
                    ratio.append(f"{v / rate[(e, 'torchrl_sac')]:.2f}x TorchRL")
                cells.append(f"{v:.0f} ({', '.join(ratio)})" if v is not None else "-")
            lines.append(f"| `{config}` | " + " | ".join(cells) + " |")
        each = {
            (r["env_dims"], r["config"]): [float(v) for v in r["updates_per_s_each_repeat"].split()]
            for r in update_rows
        }
        precisions = list(dict.fromkeys(r.get("matmul_precision") or "ieee" for r in update_rows))
        for e in envs:
            pairs = [(timed_name("lapal", p), "sb3") for p in precisions]
            pairs += [(timed_name("lapal", p), f"sb3@{p}") for p in precisions if p != "ieee"]
            for ours, theirs in pairs:
                if (e, ours) not in each or (e, theirs) not in each:
                    continue
                ratios = [a / b for a, b in zip(each[(e, ours)], each[(e, theirs)], strict=True)]
                lines.append(
                    f"\n{e} dims: `{ours}` / `{theirs}` ratio of each repeat's neighbouring "
                    "timings: "
                    + ", ".join(f"{x:.2f}" for x in ratios)
                    + f" (median {statistics.median(ratios):.2f})."
                )
            if (e, "lapal") in rate and (e, "fast_sac") in rate:
                overhead = rate[(e, "fast_sac")] / rate[(e, "lapal")] - 1
                lines.append(
                    f"\n{e} dims: relabelling + amortised discriminator add "
                    f"{100 * overhead:.1f}% to the compiled SAC update (`lapal` vs `fast_sac`)."
                )
            if (e, "lapal") in rate and (e, "gail") in rate:
                faster = rate[(e, "lapal")] / rate[(e, "gail")]
                lines.append(f"{e} dims: LAPAL/GAIL updates/s = {faster:.2f}.")
    if loop_rows:
        lines.append(
            "\n## Training-loop env frames/s (real env, 8 envs, one update per vector step)\n"
        )
        lines += ["| env | config | env frames/s |", "|---|---|---|"]
        lines += [
            f"| {r['env']} | `{r['config']}` | {r['env_frames_per_s']:.0f} |" for r in loop_rows
        ]
    if collection_rows:
        lines.append("\n## Collection, 8 envs with a SAC actor\n")
        lines += ["| env | method | env frames/s | start-up (s) |", "|---|---|---|---|"]
        lines += [
            f"| {r['env']} | {r['method']} | {r['env_frames_per_s']:.0f} | {r['startup_s']:.1f} |"
            for r in collection_rows
        ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument(
        "--sections",
        nargs="+",
        default=["updates", "loop", "collection"],
        choices=["updates", "loop", "collection"],
    )
    parser.add_argument("--envs", nargs="+", default=list(DIMS), choices=list(DIMS))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--configs", nargs="+", default=list(UPDATE_CONFIGS), choices=list(UPDATE_CONFIGS)
    )
    parser.add_argument(
        "--precisions",
        nargs="+",
        default=["ieee", "bf16"] if torch.ops.mkldnn._is_mkldnn_bf16_supported() else ["ieee"],
        choices=list(MATMUL_PRECISIONS),
        help="float32 matmul precisions to time (default: ieee, and bf16 where the CPU has it)",
    )
    parser.add_argument(
        "--precision-configs",
        nargs="+",
        default=["fast_sac", "lapal", "gail", "sb3"],
        choices=list(UPDATE_CONFIGS),
        help="configs also timed under the --precisions other than ieee",
    )
    parser.add_argument("--updates", type=int, default=300, help="updates per timed repeat")
    parser.add_argument("--warmup", type=int, default=20)
    parser.add_argument("--stored", type=int, default=50_000, help="transitions in the buffer")
    parser.add_argument("--cells", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--loop-frames", type=int, default=4096)
    parser.add_argument("--collect-frames", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu", help="networks, replay storage, sampling")
    parser.add_argument(
        "--compile-mode",
        default=None,
        help="torch.compile mode, e.g. reduce-overhead (CUDA graphs)",
    )
    parser.add_argument("--out", default="benchmarks/throughput")
    parser.add_argument(
        "--no-compile",
        action="store_true",
        help="run our steps eagerly (the fallback where torch.compile is unavailable)",
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test")
    args = parser.parse_args(argv)
    if args.quick:
        args.repeats, args.updates, args.warmup, args.stored = 1, 3, 2, 600
        args.loop_frames = args.collect_frames = 128
        args.warm_frames = 256
        args.cells = [16, 16]
    torch.set_num_threads(args.threads)
    WARM_FRAMES[0] = getattr(args, "warm_frames", WARM_FRAMES[0])
    RUN.update(device=torch.device(args.device), compile_mode=args.compile_mode)
    logging.getLogger("torchrl").setLevel(logging.WARNING)
    gpu = "no GPU used"
    if RUN["device"].type == "cuda":
        gpu = f"GPU {torch.cuda.get_device_name(RUN['device'])}"
    machine = (
        f"{platform.machine()}, {os.cpu_count()} CPU cores, {args.threads} torch threads, "
        f"torch {torch.__version__}, device {RUN['device']}, {gpu}"
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    sections = {"updates": bench_updates, "loop": bench_loop, "collection": bench_collection}
    rows = {}
    for name, bench in sections.items():
        if name in args.sections:
            rows[name] = bench(args)
            write_csv(out / f"{name}.csv", rows[name])
        else:  # table.md also summarises sections another invocation measured into --out
            rows[name] = read_csv(out / f"{name}.csv")
    update_rows, loop_rows, collection_rows = rows["updates"], rows["loop"], rows["collection"]
    table = markdown(update_rows, loop_rows, collection_rows, machine, args)
    reused = [name for name in sections if name not in args.sections and rows[name]]
    if reused:
        table += (
            f"\nSections {', '.join(reused)} were read from the CSVs another invocation left in "
            f"`{out}` (same machine; see the git history of those files for its command).\n"
        )
    table += f"\nTotal benchmark wall time: {time.time() - t0:.0f} s.\n"
    (out / "table.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
