"""Saving and loading policies and CVAEs: weights plus JSON metadata, no pickle."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from torch import nn
from torchrl.data import Bounded
from torchrl.modules import ProbabilisticActor

from torchrl_lapal.data.checkpoints import load_checkpoint
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.modules.sac import make_sac_actor

__all__ = ["load_cvae", "load_policy", "policy_metadata", "save_cvae", "save_policy"]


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


def load_policy(path: str | Path, *, info: dict | None = None) -> ProbabilisticActor:
    """Rebuilds a policy saved by :func:`save_policy` (``torch.load(weights_only=True)``).

    ``path`` is the stem of ``<path>.pt``/``<path>.json``, or a folder holding one
    saved policy (``experts/halfcheetah`` holds ``expert.pt``/``expert.json``).
    ``info``: its metadata when the caller has read it already: ``policy_metadata(path)``,
    taken as given (not read again or checked against ``path``).
    """
    path = _policy_stem(Path(path))
    weights = path.with_suffix(".pt")
    if info is None:
        info = policy_metadata(path)
    if not weights.is_file():
        raise FileNotFoundError(f"expert policy file {weights} not found")
    low = torch.tensor(info["action_low"])
    high = torch.tensor(info["action_high"])
    actor = make_sac_actor(
        info["observation_dim"], Bounded(low, high, shape=low.shape), num_cells=info["num_cells"]
    )
    actor.load_state_dict(load_checkpoint(weights, what="policy weights"))
    return actor


def policy_metadata(path: str | Path) -> dict:
    """The ``<path>.json`` metadata of a policy saved by :func:`save_policy` (``path`` as in :func:`load_policy`)."""
    meta_file = _policy_stem(Path(path)).with_suffix(".json")
    if not meta_file.is_file():
        raise FileNotFoundError(f"expert policy file {meta_file} not found")
    info = json.loads(meta_file.read_text())
    if not isinstance(info, dict):
        raise ValueError(f"{meta_file} must hold a JSON object (the policy's metadata)")
    return info


def _policy_stem(path: Path) -> Path:
    """``path`` itself, or the one saved policy (``<name>.pt`` + ``<name>.json``) in folder ``path``."""
    if not path.is_dir():
        return path
    stems = sorted(p.with_suffix("") for p in path.glob("*.pt") if p.with_suffix(".json").is_file())
    preferred = [s for s in stems if s.name == "expert"]
    if preferred or len(stems) == 1:
        return (preferred or stems)[0]
    found = ", ".join(s.name for s in stems) or "no <name>.pt + <name>.json pair"
    raise FileNotFoundError(
        f"{path} is a folder: pass the policy's stem (for example {path / 'expert'}); found {found}"
    )


def save_cvae(cvae: ActionCVAE, path: str | Path, *, metadata: dict | None = None) -> Path:
    """Writes ``<path>.pt`` (state dict of tensors) and ``<path>.json`` (architecture, metadata).

    Examples:
        >>> import tempfile
        >>> cvae = ActionCVAE(3, 2, latent_dim=2, num_cells=(8,))
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = save_cvae(cvae, d + "/cvae", metadata={"env": "ArmReach-2"})
        ...     again = load_cvae(d + "/cvae")
        ...     again.num_cells, torch.equal(again.decoder[0].weight, cvae.decoder[0].weight)
        ((8,), True)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    info = {
        "observation_dim": cvae.observation_dim,
        "action_dim": cvae.action_dim,
        "latent_dim": cvae.latent_dim,
        "num_cells": list(cvae.num_cells),
        "activation": cvae.activation_class.__name__,
        "action_low": (cvae.action_loc - cvae.action_scale).tolist(),
        "action_high": (cvae.action_loc + cvae.action_scale).tolist(),
        "latent_bound": cvae.latent_bound,
        **(metadata or {}),
    }
    torch.save(cvae.state_dict(), path.with_suffix(".pt"))
    path.with_suffix(".json").write_text(json.dumps(info, indent=2))
    return path


def load_cvae(path: str | Path) -> ActionCVAE:
    """Rebuilds a CVAE saved by :func:`save_cvae` (``torch.load(weights_only=True)``), in eval mode."""
    return load_cvae_with_metadata(path)[0]


def load_cvae_with_metadata(path: str | Path) -> tuple[ActionCVAE, dict]:
    """:func:`load_cvae`, and the ``<path>.json`` it was rebuilt from (architecture and the
    metadata given to :func:`save_cvae`), read once."""
    path = Path(path)
    meta_file, weights = path.with_suffix(".json"), path.with_suffix(".pt")
    for f in (meta_file, weights):
        if not f.is_file():
            raise FileNotFoundError(f"CVAE file {f} not found")
    info = json.loads(meta_file.read_text())
    activation = getattr(nn, str(info.get("activation", "LeakyReLU")), None)
    if not (isinstance(activation, type) and issubclass(activation, nn.Module)):
        raise ValueError(f"{meta_file}: unknown activation {info.get('activation')!r}")
    cvae = ActionCVAE(
        info["observation_dim"],
        info["action_dim"],
        latent_dim=info["latent_dim"],
        num_cells=info["num_cells"],
        activation_class=activation,
        action_low=torch.tensor(info["action_low"]),
        action_high=torch.tensor(info["action_high"]),
        latent_bound=info["latent_bound"],
    )
    cvae.load_state_dict(load_checkpoint(weights, what="CVAE weights"))
    return cvae.eval(), info
