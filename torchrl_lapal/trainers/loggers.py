"""TorchRL loggers of a run: CSV, wandb (offline or online) or none; means of logged scalars."""

from __future__ import annotations

from pathlib import Path

from tensordict import TensorDictBase
from torch import Tensor
from torchrl.record.loggers import CSVLogger

__all__ = ["ScalarMeans", "make_logger"]


class ScalarMeans:
    """Means of the scalar entries of a stream of TensorDicts (the losses of every update).

    :meth:`add` keeps running sums as tensors, so it does not wait for the device;
    :meth:`pop` returns the means since the last pop (as floats) and starts over.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> means = ScalarMeans()
        >>> means.add(TensorDict({"loss": torch.tensor(1.0)}))
        >>> means.add(TensorDict({"loss": torch.tensor(3.0)}))
        >>> means.count, means.pop(), means.count
        (2, {'loss': 2.0}, 0)
    """

    def __init__(self) -> None:
        self._sums: dict[str, Tensor] = {}
        self._counts: dict[str, int] = {}
        #: TensorDicts added since the last :meth:`pop`.
        self.count = 0

    def add(self, values: TensorDictBase | None) -> None:
        if values is None or values.is_empty():
            return
        for key, value in values.items(include_nested=True, leaves_only=True):
            name = "/".join(key) if isinstance(key, tuple) else key
            value = value.detach().float()
            if value.ndim:
                value = value.mean()
            if name in self._sums:
                self._sums[name] += value
            else:  # a copy: a compiled step may hand out buffers its next call overwrites
                self._sums[name] = value.clone()
            self._counts[name] = self._counts.get(name, 0) + 1
        self.count += 1

    def pop(self) -> dict[str, float]:
        out = {k: float(v) / self._counts[k] for k, v in self._sums.items()}
        self._sums, self._counts, self.count = {}, {}, 0
        return out


def make_logger(
    kind: str,
    run_dir: str | Path,
    name: str,
    *,
    wandb_mode: str = "offline",
    config: dict | None = None,
):
    """TorchRL logger: ``csv`` (under ``run_dir/logs``), ``wandb`` (offline or online) or ``none``."""
    if kind == "csv":
        return CSVLogger(exp_name="logs", log_dir=str(run_dir))
    if kind == "wandb":
        from torchrl.record.loggers import WandbLogger

        return WandbLogger(
            exp_name=name,
            save_dir=str(run_dir),
            project="torchrl_lapal",
            offline=wandb_mode == "offline",
            config=config or {},
        )
    if kind == "none":
        return None
    raise ValueError(f"logger must be csv, wandb or none, got {kind!r}")
