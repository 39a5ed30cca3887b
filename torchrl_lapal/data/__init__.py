"""Expert data: demonstrations on disk and expert policy files."""

from torchrl_lapal.data.demonstrations import (
    DemonstrationError,
    collect_demonstrations,
    episode_returns,
    load_demonstrations,
    save_demonstrations,
)
from torchrl_lapal.data.policies import load_policy, save_policy

__all__ = [
    "DemonstrationError",
    "collect_demonstrations",
    "episode_returns",
    "load_demonstrations",
    "load_policy",
    "save_demonstrations",
    "save_policy",
]
