"""What persists on disk (demonstrations, policies, CVAEs, checkpoints, replay buffers) and fast replay sampling."""

from torchrl_lapal.data.checkpoints import (
    CheckpointError,
    load_checkpoint,
    read_verified_text,
    save_checkpoint,
    write_verified_text,
)
from torchrl_lapal.data.demonstrations import (
    TRANSITION_KEYS,
    DemonstrationError,
    check_action_bounds,
    collect_demonstrations,
    episode_returns,
    load_demonstrations,
    load_or_collect_demonstrations,
    save_demonstrations,
)
from torchrl_lapal.data.finite import MAX_ABS, NonFiniteError, check_finite, find_non_finite
from torchrl_lapal.data.memmap import UnsafeFolderError, load_tensor_folder
from torchrl_lapal.data.policies import (
    load_cvae,
    load_cvae_with_metadata,
    load_policy,
    policy_metadata,
    save_cvae,
    save_policy,
)
from torchrl_lapal.data.replay_io import load_replay_buffer, restore_replay, save_replay_buffer
from torchrl_lapal.data.run_folder import RunFolderError, RunLock, claim_run_folder
from torchrl_lapal.data.sampling import UniformStorageSampler

__all__ = [
    "MAX_ABS",
    "TRANSITION_KEYS",
    "CheckpointError",
    "DemonstrationError",
    "NonFiniteError",
    "RunFolderError",
    "RunLock",
    "UniformStorageSampler",
    "UnsafeFolderError",
    "check_action_bounds",
    "check_finite",
    "claim_run_folder",
    "collect_demonstrations",
    "episode_returns",
    "find_non_finite",
    "load_checkpoint",
    "load_cvae",
    "load_cvae_with_metadata",
    "load_demonstrations",
    "load_or_collect_demonstrations",
    "load_policy",
    "load_replay_buffer",
    "load_tensor_folder",
    "policy_metadata",
    "read_verified_text",
    "restore_replay",
    "save_checkpoint",
    "save_cvae",
    "save_demonstrations",
    "save_policy",
    "save_replay_buffer",
    "write_verified_text",
]
