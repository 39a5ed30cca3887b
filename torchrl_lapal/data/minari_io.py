"""Demonstrations to and from Minari datasets (the D4RL successor), offline.

Minari stores episodes (observations with one more entry than actions, rewards,
terminations, truncations) under ``$MINARI_DATASETS_PATH`` (default
``~/.minari/datasets``), where TorchRL's ``MinariExperienceReplay`` also reads them.
:func:`export_minari` writes this package's demonstrations there;
:func:`import_minari` reads a local dataset back into demonstrations, through the same
validation as :func:`~torchrl_lapal.data.load_demonstrations` (keys, dtypes, shapes,
finite values). Nothing is downloaded. Needs the ``minari`` extra
(``pip install -e ".[minari]"``).

``examples/lapal_sac.py demos.path=minari:<dataset id>`` trains on a local dataset.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_lapal.data.demonstrations import DemonstrationError, _validate

__all__ = ["MINARI_PREFIX", "export_minari", "import_minari"]

#: ``demos.path`` values with this prefix name a local Minari dataset.
MINARI_PREFIX = "minari:"


def _minari():
    try:
        import minari
    except ImportError as err:  # pragma: no cover - exercised without the extra
        raise ImportError(
            'Minari datasets need the minari package: pip install -e ".[minari]"'
        ) from err
    return minari


def _box(low: torch.Tensor | float, high: torch.Tensor | float, shape: tuple[int, ...]):
    import gymnasium

    lows = np.broadcast_to(np.asarray(low, dtype=np.float32), shape)
    highs = np.broadcast_to(np.asarray(high, dtype=np.float32), shape)
    return gymnasium.spaces.Box(low=lows, high=highs, dtype=np.float32)


def export_minari(
    demos: TensorDictBase,
    dataset_id: str,
    *,
    action_low: torch.Tensor | float = -1.0,
    action_high: torch.Tensor | float = 1.0,
    env_id: str | None = None,
    description: str | None = None,
) -> str:
    """Writes ``demos`` as the local Minari dataset ``dataset_id`` (``"<namespace>/<name>-v<N>"``).

    Each episode becomes a Minari episode: its observations followed by the last
    ``("next", "observation")``, its actions, rewards, terminations and truncations (the
    last step of an episode that ended without terminating is a truncation). The action
    space is a box of ``action_low``/``action_high``; the observation space is unbounded.
    ``env_id`` is recorded as the dataset's env (a gymnasium id); nothing is uploaded.
    Returns the dataset id.
    """
    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    _validate(demos, source=dataset_id)
    obs_dim, act_dim = demos["observation"].shape[-1], demos["action"].shape[-1]
    buffers = []
    for i in range(int(demos["episode"].max()) + 1):
        ep = demos[demos["episode"] == i]
        n = ep.shape[0]
        observations = torch.cat([ep["observation"], ep["next", "observation"][-1:]]).numpy()
        terminated = ep["next", "terminated"].reshape(n).numpy()
        truncated = np.zeros(n, dtype=bool)
        truncated[-1] = not terminated[-1]
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=observations.astype(np.float32),
                actions=ep["action"].numpy().astype(np.float32),
                rewards=ep["next", "reward"].reshape(n).numpy().astype(np.float64).tolist(),
                terminations=terminated.tolist(),
                truncations=truncated.tolist(),
                infos={},
            )
        )
    minari.create_dataset_from_buffers(
        dataset_id,
        buffers,
        env=env_id,
        action_space=_box(action_low, action_high, (act_dim,)),
        observation_space=_box(-np.inf, np.inf, (obs_dim,)),
        algorithm_name="torchrl_lapal demonstrations",
        description=description or "Expert demonstrations exported by torchrl_lapal",
    )
    return dataset_id


def import_minari(dataset_id: str) -> TensorDict:
    """The local Minari dataset ``dataset_id`` as demonstrations (validated, never downloaded).

    Raises:
        DemonstrationError: the dataset is not local, its observations or actions are not
            flat boxes, or its data fails the demonstrations' checks.
    """
    minari = _minari()
    if dataset_id not in minari.list_local_datasets():
        raise DemonstrationError(
            f"no local Minari dataset {dataset_id!r} (in $MINARI_DATASETS_PATH or "
            "~/.minari/datasets); datasets are never downloaded here"
        )
    dataset = minari.load_dataset(dataset_id, download=False)
    parts = []
    for i, ep in enumerate(dataset.iterate_episodes()):
        obs, act = np.asarray(ep.observations), np.asarray(ep.actions)
        if obs.ndim != 2 or act.ndim != 2:
            raise DemonstrationError(
                f"Minari dataset {dataset_id!r}: episode {ep.id} has observations of shape "
                f"{obs.shape} and actions of shape {act.shape}; flat boxes are needed"
            )
        n = act.shape[0]
        terminated = torch.as_tensor(np.asarray(ep.terminations), dtype=torch.bool).reshape(n, 1)
        truncated = torch.as_tensor(np.asarray(ep.truncations), dtype=torch.bool).reshape(n, 1)
        parts.append(
            TensorDict(
                {
                    "observation": torch.as_tensor(obs[:-1], dtype=torch.float32),
                    "action": torch.as_tensor(act, dtype=torch.float32),
                    "episode": torch.full((n,), i, dtype=torch.long),
                    ("next", "observation"): torch.as_tensor(obs[1:], dtype=torch.float32),
                    ("next", "reward"): torch.as_tensor(
                        np.asarray(ep.rewards), dtype=torch.float32
                    ).reshape(n, 1),
                    ("next", "terminated"): terminated,
                    ("next", "done"): terminated | truncated,
                },
                batch_size=[n],
            )
        )
    if not parts:
        raise DemonstrationError(f"Minari dataset {dataset_id!r} holds no episodes")
    demos = torch.cat(parts, 0)
    _validate(demos, source=f"Minari dataset {dataset_id!r}")
    return demos
