"""TorchRL loggers of a run: CSV, wandb (offline or online) or none."""

from __future__ import annotations

from pathlib import Path

from torchrl.record.loggers import CSVLogger

__all__ = ["make_logger"]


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
