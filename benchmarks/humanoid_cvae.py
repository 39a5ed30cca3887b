"""How much of the decoded action the latent controls on Humanoid-v5, per CVAE setting.

Usage::

    python benchmarks/humanoid_cvae.py run --variants control stochastic beta1e-5 latent8 obs_noise0.1
    python benchmarks/humanoid_cvae.py report
    python benchmarks/humanoid_cvae.py curves   # the 1M-frame imitation runs, per setting

On Humanoid-v5 the CVAE of the imitation preset (latent 4, KL weight 1e-4, deterministic
expert demonstrations) decodes nearly the same action whatever the latent: uniform random
latents move it by an MSE of 0.002 against an expert action variance of 0.025
(``benchmarks/diagnosis/humanoid.md``), so a latent policy can only nudge a behaviour-cloning
decoder. Each variant here trains one CVAE (the library's :func:`~torchrl_lapal.trainers.train_cvae`)
on 64 expert episodes with one setting changed, without any imitation run, and measures:

* the fit: reconstruction MSE and KL on the demonstrations (deterministic encoder);
* the latent's authority: at each expert state, the variance of the decoded action over
  16 uniform random latents in the latent box, averaged over states and action dimensions,
  as a share of the expert actions' variance (the same ratio on Walker2d's preset CVAE
  is the yardstick: ``--reference``);
* closed loop, on the same 5 seeded fixed-length episodes for every variant: the return of
  the decoder driven by the latent box's centre (z = 0, what an untrained latent policy
  roughly outputs) and by a fresh uniform random latent at every step, normalized with the
  expert's and uniform random actions' returns on those episodes.

Variants (:data:`VARIANTS`): ``control`` (the preset's CVAE), ``stochastic`` (demonstrations
sampled from the SAC expert's stochastic policy instead of its mean), ``beta1e-5`` (a tenth of
the KL weight), ``latent8`` (8 latent dimensions), ``obs_noise<s>`` (Gaussian noise of ``s``
times each observation dimension's std added to the states of each training batch).
Each variant's CVAE, numbers and log go to ``benchmarks/humanoid_cvae/runs/<variant>/``;
finished variants are skipped. ``report`` writes ``table.md`` and ``table.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import ExplorationType

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from torchrl_lapal.data import (
    collect_demonstrations,
    episode_returns,
    load_demonstrations,
    load_policy,
    policy_metadata,
    save_cvae,
    save_demonstrations,
)
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.trainers import train_cvae
from torchrl_lapal.trainers.evaluation import evaluate_episodes, random_policy

ENV = "Humanoid-v5"
ENV_KWARGS = {"terminate_when_unhealthy": False}
EXPERT = ROOT / "experts" / "humanoid" / "expert"
OUT = ROOT / "benchmarks" / "humanoid_cvae"
DEMO_SEED = 1000  # what a seed-0 imitation run collects (cfg.seed + 1000)
EVAL_SEED = 2000  # and the episodes it evaluates on (cfg.seed + 2000)
EVAL_EPISODES = 5
LATENT_DRAWS = 16

#: name -> (settings, what the variant changes). Settings: demos ("deterministic" or
#: "stochastic"), latent_dim, beta, obs_noise (share of each observation dimension's std).
VARIANTS: dict[str, tuple[dict, str]] = {
    "control": ({}, "the Humanoid-v5 preset's CVAE (latent 4, KL weight 1e-4, expert means)"),
    "stochastic": (
        {"demos": "stochastic"},
        "demonstrations sampled from the expert's stochastic policy",
    ),
    "beta1e-5": ({"beta": 1e-5}, "KL weight 1e-5"),
    "latent8": ({"latent_dim": 8}, "8 latent dimensions"),
    "obs_noise0.1": ({"obs_noise": 0.1}, "state noise of 0.1 std in each training batch"),
    "obs_noise0.3": ({"obs_noise": 0.3}, "state noise of 0.3 std in each training batch"),
    "stochastic_beta1e-5": (
        {"demos": "stochastic", "beta": 1e-5},
        "stochastic demonstrations and KL weight 1e-5",
    ),
}
DEFAULTS = {"demos": "deterministic", "latent_dim": 4, "beta": 1e-4, "obs_noise": 0.0}


def demonstrations(kind: str, num: int) -> torch.Tensor:
    """The 64 expert episodes of ``kind`` (cached in ``demos/humanoid_<kind>``)."""
    path = ROOT / "demos" / f"humanoid_{kind}"
    if (path / "demonstrations.json").is_file():
        return load_demonstrations(path)
    torch.manual_seed(DEMO_SEED)
    expert = load_policy(EXPERT, info=policy_metadata(EXPERT))
    env = make_base_env(ENV, num_envs=8, seed=DEMO_SEED, env_kwargs=ENV_KWARGS)
    exploration = ExplorationType.RANDOM if kind == "stochastic" else ExplorationType.DETERMINISTIC
    demos = collect_demonstrations(env, expert, num, max_steps=1000, exploration_type=exploration)
    returns = episode_returns(demos)
    save_demonstrations(
        demos,
        path,
        metadata={
            "env": ENV,
            "env_kwargs": ENV_KWARGS,
            "expert": str(EXPERT.relative_to(ROOT)),
            "seed": DEMO_SEED,
            "deterministic": kind == "deterministic",
            "return_mean": float(returns.mean()),
            "return_std": float(returns.std(unbiased=False)),
        },
    )
    return demos


def latent_authority(cvae: ActionCVAE, obs: torch.Tensor, act: torch.Tensor, seed: int = 0) -> dict:
    """Variance of the decoded action over random latents, as a share of the actions' variance."""
    gen = torch.Generator().manual_seed(seed)
    bound = cvae.latent_bound
    with torch.no_grad():
        decoded = torch.stack(
            [
                cvae.decode(
                    obs, (torch.rand(len(obs), cvae.latent_dim, generator=gen) * 2 - 1) * bound
                )
                for _ in range(LATENT_DRAWS)
            ]
        )
        over_latents = float(decoded.var(0).mean())
        centre = cvae.decode(obs, torch.zeros(len(obs), cvae.latent_dim))
    action_var = float(act.var(0).mean())
    return {
        "decoded_variance_over_latents": over_latents,
        "action_variance": action_var,
        "authority": over_latents / action_var,
        "centre_latent_mse": float((centre - act).pow(2).mean()),
    }


class DecoderPolicy(torch.nn.Module):
    """Actions of the decoder at the latent box's centre, or at a fresh uniform latent per step."""

    def __init__(self, cvae: ActionCVAE, random_latent: bool) -> None:
        super().__init__()
        self.cvae, self.random_latent = cvae, random_latent

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        shape = (*obs.shape[:-1], self.cvae.latent_dim)
        z = (
            (torch.rand(shape) * 2 - 1) * self.cvae.latent_bound
            if self.random_latent
            else torch.zeros(shape)
        )
        return self.cvae.decode(obs, z)


def eval_env():
    return make_base_env(ENV, num_envs=EVAL_EPISODES, seed=EVAL_SEED, env_kwargs=ENV_KWARGS)


def episode_mean(env, policy) -> float:
    return evaluate_episodes(env, policy, num_episodes=EVAL_EPISODES, seed=EVAL_SEED).mean


def references() -> dict:
    """Expert (deterministic) and uniform random returns on the evaluation episodes, cached."""
    path = OUT / "references.json"
    if path.is_file():
        return json.loads(path.read_text())
    env = eval_env()
    expert = load_policy(EXPERT, info=policy_metadata(EXPERT))
    torch.manual_seed(EVAL_SEED)  # the random actions, so the reference repeats
    refs = {
        "expert_return": episode_mean(env, expert),
        "random_return": episode_mean(env, random_policy(env)),
    }
    OUT.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(refs, indent=2) + "\n")
    return refs


def run_variant(name: str, iterations: int, threads: int) -> dict:
    folder = OUT / "runs" / name
    if (folder / "result.json").is_file():
        print(f"[{name}] done already: {folder / 'result.json'}")
        return json.loads((folder / "result.json").read_text())
    torch.set_num_threads(threads)
    settings = {**DEFAULTS, **VARIANTS[name][0]}
    t0 = time.time()
    demos = demonstrations(settings["demos"], 64)
    refs = references()
    torch.manual_seed(0)
    env = eval_env()
    spec = env.action_spec[0]
    cvae = ActionCVAE(
        demos["observation"].shape[-1],
        demos["action"].shape[-1],
        latent_dim=settings["latent_dim"],
        action_low=spec.space.low,
        action_high=spec.space.high,
    )
    fit = train_cvae(
        cvae,
        demos,
        iterations=iterations,
        beta=settings["beta"],
        observation_noise=settings["obs_noise"],
        progress=False,
    )
    folder.mkdir(parents=True, exist_ok=True)
    save_cvae(
        cvae, folder / "cvae", metadata={"env": ENV, "variant": name, "iterations": iterations}
    )
    obs, act = demos["observation"].float(), demos["action"].float()
    result = {
        "variant": name,
        "what": VARIANTS[name][1],
        "settings": settings,
        "iterations": iterations,
        "demo_return_mean": float(episode_returns(demos).mean()),
        **fit,
        **latent_authority(cvae, obs, act),
        **refs,
    }
    span = refs["expert_return"] - refs["random_return"]
    torch.manual_seed(0)
    for key, random_latent in (("centre", False), ("random", True)):
        policy = TensorDictModule(DecoderPolicy(cvae, random_latent), ["observation"], ["action"])
        ret = episode_mean(env, policy)
        result[f"return_{key}_latent"] = ret
        result[f"normalized_{key}_latent"] = (ret - refs["random_return"]) / span
    result["wall_s"] = round(time.time() - t0, 1)
    (folder / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return result


ROWS = {
    "what": "what changes",
    "demo_return_mean": "demonstration return (mean of 64)",
    "reconstruction_mse": "reconstruction MSE",
    "kl": "KL to the prior",
    "decoded_variance_over_latents": "decoded action variance over random latents",
    "action_variance": "expert action variance",
    "authority": "latent authority (the ratio of the two)",
    "centre_latent_mse": "action MSE at z = 0",
    "normalized_centre_latent": "normalized return, decoder at z = 0",
    "normalized_random_latent": "normalized return, decoder at random z",
    "wall_s": "wall time (s), demonstrations included",
}


def cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def report(reference: Path | None) -> str:
    results = [json.loads(p.read_text()) for p in sorted((OUT / "runs").glob("*/result.json"))]
    order = list(VARIANTS)
    results.sort(key=lambda r: order.index(r["variant"]) if r["variant"] in order else len(order))
    if not results:
        raise SystemExit(f"no finished variant under {OUT / 'runs'}")
    lines = [
        "| measurement | " + " | ".join(r["variant"] for r in results) + " |",
        "|---|" + "---|" * len(results),
    ]
    lines += [
        "| " + label + " | " + " | ".join(cell(r.get(k)) for r in results) + " |"
        for k, label in ROWS.items()
    ]
    text = "\n".join(lines) + "\n"
    if reference is not None:
        text += f"\nReference: {reference}\n"
    (OUT / "table.md").write_text(text)
    (OUT / "table.json").write_text(json.dumps(results, indent=2) + "\n")
    print(text)
    return text


#: label -> benchmark folder of 1M-frame task-agnostic LAPAL runs on the Humanoid-v5 preset
IMITATION_RUNS = {
    "preset (control)": ROOT / "benchmarks" / "mujoco" / "humanoid_1m",
    "stochastic demonstrations": ROOT / "benchmarks" / "mujoco" / "humanoid_stochastic",
    "state noise 0.3": ROOT / "benchmarks" / "mujoco" / "humanoid_obs_noise",
    "8 latent dimensions": ROOT / "benchmarks" / "mujoco" / "humanoid_latent8",
    "pull to the prior 0.05": ROOT / "benchmarks" / "mujoco" / "humanoid_prior",
}


def imitation_curves(runs: dict[str, Path] = IMITATION_RUNS) -> dict[tuple[str, int], list]:
    """(label, seed) -> [(env frames, normalized return)] of each folder's LAPAL runs.

    Reads each folder's ``curves.csv`` (written by ``benchmarks/imitation.py report``).
    """
    from imitation import read_csv  # benchmarks/ is on sys.path

    out: dict[tuple[str, int], list] = {}
    for label, folder in runs.items():
        for row in read_csv(folder / "curves.csv"):
            if row["algo"] == "lapal":
                out.setdefault((label, int(row["seed"])), []).append(
                    (int(row["env_frames"]), float(row["normalized_return"]))
                )
    return {k: sorted(v) for k, v in out.items()}


def plot_curves(curves: dict[tuple[str, int], list], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 3.8), dpi=110)
    colours: dict[str, str] = {}
    for (label, seed), points in curves.items():
        colour = colours.setdefault(label, f"C{len(colours)}")
        ax.plot(
            [x for x, _ in points],
            [y for _, y in points],
            ls=("-", "--", ":")[seed % 3],
            marker=".",
            color=colour,
            label=f"{label}, seed {seed}",
        )
    ax.axhline(1.0, color="k", ls="--", lw=0.8, label="expert")
    ax.set_title("Humanoid-v5, task-agnostic LAPAL at 1M frames, per setting")
    ax.set_xlabel("env frames")
    ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1000:.0f}k")
    ax.set_ylabel("normalized return")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="train and measure each variant's CVAE")
    run.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    run.add_argument(
        "--iterations", type=int, default=30000, help="CVAE training steps per variant"
    )
    run.add_argument("--threads", type=int, default=1)
    rep = sub.add_parser("report", help="table.md over the finished variants")
    rep.add_argument("--reference", type=Path, default=None)
    sub.add_parser("curves", help="imitation.png: the 1M-frame LAPAL runs per setting")
    args = parser.parse_args(argv)
    if args.command == "run":
        for name in args.variants:
            run_variant(name, args.iterations, args.threads)
    elif args.command == "curves":
        plot_curves(imitation_curves(), OUT / "imitation.png")
        print(f"wrote {OUT / 'imitation.png'}")
    else:
        report(args.reference)


if __name__ == "__main__":
    main()
