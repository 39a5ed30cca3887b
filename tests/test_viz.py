"""``torchrl_lapal.viz.render_episodes``: headless MuJoCo frames and a GIF, side by side."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# In a fresh process: MuJoCo picks its GL backend at import, and EGL must be chosen first.
SCRIPT = """
import sys
import torch
from PIL import Image
from torchrl.data import Bounded
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.modules.sac import make_sac_actor
from torchrl_lapal.viz import render_episodes

env = lambda: make_base_env("HalfCheetah-v5", env_kwargs={"render_mode": "rgb_array"})
torch.manual_seed(0)
a, b = (make_sac_actor(17, Bounded(-1, 1, shape=(6,)), num_cells=(8,)) for _ in range(2))
grid, gif = render_episodes(
    {"a": (env(), a), "b": (env(), b)}, sys.argv[1], max_steps=12, snapshot_steps=(0, 5, 10),
    gif_every=4, gif_size=32,
)
print(Image.open(grid).size, Image.open(gif).n_frames)
"""


def test_render_episodes_writes_a_frame_grid_and_a_gif(tmp_path):
    pytest.importorskip("mujoco")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "frames.png").stat().st_size > 1000
    size, frames = proc.stdout.split(")")
    width, height = (int(v) for v in size.strip("( ").split(","))
    assert width > height  # one row per policy, three snapshot columns
    assert int(frames) >= 3  # an animation: every 4th of the episode's 12-13 frames


def _log_run(run: Path) -> None:
    """A run folder as the training scripts leave it: TorchRL's CSVLogger scalars, eval.csv."""
    from torchrl.record.loggers import CSVLogger

    logger = CSVLogger(exp_name="logs", log_dir=str(run))
    for step in (100, 200, 300, 400):
        logger.log_scalar("sac/alpha", 0.1 * step, step=step)
        logger.log_scalar("discriminator/accuracy_agent", step / 1000, step=step)
    logger.log_scalar("eval/normalized_return", 0.5, step=400)
    (run / "eval.csv").write_text("env_frames,normalized_return\n0,0.1\n200,0.4\n400,0.2\n")


def test_read_scalars_reads_torchrls_csv_logger_by_nested_name(tmp_path):
    from torchrl_lapal.viz import read_scalars

    _log_run(tmp_path)
    alpha = tmp_path / "logs" / "scalars" / "sac" / "alpha.csv"
    with alpha.open("a") as f:
        f.write("500,0.")  # a write cut short: no newline
    scalars = read_scalars(tmp_path / "logs")
    assert sorted(scalars) == [
        "discriminator/accuracy_agent",
        "eval/normalized_return",
        "sac/alpha",
    ]
    assert scalars["sac/alpha"] == ([100.0, 200.0, 300.0, 400.0], pytest.approx([10, 20, 30, 40]))
    assert read_scalars(tmp_path / "logs" / "scalars") == scalars
    with alpha.open("a") as f:  # resumed from a checkpoint at 200 frames: 300 logged again
        f.write("0\n300,-3.0\n")
    assert read_scalars(tmp_path / "logs")["sac/alpha"] == ([100.0, 200.0, 300.0], [10, 20, -3])
    with pytest.raises(FileNotFoundError, match=r"logger\.backend=csv"):
        read_scalars(tmp_path)  # a run folder, not its logs
    (tmp_path / "empty" / "scalars").mkdir(parents=True)  # the logger made it, nothing logged
    with pytest.raises(ValueError, match="no scalar rows yet"):
        read_scalars(tmp_path / "empty")


def test_plot_training_scalars_draws_the_logged_panels_or_says_none_were(tmp_path):
    from PIL import Image

    from torchrl_lapal.viz import plot_training_scalars

    _log_run(tmp_path)
    png = plot_training_scalars(tmp_path, tmp_path / "s.png")
    two = Image.open(png).size  # evaluations and two logged panels of the defaults
    one = Image.open(
        plot_training_scalars(tmp_path, tmp_path / "one.png", panels=(("sac/alpha", "sac/x"),))
    ).size
    assert two[0] == one[0] and two[1] > one[1]
    with pytest.raises(ValueError, match="logged none of"):
        plot_training_scalars(tmp_path, tmp_path / "x.png", panels=(("sac/entropy",),))


def _learning_curves(tmp_path, monkeypatch, header, rows, online_rows):
    """eval.csv and eval_online.csv of ``rows``, and the figures plot_learning_curve saves."""
    import matplotlib.figure

    (tmp_path / "eval.csv").write_text(header + rows)
    (tmp_path / "eval_online.csv").write_text(header + online_rows)
    figures = []
    monkeypatch.setattr(
        matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: figures.append(fig)
    )
    return figures


def test_learning_curve_draws_the_online_actor_beside_the_averaged_one(tmp_path, monkeypatch):
    """``online_csv`` (a run's eval_online.csv) is a second curve with its own label."""
    from torchrl_lapal.viz import plot_learning_curve

    header = "env_frames,return_mean,return_std,expert_return,random_return\n"
    figures = _learning_curves(
        tmp_path,
        monkeypatch,
        header,
        "0,1.0,0.1,10,0\n100,5.0,0.5,10,0\n",
        "0,1.0,0.1,10,0\n100,3.0,0.3,10,0\n",
    )
    plot_learning_curve(
        tmp_path / "eval.csv", tmp_path / "c.png", online_csv=tmp_path / "eval_online.csv"
    )
    ax = figures[0].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    lines = [(line.get_label(), list(line.get_ydata())) for line in ax.get_lines()]
    assert labels[:2] == [
        "averaged actor (deterministic; mean ± std over episodes)",
        "online actor",
    ]
    assert lines[:2] == [(labels[0], [1.0, 5.0]), ("online actor", [1.0, 3.0])]
    plot_learning_curve(tmp_path / "eval.csv", tmp_path / "c.png")  # without: one curve
    assert [line.get_label() for line in figures[1].axes[0].get_lines()][:2] == [
        "policy (deterministic; mean ± std over episodes)",
        "expert",
    ]


def test_learning_curve_draws_both_actors_success_rates(tmp_path, monkeypatch):
    """With a success test, the second axis has the online actor's rate beside the averaged one's."""
    from torchrl_lapal.viz import plot_learning_curve

    header = "env_frames,return_mean,return_std,expert_return,random_return,success_rate\n"
    figures = _learning_curves(
        tmp_path,
        monkeypatch,
        header,
        "0,1.0,0.1,10,0,0.0\n100,5.0,0.5,10,0,0.6\n",
        "0,1.0,0.1,10,0,0.2\n100,3,0.3,10,0,0.4\n",
    )

    def rates(fig):
        return [(line.get_label(), list(line.get_ydata())) for line in fig.axes[1].get_lines()]

    plot_learning_curve(
        tmp_path / "eval.csv", tmp_path / "c.png", online_csv=tmp_path / "eval_online.csv"
    )
    assert rates(figures[0]) == [
        ("success rate", [0.0, 0.6]),
        ("success rate, online actor", [0.2, 0.4]),
    ]
    plot_learning_curve(tmp_path / "eval.csv", tmp_path / "c.png")
    assert rates(figures[1]) == [("success rate", [0.0, 0.6])]
