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
    """Return vs env frames with a std band and the expert/random reference lines."""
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
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png)
    plt.close(fig)
    return out_png
