"""Run checkpoints: ``torch.save`` written atomically, read back with ``weights_only=True``."""

from __future__ import annotations

from pathlib import Path

import torch

__all__ = ["load_checkpoint", "save_checkpoint"]


def save_checkpoint(path: str | Path, state: dict) -> None:
    """Writes ``state`` (tensors, numbers, state dicts) atomically: a crash never leaves half a file."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    tmp.replace(path)


def load_checkpoint(path: str | Path) -> dict:
    """Reads a checkpoint written by :func:`save_checkpoint` with ``weights_only=True``."""
    return torch.load(path, map_location="cpu", weights_only=True)
