"""Plots: learning curves from the ``eval.csv`` files the training scripts write, the training
scalars of their CSV logs, rendered episodes."""

from __future__ import annotations

import csv
from pathlib import Path

__all__ = [
    "plot_learning_curve",
    "plot_training_scalars",
    "read_eval_csv",
    "read_scalars",
    "render_episodes",
]

# The panels of plot_training_scalars by default: names in one tuple share a panel.
DEFAULT_PANELS: tuple[tuple[str, ...], ...] = (
    ("discriminator/accuracy_agent", "discriminator/accuracy_expert"),
    ("discriminator/logits_agent", "discriminator/logits_expert"),
    (
        "discriminator/loss_discriminator",
        "discriminator/loss_gradient_penalty",
        "discriminator/loss_encoder_consistency",
    ),
    ("sac/loss_qvalue",),
    ("sac/loss_actor",),
    ("sac/alpha",),
    ("sac/entropy",),
    ("sac/loss_alpha",),
    ("sac/expert_bc_mse",),
    ("sac/loss_decoder",),
)


def read_eval_csv(path: str | Path) -> dict[str, list[float]]:
    """Columns of an ``eval.csv`` as lists of floats (empty cells, such as an unknown ``wall_s``, as NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} holds no evaluation rows")
    return {
        k: [float(r[k]) if r[k] not in ("", None) else float("nan") for r in rows] for k in rows[0]
    }


def plot_learning_curve(
    eval_csv: str | Path,
    out_png: str | Path,
    *,
    title: str = "",
    online_csv: str | Path | None = None,
) -> Path:
    """Return vs env frames with a std band, the expert/random reference lines and, where
    ``eval.csv`` has one, the success rate on a second axis (the online actor's too).

    ``online_csv``: a run's ``eval_online.csv`` (``sac.actor_average_decay``; ``eval.csv`` is
    then the averaged actor's), drawn beside it as the online actor's curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = read_eval_csv(eval_csv)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    curves = [(cols, "policy (deterministic; mean ± std over episodes)")]
    if online_csv is not None:
        curves = [
            (cols, "averaged actor (deterministic; mean ± std over episodes)"),
            (read_eval_csv(online_csv), "online actor"),
        ]
    for c, label in curves:
        xs, ms, ss = c["env_frames"], c["return_mean"], c["return_std"]
        ax.plot(xs, ms, marker="o", label=label)
        ax.fill_between(
            xs, [a - b for a, b in zip(ms, ss)], [a + b for a, b in zip(ms, ss)], alpha=0.25
        )
    for key, style in (("expert_return", "--"), ("random_return", ":")):
        ref = cols.get(key, [float("nan")])[0]
        if ref == ref:  # absent (NaN) for expert training, which has no references
            ax.axhline(
                ref, color="k" if key == "expert_return" else "gray", ls=style, label=key[:-7]
            )
    ax.set_xlabel("env frames")
    ax.set_ylabel("return")
    ax.set_title(title, fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    styles = (("success rate", "tab:green"), ("success rate, online actor", "tab:olive"))
    rates = [  # the curves with a success test (Door); NaN where the task has none
        (c["env_frames"], c["success_rate"], name, color)
        for (c, _), (name, color) in zip(curves, styles)
        if any(v == v for v in c.get("success_rate", []))
    ]
    if rates:
        twin = ax.twinx()
        for xs, rate, name, color in rates:
            twin.plot(xs, rate, color=color, marker=".", ls="--", label=name)
        twin.set_ylim(-0.05, 1.05)
        twin.set_ylabel("success rate")
        h, lab = twin.get_legend_handles_labels()
        handles, labels = handles + h, labels + lab
    ax.legend(handles, labels, loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png)
    plt.close(fig)
    return out_png


def read_scalars(log_dir: str | Path) -> dict[str, tuple[list[float], list[float]]]:
    """The scalars a CSV logger wrote, as ``{name: (env frames, values)}``.

    ``log_dir`` is the logger's folder (a run's ``logs``, with ``scalars/`` under it) or that
    ``scalars/`` folder itself. TorchRL's ``CSVLogger`` writes one ``<name>.csv`` of
    ``step,value`` lines per scalar, a nested name such as ``sac/alpha`` as a sub-folder; the
    training scripts log with the env frame count as the step. A last line without its
    newline (a write cut short) is left out. The logger appends, so a run resumed from an
    earlier checkpoint than its last log logs those frames again: where the steps go back,
    the later values replace the earlier ones from that step on.
    """
    root = Path(log_dir)
    if root.name != "scalars":
        root = root / "scalars"
    if not root.is_dir():
        raise FileNotFoundError(
            f"{log_dir} holds no CSV scalars (a run logs them with logger.backend=csv)"
        )
    scalars = {}
    for path in sorted(root.rglob("*.csv")):
        lines = path.read_text().split("\n")[:-1]  # the last piece: "" or a torn line
        steps: list[float] = []
        values: list[float] = []
        for row in csv.reader(lines):
            try:
                step, value = float(row[0]), float(row[1])
            except (IndexError, ValueError):  # not a step,value line (a header)
                continue
            while steps and steps[-1] >= step:  # logged again after a resume
                steps.pop()
                values.pop()
            steps.append(step)
            values.append(value)
        if steps:
            scalars[path.relative_to(root).with_suffix("").as_posix()] = (steps, values)
    if not scalars:
        raise ValueError(f"{root} holds no scalar rows yet")
    return scalars


def plot_training_scalars(
    run_dir: str | Path,
    out_png: str | Path,
    *,
    panels: tuple[tuple[str, ...], ...] = DEFAULT_PANELS,
    title: str = "",
) -> Path:
    """The normalized evaluation return above the training scalars of a run, on one env-frame axis.

    ``run_dir`` is a run folder of the training scripts (its ``eval.csv`` and CSV logs under
    ``logs/``). One panel per tuple of scalar names (see :func:`read_scalars`); panels whose
    scalars the run did not log are left out. Read with ``logger.every_frames``, which logs
    the scalars as means over the updates in between, to see what goes before a fall of
    the evaluation return.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run_dir)
    scalars = read_scalars(run / "logs")
    shown = [p for p in panels if any(name in scalars for name in p)]
    if not shown:
        raise ValueError(
            f"{run} logged none of {sorted({n for p in panels for n in p})}; "
            f"it has {sorted(scalars)}"
        )
    evals = read_eval_csv(run / "eval.csv") if (run / "eval.csv").is_file() else None
    rows = len(shown) + (evals is not None)
    fig, axes = plt.subplots(rows, 1, figsize=(7, 1.6 * rows + 0.6), dpi=110, sharex=True)
    axes = list(axes) if rows > 1 else [axes]
    if evals is not None:
        ax = axes.pop(0)
        key = "normalized_return" if "normalized_return" in evals else "return_mean"
        ax.plot(evals["env_frames"], evals[key], marker="o", color="k", ms=3)
        ax.set_ylabel(key.replace("_", " "), fontsize=8)
        ax.grid(alpha=0.3)
    fig.axes[0].set_title(title or run.name, fontsize=9)
    for ax, panel in zip(axes, shown):
        for name in panel:
            if name in scalars:
                steps, values = scalars[name]
                ax.plot(steps, values, label=name.rsplit("/", 1)[-1], lw=1)
        ax.set_ylabel(panel[0].rsplit("/", 1)[0], fontsize=8)
        ax.legend(fontsize=7, loc="best")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("env frames")
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png)
    plt.close(fig)
    return out_png


def _gymnasium_env(env):
    """The gymnasium env under a TorchRL ``GymEnv`` (possibly inside ``TransformedEnv``\\ s)."""
    base = env
    while hasattr(base, "base_env"):
        base = base.base_env
    if not hasattr(base, "_env") or not hasattr(base._env, "render"):
        raise TypeError(f"{type(env).__name__} does not wrap a renderable gymnasium env")
    return base._env


def render_episodes(
    policies: dict,
    out_dir: str | Path,
    *,
    max_steps: int = 1000,
    snapshot_steps: tuple[int, ...] = (0, 40, 80, 120, 200, 400),
    gif_every: int = 4,
    gif_size: int = 128,
) -> tuple[Path, Path]:
    """One deterministic episode per ``{label: (env, policy)}``, as a frame grid and a GIF.

    Each env must wrap a gymnasium env made with ``render_mode="rgb_array"``. Writes
    ``frames.png`` (one row per policy, the frames at ``snapshot_steps``, with the
    episode's return) and ``episodes.gif`` (the policies side by side, every
    ``gif_every``-th step, frames down-sampled to ``gif_size`` pixels).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    import torch
    from matplotlib.animation import FuncAnimation, PillowWriter
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    episodes: dict[str, tuple[list, float]] = {}
    for label, (env, policy) in policies.items():
        gym_env = _gymnasium_env(env)
        frames: list = []
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            td = env.reset()
            frames.append(gym_env.render())
            data = env.rollout(
                max_steps,
                policy,
                auto_reset=False,
                tensordict=td,
                callback=lambda _env, _td, frames=frames, gym_env=gym_env: frames.append(
                    gym_env.render()
                ),
            )
        episodes[label] = (frames, float(data["next", "reward"].sum()))
    steps = [s for s in snapshot_steps if all(s < len(f) for f, _ in episodes.values())]
    fig, axes = plt.subplots(
        len(episodes), len(steps), figsize=(2 * len(steps), 2.1 * len(episodes)), squeeze=False
    )
    for i, (label, (frames, ret)) in enumerate(episodes.items()):
        for j, s in enumerate(steps):
            ax = axes[i][j]
            ax.imshow(frames[s])
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"step {s}", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{label}\nreturn {ret:.0f}", fontsize=7)
    fig.tight_layout()
    grid = out / "frames.png"
    fig.savefig(grid, dpi=90)
    plt.close(fig)

    def small(frame):
        stride = max(1, frame.shape[0] // gif_size)
        return frame[::stride, ::stride]

    length = min(len(f) for f, _ in episodes.values())
    fig, axes = plt.subplots(1, len(episodes), figsize=(2.2 * len(episodes), 2.4), squeeze=False)
    images = []
    for ax, (label, (frames, _)) in zip(axes[0], episodes.items()):
        images.append(ax.imshow(small(frames[0])))
        ax.set_title(label, fontsize=7)
        ax.axis("off")
    fig.tight_layout()

    def draw(t):
        for image, (frames, _) in zip(images, episodes.values()):
            image.set_data(small(frames[t]))
        return images

    gif = out / "episodes.gif"
    FuncAnimation(fig, draw, frames=np.arange(0, length, gif_every), blit=True).save(
        gif, writer=PillowWriter(fps=10)
    )
    plt.close(fig)
    return grid, gif
