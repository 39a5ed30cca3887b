"""Plots: learning curves from the ``eval.csv`` files the training scripts write."""

from __future__ import annotations

import csv
from pathlib import Path

__all__ = ["plot_learning_curve", "read_eval_csv"]


def read_eval_csv(path: str | Path) -> dict[str, list[float]]:
    """Columns of an ``eval.csv`` as lists of floats (empty cells, such as an unknown ``wall_s``, as NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} holds no evaluation rows")
    return {
        k: [float(r[k]) if r[k] not in ("", None) else float("nan") for r in rows] for k in rows[0]
    }


def plot_learning_curve(eval_csv: str | Path, out_png: str | Path, *, title: str = "") -> Path:
    """Return vs env frames with a std band, the expert/random reference lines and, where
    ``eval.csv`` has one, the success rate on a second axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = read_eval_csv(eval_csv)
    x, m, s = cols["env_frames"], cols["return_mean"], cols["return_std"]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    ax.plot(x, m, marker="o", label="policy (deterministic; mean ± std over episodes)")
    ax.fill_between(x, [a - b for a, b in zip(m, s)], [a + b for a, b in zip(m, s)], alpha=0.25)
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
    success = cols.get("success_rate", [])
    if any(v == v for v in success):  # the task has a success test (Door)
        twin = ax.twinx()
        twin.plot(x, success, color="tab:green", marker=".", ls="--", label="success rate")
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
