"""Expert data (demonstrations on disk, expert policy files) and fast replay sampling."""

from torchrl_lapal.data.demonstrations import (
    TRANSITION_KEYS,
    DemonstrationError,
    collect_demonstrations,
    episode_returns,
    load_demonstrations,
    save_demonstrations,
)
from torchrl_lapal.data.policies import load_cvae, load_policy, save_cvae, save_policy
from torchrl_lapal.data.sampling import UniformStorageSampler

__all__ = [
    "TRANSITION_KEYS",
    "DemonstrationError",
    "UniformStorageSampler",
    "collect_demonstrations",
    "episode_returns",
    "load_cvae",
    "load_demonstrations",
    "load_policy",
    "save_cvae",
    "save_demonstrations",
    "save_policy",
]
