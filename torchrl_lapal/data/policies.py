"""Saving and loading SAC expert policies: weights plus JSON metadata, no pickle."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor

from torchrl_lapal.modules.sac import make_sac_actor

__all__ = ["load_policy", "save_policy"]


def save_policy(
    actor: ProbabilisticActor,
    path: str | Path,
    *,
    observation_dim: int,
    num_cells: tuple[int, ...] | list[int],
    metadata: dict | None = None,
) -> Path:
    """Writes ``<path>.pt`` (state dict of tensors) and ``<path>.json`` (architecture, metadata).

    Examples:
        >>> import tempfile
        >>> from torchrl.data import Bounded
        >>> actor = make_sac_actor(3, Bounded(-1, 1, shape=(2,)), num_cells=(8,))
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = save_policy(actor, d + "/expert", observation_dim=3, num_cells=(8,))
        ...     type(load_policy(d + "/expert")).__name__
        'ProbabilisticActor'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec = actor.spec["action"] if "action" in actor.spec.keys() else actor.spec  # noqa: SIM118
    info = {
        "observation_dim": int(observation_dim),
        "action_low": spec.space.low.reshape(-1).tolist(),
        "action_high": spec.space.high.reshape(-1).tolist(),
        "num_cells": list(num_cells),
        **(metadata or {}),
    }
    torch.save(actor.state_dict(), path.with_suffix(".pt"))
    path.with_suffix(".json").write_text(json.dumps(info, indent=2))
    return path


def load_policy(path: str | Path) -> ProbabilisticActor:
    """Rebuilds a policy saved by :func:`save_policy` (``torch.load(weights_only=True)``)."""
    path = Path(path)
    meta_file, weights = path.with_suffix(".json"), path.with_suffix(".pt")
    for f in (meta_file, weights):
        if not f.is_file():
            raise FileNotFoundError(f"expert policy file {f} not found")
    info = json.loads(meta_file.read_text())
    low = torch.tensor(info["action_low"])
    high = torch.tensor(info["action_high"])
    actor = make_sac_actor(
        info["observation_dim"], Bounded(low, high, shape=low.shape), num_cells=info["num_cells"]
    )
    actor.load_state_dict(torch.load(weights, map_location="cpu", weights_only=True))
    return actor
