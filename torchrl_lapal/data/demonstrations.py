"""Expert demonstrations: collect, save (memory-mapped, no pickle) and load with validation."""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_lapal.data.finite import MAX_ABS, find_non_finite
from torchrl_lapal.data.memmap import load_tensor_folder

__all__ = [
    "DemonstrationError",
    "check_action_bounds",
    "collect_demonstrations",
    "load_demonstrations",
    "load_or_collect_demonstrations",
    "save_demonstrations",
]

FORMAT_VERSION = 1
_METADATA = "demonstrations.json"
_DATA = "data"
# What one transition holds for SAC and the discriminator; replay buffers store these.
#: The keys of a stored transition (demonstrations and the example's replay buffer).
TRANSITION_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
)
REQUIRED_KEYS = (*TRANSITION_KEYS, "episode")


class DemonstrationError(ValueError):
    """A demonstration file is missing, incomplete or corrupt."""


def collect_demonstrations(
    env: EnvBase,
    policy: Callable[[TensorDictBase], TensorDictBase],
    num_episodes: int,
    *,
    max_steps: int = 1000,
    exploration_type: ExplorationType = ExplorationType.DETERMINISTIC,
) -> TensorDict:
    """Rolls out ``policy`` for ``num_episodes`` episodes and returns flat transitions.

    ``env`` may be batched (``batch_size=[B]``): ``ceil(num_episodes / B)`` rollouts
    of up to ``max_steps`` steps are run and exactly ``num_episodes`` episodes kept.
    Each rollout stops once every sub-env is done; steps after a sub-env's
    first done are dropped.

    Args:
        env (EnvBase): the env, batched or not.
        policy (callable): a TensorDict policy writing ``"action"``.
        num_episodes (int): episodes to keep.

    Keyword Args:
        max_steps (int, optional): rollout length cap. Defaults to ``1000``.
        exploration_type (ExplorationType, optional): Defaults to ``DETERMINISTIC``.

    Returns:
        A TensorDict with batch ``[num_transitions]``: ``observation``, ``action``,
        ``("next", ...)`` entries and ``episode`` (int64 episode index).

    Examples:
        >>> from tensordict.nn import TensorDictModule
        >>> from torchrl_lapal import ArmReachEnv, ArmReachExpert
        >>> env = ArmReachEnv(4, batch_size=[4], horizon=10, seed=0)
        >>> expert = TensorDictModule(ArmReachExpert(env.link_lengths), ["observation"], ["action"])
        >>> demos = collect_demonstrations(env, expert, num_episodes=6)
        >>> demos.batch_size, int(demos["episode"].max())
        (torch.Size([60]), 5)
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}")
    n_par = env.batch_size.numel() if env.batch_size else 1
    episodes: list[TensorDictBase] = []
    with torch.no_grad(), set_exploration_type(exploration_type):
        for _ in range(math.ceil(num_episodes / n_par)):
            data = env.rollout(max_steps, policy, break_when_all_done=True, auto_reset=True)
            data = data.reshape(-1, data.shape[-1]) if data.ndim > 1 else data.unsqueeze(0)
            done = data["next", "done"].squeeze(-1)
            for i in range(data.shape[0]):
                ends = done[i].nonzero()
                length = int(ends[0]) + 1 if len(ends) else data.shape[1]
                episodes.append(data[i, :length])
                if len(episodes) == num_episodes:
                    break
    keep = list(TRANSITION_KEYS)
    out = []
    for idx, ep in enumerate(episodes):
        ep = ep.select(*keep, strict=True)
        ep.set("episode", torch.full(ep.batch_size, idx, dtype=torch.long))
        out.append(ep)
    return torch.cat(out, 0).contiguous()


def episode_returns(demos: TensorDictBase, reward_key=("next", "reward")) -> torch.Tensor:
    """Sum of ``reward_key`` per episode, in episode order."""
    episode = demos["episode"]
    n = int(episode.max()) + 1
    return torch.zeros(n, dtype=torch.float64).index_add_(
        0, episode, demos[reward_key].reshape(-1).to(torch.float64)
    )


def save_demonstrations(
    demos: TensorDictBase, path: str | Path, *, metadata: dict | None = None
) -> Path:
    """Writes demonstrations to a folder as memory-mapped tensors plus a JSON metadata file.

    No pickle is involved: the format is TensorDict's memmap layout (raw tensor
    files and JSON). The metadata records the format version, shapes and dtypes
    (checked on load) and whatever the caller adds (env id, seed, returns).

    Examples:
        >>> import tempfile, torch
        >>> from tensordict import TensorDict
        >>> demos = TensorDict({"observation": torch.zeros(4, 3), "action": torch.zeros(4, 2),
        ...     ("next", "observation"): torch.zeros(4, 3), ("next", "reward"): torch.zeros(4, 1),
        ...     ("next", "done"): torch.zeros(4, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(4, 1, dtype=torch.bool),
        ...     "episode": torch.zeros(4, dtype=torch.long)}, batch_size=[4])
        >>> with tempfile.TemporaryDirectory() as d:
        ...     _ = save_demonstrations(demos, d + "/demos", metadata={"env": "toy"})
        ...     load_demonstrations(d + "/demos").batch_size
        torch.Size([4])
    """
    path = Path(path)
    _validate(demos, source=str(path))
    path.mkdir(parents=True, exist_ok=True)
    if (path / _METADATA).exists():
        raise DemonstrationError(f"{path} already holds demonstrations: choose another folder")
    # Tensors first, under a temporary name; the metadata (what makes the folder
    # demonstrations) last: a kill at any point leaves no half-written demonstrations.
    tmp = path / (_DATA + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    if (path / _DATA).exists():  # tensors of an interrupted save, never listed
        shutil.rmtree(path / _DATA)
    demos.memmap(tmp, num_threads=0)
    tmp.replace(path / _DATA)
    meta = {
        "format_version": FORMAT_VERSION,
        "num_transitions": int(demos.batch_size[0]),
        "num_episodes": int(demos["episode"].max()) + 1,
        "observation_dim": int(demos["observation"].shape[-1]),
        "action_dim": int(demos["action"].shape[-1]),
        "dtypes": {_key_str(k): str(demos.get(k).dtype) for k in REQUIRED_KEYS},
        "sha256": {_key_str(k): _digest(demos.get(k)) for k in REQUIRED_KEYS},
        **(metadata or {}),
    }
    meta_tmp = path / (_METADATA + ".tmp")
    meta_tmp.write_text(json.dumps(meta, indent=2))
    meta_tmp.replace(path / _METADATA)
    return path


def load_demonstrations(
    path: str | Path,
    *,
    observation_dim: int | None = None,
    action_dim: int | None = None,
) -> TensorDict:
    """Loads and validates demonstrations written by :func:`save_demonstrations`.

    Raises :class:`DemonstrationError` with a message naming the problem when the
    folder or its metadata is missing, the format version is unknown, a required
    key is absent, shapes or dtypes disagree (with each other, with the metadata,
    or with ``observation_dim``/``action_dim``), any value is NaN or infinite, or
    a tensor does not match the SHA-256 recorded at save time (truncated or
    modified file), or the folder holds anything but plain tensors (non-tensor
    entries are pickles, and reading them could run code: they are refused unread).

    Examples:
        >>> load_demonstrations("/nonexistent/demos")
        Traceback (most recent call last):
        ...
        torchrl_lapal.data.demonstrations.DemonstrationError: no demonstrations at /nonexistent/demos (missing demonstrations.json)
    """
    path = Path(path)
    meta_file = path / _METADATA
    if not meta_file.is_file():
        raise DemonstrationError(f"no demonstrations at {path} (missing {_METADATA})")
    try:
        meta = json.loads(meta_file.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as err:
        raise DemonstrationError(f"{meta_file}: metadata is not UTF-8 text ({err})") from err
    except json.JSONDecodeError as err:
        raise DemonstrationError(f"{meta_file}: metadata is not valid JSON ({err})") from err
    if not isinstance(meta, dict):
        raise DemonstrationError(
            f"{meta_file}: metadata must be a JSON object, got a {type(meta).__name__}"
        )
    digests = meta.get("sha256")
    missing = [
        _key_str(k)
        for k in REQUIRED_KEYS
        if not isinstance(digests, dict) or _key_str(k) not in digests
    ]
    if missing:
        raise DemonstrationError(
            f"{meta_file}: no SHA-256 checksum for {missing}: a file without them cannot be "
            "verified (write demonstrations with save_demonstrations)"
        )
    if meta.get("format_version") != FORMAT_VERSION:
        raise DemonstrationError(
            f"{meta_file}: unsupported format_version {meta.get('format_version')!r} "
            f"(this version reads {FORMAT_VERSION})"
        )
    try:
        demos = load_tensor_folder(path / _DATA)
    except Exception as err:
        raise DemonstrationError(
            f"{path}: tensor data could not be read ({type(err).__name__}: {err})"
        ) from err
    _validate(demos, source=str(path), meta=meta)
    for name, want in (("observation", observation_dim), ("action", action_dim)):
        got = demos[name].shape[-1]
        if want is not None and got != want:
            raise DemonstrationError(f"{path}: '{name}' has dimension {got}, expected {want}")
    return demos.to_tensordict()


def load_or_collect_demonstrations(
    path: str | Path,
    env: EnvBase,
    policy: Callable,
    num_episodes: int,
    *,
    max_steps: int,
    metadata: dict | None = None,
) -> tuple[TensorDict, bool]:
    """The demonstrations of folder ``path``, collected and written there first if absent.

    ``path`` may also be ``"minari:<dataset id>"``: a local Minari dataset, imported with
    :func:`~torchrl_lapal.data.minari_io.import_minari` and checked the same way.

    A folder that exists is loaded and validated (:func:`load_demonstrations`) against
    ``env``'s action width; otherwise ``num_episodes`` episodes of ``policy`` in ``env``
    are collected (:func:`collect_demonstrations`) and saved with ``metadata`` plus their
    mean return. Loaded demonstrations must fit ``env``: observation and action widths,
    and actions inside its action bounds (:func:`check_action_bounds`), checked before
    any training. Collection draws from a fork of torch's global random stream, so the
    rest of a run is the same whether its demonstrations were cached or collected.
    Returns the demonstrations and whether they were loaded.
    """
    action_dim = env.action_spec.shape[-1]
    observation_dim = env.observation_spec["observation"].shape[-1]
    if str(path).startswith("minari:"):  # a local Minari dataset (data.minari_io)
        from torchrl_lapal.data.minari_io import import_minari

        demos = import_minari(str(path)[len("minari:") :])
        for name, want in (("observation", observation_dim), ("action", action_dim)):
            if demos[name].shape[-1] != want:
                raise DemonstrationError(
                    f"{path}: {name!r} has dimension {demos[name].shape[-1]}, expected {want}"
                )
        check_action_bounds(demos, env, source=str(path))
        return demos, True
    path = Path(path)
    if (path / _METADATA).is_file():
        demos = load_demonstrations(path, observation_dim=observation_dim, action_dim=action_dim)
        check_action_bounds(demos, env, source=str(path))
        return demos, True
    # The collection's random numbers (a noisy expert, random resets) come from a fork of
    # the global stream: what follows draws the same numbers whether demos were cached.
    with torch.random.fork_rng(devices=[]):
        demos = collect_demonstrations(env, policy, num_episodes, max_steps=max_steps)
    meta = {**(metadata or {}), "mean_return": float(episode_returns(demos).mean())}
    save_demonstrations(demos, path, metadata=meta)
    return demos, False


def check_action_bounds(
    demos: TensorDictBase, env: EnvBase, *, source: str, tolerance: float = 1e-4
) -> None:
    """Raises :class:`DemonstrationError` if an action lies outside ``env``'s action bounds.

    Names the first offending transition, its action dimension, the value and the
    bounds. Unbounded action specs are not checked.
    """
    space = getattr(env.action_spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is None or high is None:
        return
    low = low.reshape(-1, low.shape[-1])[0].to(demos["action"].dtype)
    high = high.reshape(-1, high.shape[-1])[0].to(demos["action"].dtype)
    action = demos["action"]
    outside = (action < low - tolerance) | (action > high + tolerance)
    if bool(outside.any()):
        row, dim = (int(i) for i in outside.nonzero()[0])
        raise DemonstrationError(
            f"{source}: action {dim} of transition {row} is {float(action[row, dim]):g}, "
            f"outside the env's bounds [{float(low[dim]):g}, {float(high[dim]):g}] "
            f"({int(outside.any(-1).sum())} transitions out of bounds): demonstrations of "
            "another env or controller?"
        )


def _digest(tensor: torch.Tensor) -> str:
    return hashlib.sha256(tensor.contiguous().cpu().numpy().tobytes()).hexdigest()


def _key_str(key) -> str:
    return ".".join(key) if isinstance(key, tuple) else key


def _validate(demos: TensorDictBase, *, source: str, meta: dict | None = None) -> None:
    if demos.batch_dims != 1 or demos.batch_size[0] == 0:
        raise DemonstrationError(
            f"{source}: expected a non-empty flat batch of transitions, got batch_size {tuple(demos.batch_size)}"
        )
    keys = set(demos.keys(True, True))
    for key in REQUIRED_KEYS:
        if key not in keys:
            raise DemonstrationError(f"{source}: missing key {_key_str(key)!r}")
    n = demos.batch_size[0]
    obs, next_obs = demos["observation"], demos["next", "observation"]
    if obs.shape != next_obs.shape:
        raise DemonstrationError(
            f"{source}: 'observation' {tuple(obs.shape)} and 'next.observation' "
            f"{tuple(next_obs.shape)} differ in shape"
        )
    for key in REQUIRED_KEYS:
        value = demos.get(key)
        name = _key_str(key)
        if key in ("episode",):
            if value.dtype != torch.long or value.shape != (n,):
                raise DemonstrationError(f"{source}: {name!r} must be int64 of shape ({n},)")
        elif key[-1] in ("done", "terminated"):
            if value.dtype != torch.bool:
                raise DemonstrationError(f"{source}: {name!r} must be bool, got {value.dtype}")
        else:
            if not value.dtype.is_floating_point:
                raise DemonstrationError(
                    f"{source}: {name!r} must be floating point, got {value.dtype}"
                )
            if not bool((value.abs() <= MAX_ABS).all()):
                bad = int((~(value.abs() <= MAX_ABS)).sum())
                first = find_non_finite(demos, [key])
                raise DemonstrationError(
                    f"{source}: {name!r} holds {bad} non-finite values (NaN, inf or "
                    f"|x| > {MAX_ABS:g}); the first: {first}"
                )
    if meta is not None:
        if meta.get("num_transitions") != n:
            raise DemonstrationError(
                f"{source}: metadata says {meta.get('num_transitions')} transitions, data holds {n}"
            )
        for name in ("observation", "action"):
            want = meta.get(f"{name}_dim")
            if want is not None and demos[name].shape[-1] != want:
                raise DemonstrationError(
                    f"{source}: {name!r} has dimension {demos[name].shape[-1]}, metadata says {want}"
                )
        for name, dtype in meta.get("dtypes", {}).items():
            key = tuple(name.split(".")) if "." in name else name
            if str(demos.get(key).dtype) != dtype:
                raise DemonstrationError(
                    f"{source}: {name!r} has dtype {demos.get(key).dtype}, metadata says {dtype}"
                )
        for name, digest in meta.get("sha256", {}).items():
            key = tuple(name.split(".")) if "." in name else name
            if _digest(demos.get(key)) != digest:
                raise DemonstrationError(
                    f"{source}: {name!r} does not match its checksum (file truncated or modified)"
                )
