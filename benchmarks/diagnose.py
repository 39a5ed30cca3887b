"""What a LAPAL run's latent space and discriminator look like, from its checkpoint.

Usage::

    python benchmarks/diagnose.py benchmarks/mujoco/walker2d_long/runs/Walker2d-v5__lapal__0 \\
        benchmarks/mujoco/halfcheetah_long/runs/HalfCheetah-v5__lapal__0 --out diagnosis.md

For each run folder of ``examples/lapal_sac.py`` (``algo=lapal``) it loads the
``checkpoint.pt`` (CVAE and discriminator) and the run's demonstrations (its
``demos.path``, else ``<run>/demos``) and measures, on every expert
``(state, action)`` pair:

* the CVAE posterior: the median posterior standard deviation (of the pre-squash
  latent), the spread of the expert latents in the ``(-1, 1)`` latent box, the
  reconstruction MSE against the actions' variance;
* how sensitive the decoder is: the action MSE when Gaussian noise of each
  ``--noise`` std is added to the expert latents, and with uniform random latents;
* what the discriminator reads: its mean logit (positive means "expert") on the
  expert pairs, and on expert states with noised latents, with uniform random latents
  and with the latents of other expert states. Each replaced latent ``z`` is passed
  the way the discriminator sees agent data in training: decoded to an action, then
  re-encoded, ``encode(s, decode(s, z))``. A logit that stays high when the latent is
  replaced means the verdict rests on the state, not on the latent action.

Only task-agnostic LAPAL runs trained with a discriminator are accepted (the CVAE of a
task-aware run moves during the game; a ``sac.env_reward`` run never trains its
discriminator).

It prints a markdown table (one column per run) and writes it to ``--out`` when given,
with the numbers as JSON beside it (``.json``). Everything runs on the CPU, seeded.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from torchrl_lapal.data import load_checkpoint
from torchrl_lapal.data.demonstrations import load_demonstrations
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.discriminator import Discriminator
from torchrl_lapal.trainers.configs import flat_config

NOISE = (0.05, 0.1, 0.2)


def load_run(run: Path) -> tuple[dict, ActionCVAE, Discriminator, dict]:
    """The run's config, its CVAE and discriminator (eval mode) and its demonstrations."""
    config_file, ckpt_file = run / "config.json", run / "checkpoint.pt"
    for f in (config_file, ckpt_file):
        if not f.is_file():
            raise FileNotFoundError(
                f"{f} not found: is {run} a run folder of examples/lapal_sac.py?"
            )
    config = flat_config(json.loads(config_file.read_text()))
    ckpt = load_checkpoint(ckpt_file)
    if config.get("algo") != "lapal" or "cvae" not in ckpt:
        raise ValueError(
            f"{run}: not a LAPAL run (algo={config.get('algo')!r}); nothing to diagnose"
        )
    if config.get("mode", "task_agnostic") != "task_agnostic":
        # Task-aware runs keep their moving encoder elsewhere; the frozen-CVAE view would mislead.
        raise ValueError(f"{run}: mode={config['mode']!r}; only task-agnostic runs are diagnosed")
    if config.get("env_reward"):
        raise ValueError(f"{run}: sac.env_reward=true, its discriminator was never trained")
    if config.get("demos_path"):
        # examples/lapal_sac.py runs from the repo root (the harness too): resolve from there
        demos_dir = Path(config["demos_path"])
        if not demos_dir.is_absolute():
            demos_dir = ROOT / demos_dir
    else:
        demos_dir = run / "demos"
    act_dim = ckpt["cvae"]["action_loc"].shape[-1]
    demos = load_demonstrations(demos_dir, action_dim=act_dim)
    obs_dim = demos["observation"].shape[-1]
    cvae = ActionCVAE(obs_dim, act_dim, latent_dim=config["latent_dim"])
    cvae.load_state_dict(ckpt["cvae"])  # the action bounds are buffers: restored here
    disc = Discriminator(obs_dim, config["latent_dim"], spectral_norm=config["spectral_norm"])
    disc.load_state_dict(ckpt["discriminator"])
    return config, cvae.eval(), disc.eval(), {"demos": demos, "frames": ckpt.get("frames")}


@torch.no_grad()
def diagnose(
    cvae: ActionCVAE,
    disc: Discriminator,
    observation: torch.Tensor,
    action: torch.Tensor,
    *,
    noise: tuple[float, ...] = NOISE,
    seed: int = 0,
) -> dict[str, float]:
    """The measurements listed in the module docstring, on ``(observation, action)`` pairs."""
    gen = torch.Generator().manual_seed(seed)
    obs, act = observation.float(), action.float()
    mean, std = cvae.posterior(obs, act)
    z = cvae.squash(mean)
    bound = cvae.latent_bound
    # One draw of each kind: a noise level's numbers do not depend on the other levels.
    eps = torch.randn(z.shape, generator=gen)
    uniform = (torch.rand(z.shape, generator=gen) * 2 - 1) * bound
    shuffled = z[torch.randperm(len(z), generator=gen)]

    def noisy(s: float) -> torch.Tensor:
        return (z + s * eps).clamp(-bound * (1 - 1e-3), bound * (1 - 1e-3))

    def action_mse(latent: torch.Tensor) -> float:
        return float((cvae.decode(obs, latent) - act).pow(2).mean())

    def logit(latent: torch.Tensor) -> float:
        return float(disc(obs, latent).mean())

    def seen(latent: torch.Tensor) -> torch.Tensor:
        """The latent as the discriminator sees it in training: decoded, then re-encoded."""
        return cvae.encode(obs, cvae.decode(obs, latent))

    flat = z.abs().flatten()
    out = {
        "pairs": float(len(obs)),
        "posterior_std_median": float(std.median()),
        "latent_std_per_dim": float(z.std(0).mean()),
        "latent_abs_q99": float(flat.kthvalue(max(1, round(0.99 * flat.numel()))).values),
        "reconstruction_mse": action_mse(z),
        "action_variance": float(act.var(0).mean()),
    }
    for s in noise:
        out[f"action_mse_latent_noise_{s:g}"] = action_mse(noisy(s))
    out["action_mse_uniform_latent"] = action_mse(uniform)
    out["logit_expert"] = logit(z)
    for s in noise:
        out[f"logit_latent_noise_{s:g}"] = logit(seen(noisy(s)))
    out["logit_uniform_latent"] = logit(seen(uniform))
    out["logit_other_states_latent"] = logit(seen(shuffled))
    return out


ROWS = {
    "pairs": "expert (state, action) pairs",
    "posterior_std_median": "median posterior std (pre-squash)",
    "latent_std_per_dim": "expert latents: std per dimension, in the (-1, 1) box",
    "latent_abs_q99": "expert latents: 99th percentile of abs value",
    "reconstruction_mse": "reconstruction MSE (deterministic encoder)",
    "action_variance": "expert action variance (per dimension)",
    "action_mse_uniform_latent": "action MSE, uniform random latents",
    "logit_expert": "discriminator logit, expert pairs",
    "logit_uniform_latent": "discriminator logit, expert states + uniform random latents*",
    "logit_other_states_latent": "discriminator logit, expert states + other states' latents*",
}


def row_label(key: str) -> str:
    for prefix, what, mark in (
        ("action_mse_latent_noise_", "action MSE, latent noise std ", ""),
        ("logit_latent_noise_", "discriminator logit, expert latents + noise std ", "*"),
    ):
        if key.startswith(prefix):
            return what + key.removeprefix(prefix) + mark
    return ROWS[key]


def markdown(results: dict[str, dict]) -> str:
    names = list(results)
    keys = list(next(iter(results.values()))["metrics"])
    lines = [
        "| measurement | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for key in keys:
        cells = []
        for n in names:
            v = results[n]["metrics"][key]
            cells.append(f"{v:,.0f}" if key == "pairs" else f"{v:.4g}")
        lines.append(f"| {row_label(key)} | " + " | ".join(cells) + " |")
    frames = ", ".join(f"{n}: {results[n]['frames']:,}" for n in names if results[n]["frames"])
    lines += [
        "",
        "Logits: positive means expert. *: the replaced latent z is passed as agent data is "
        "in training, re-encoded from its decoded action, encode(s, decode(s, z)).",
    ]
    if frames:
        lines += ["", f"Checkpoints at env frames {frames}."]
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders of examples/lapal_sac.py")
    p.add_argument("--noise", type=float, nargs="+", default=list(NOISE))
    p.add_argument("--out", type=Path, help="markdown file to write (and .json beside it)")
    args = p.parse_args(argv)
    if args.out is not None and args.out.suffix == ".json":
        p.error("--out names the markdown file; the .json is written beside it")
    torch.set_num_threads(1)
    results = {}
    for run in args.runs:
        config, cvae, disc, extra = load_run(run)
        demos = extra["demos"]
        metrics = diagnose(
            cvae, disc, demos["observation"], demos["action"], noise=tuple(args.noise)
        )
        # harness layout <out>/runs/<run>: name the column <out>/<run>
        name = f"{run.parent.parent.name}/{run.name}" if run.parent.name == "runs" else run.name
        if name in results:
            name = str(run)
        results[name] = {"env": config["env"], "frames": extra["frames"], "metrics": metrics}
    text = markdown(results)
    if args.out:  # written before printing: a closed pipe (`| head`) does not lose the files
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        args.out.with_suffix(".json").write_text(json.dumps(results, indent=2) + "\n")
    print(text)


if __name__ == "__main__":
    main()
