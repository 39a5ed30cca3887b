"""Evaluation: deterministic episodes (return and, where the task defines it, success) and ``eval.csv``."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_lapal.data.checkpoints import read_verified_text, write_verified_text
from torchrl_lapal.envs.factory import SuccessFn

__all__ = [
    "EpisodeStats",
    "EvalCurve",
    "evaluate_episodes",
    "evaluate_policy",
    "random_policy",
]


def random_policy(env: EnvBase) -> Callable[[TensorDictBase], TensorDictBase]:
    """Uniform random actions from ``env.action_spec``."""

    def policy(td: TensorDictBase) -> TensorDictBase:
        return td.set("action", env.action_spec.rand())

    return policy


@dataclass
class EpisodeStats:
    """Returns (and successes, where a success test was given) of evaluation episodes."""

    returns: torch.Tensor
    successes: torch.Tensor | None = None

    @property
    def mean(self) -> float:
        return float(self.returns.mean())

    @property
    def std(self) -> float:
        return float(self.returns.std(unbiased=False))

    @property
    def success_rate(self) -> float | None:
        """Share of episodes with a success at some step; ``None`` without a success test."""
        return None if self.successes is None else float(self.successes.double().mean())

    def summary(self) -> dict:
        """``return_mean``, ``return_std``, ``episodes`` and ``success_rate`` (``None`` if unknown)."""
        return {
            "return_mean": self.mean,
            "return_std": self.std,
            "episodes": int(self.returns.numel()),
            "success_rate": self.success_rate,
        }


def evaluate_episodes(
    env: EnvBase,
    policy: Callable[[TensorDictBase], TensorDictBase],
    *,
    num_episodes: int,
    max_steps: int = 1000,
    reward_key=("next", "reward"),
    success_fn: SuccessFn | None = None,
    seed: int | None = None,
) -> EpisodeStats:
    """Undiscounted returns of ``num_episodes`` deterministic episodes, and their successes.

    Batched envs run their sub-envs in parallel; each episode counts up to its first done.
    ``success_fn`` (for example :func:`torchrl_lapal.envs.door_opened`) maps next
    observations to a per-step success flag; an episode succeeds if any of its steps does.
    ``seed`` re-seeds ``env`` first, so calls with the same seed replay the same episodes
    (initial states, goals): evaluations of a policy at different times then differ by
    the policy only.

    Examples:
        >>> from torchrl_lapal.envs import ArmReachEnv
        >>> env = ArmReachEnv(3, batch_size=[4], seed=0)
        >>> stats = evaluate_episodes(env, random_policy(env), num_episodes=4, max_steps=50,
        ...                           success_fn=lambda obs: obs[..., 0] > 10.0)
        >>> stats.returns.shape, stats.success_rate
        (torch.Size([4]), 0.0)
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}")
    if seed is not None:
        env.set_seed(seed)
    returns: list[torch.Tensor] = []
    successes: list[torch.Tensor] = []
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        while len(returns) < num_episodes:
            data = env.rollout(max_steps, policy, break_when_all_done=True, auto_reset=True)
            data = data.reshape(-1, data.shape[-1]) if data.ndim > 1 else data.unsqueeze(0)
            done = data["next", "done"].squeeze(-1)
            # Mask out everything after each sub-env's first done.
            alive = (done.long().cumsum(-1) - done.long()) == 0
            rewards = data.get(reward_key).squeeze(-1) * alive
            returns.extend(rewards.sum(-1).double().unbind(0))
            if success_fn is not None:
                hit = success_fn(data["next", "observation"]) & alive
                successes.extend(hit.any(-1).unbind(0))
    return EpisodeStats(
        torch.stack(returns[:num_episodes]),
        torch.stack(successes[:num_episodes]) if success_fn is not None else None,
    )


def evaluate_policy(
    env: EnvBase,
    policy: Callable[[TensorDictBase], TensorDictBase],
    *,
    num_episodes: int,
    max_steps: int = 1000,
    reward_key=("next", "reward"),
    seed: int | None = None,
) -> tuple[float, float]:
    """Mean and std of the undiscounted return over ``num_episodes`` deterministic episodes.

    The return-only form of :func:`evaluate_episodes`.

    Examples:
        >>> from torchrl_lapal.envs import ArmReachEnv
        >>> env = ArmReachEnv(3, batch_size=[4], seed=0)
        >>> mean, std = evaluate_policy(env, random_policy(env), num_episodes=4, max_steps=50)
        >>> mean < 0
        True
    """
    stats = evaluate_episodes(
        env,
        policy,
        num_episodes=num_episodes,
        max_steps=max_steps,
        reward_key=reward_key,
        seed=seed,
    )
    return stats.mean, stats.std


class EvalCurve:
    """Evaluations of a run, normalized with the expert and random returns, kept as ``eval.csv``.

    ``success_rate`` is written where the task has a success test and left empty otherwise.

    Examples:
        >>> import tempfile
        >>> with tempfile.TemporaryDirectory() as d:
        ...     curve = EvalCurve(d + "/eval.csv", expert_return=-5.0, random_return=-40.0)
        ...     curve.add(1000, -12.0, 3.0, success_rate=0.75)
        ...     round(curve.normalized(-12.0), 3), EvalCurve.read(d + "/eval.csv")
        (0.8, [(1000, -12.0, 3.0)])
    """

    HEADER = (
        "env_frames,return_mean,return_std,normalized_return,expert_return,random_return,wall_s,"
        "success_rate"
    )

    def __init__(
        self, path: str | Path, *, expert_return: float | None, random_return: float | None
    ) -> None:
        self.path = Path(path)
        self.expert_return = expert_return
        self.random_return = random_return
        self.rows: list[tuple[int, float, float]] = []
        #: Seconds of the run (all its sessions) at each evaluation; ``None`` where unknown.
        self.walls: list[float | None] = []
        #: Success rate at each evaluation; ``None`` where the task has no success test.
        self.success: list[float | None] = []

    def normalized(self, ret: float) -> float:
        """``(ret - random) / (expert - random)``; NaN without reference returns (expert training)."""
        if self.expert_return is None or self.random_return is None:
            return float("nan")
        return (ret - self.random_return) / (self.expert_return - self.random_return)

    def add(
        self,
        frames: int,
        mean: float,
        std: float,
        wall_s: float | None = None,
        success_rate: float | None = None,
    ) -> None:
        """Appends an evaluation and rewrites the CSV (small, so a crash loses nothing)."""
        self.rows.append((int(frames), float(mean), float(std)))
        self.walls.append(None if wall_s is None else float(wall_s))
        self.success.append(None if success_rate is None else float(success_rate))

        def cell(x: float | None, fmt: str = ".4f") -> str:  # unknown values stay empty
            return "" if x is None or x != x else format(x, fmt)

        lines = [self.HEADER] + [
            f"{f},{m:.4f},{s:.4f},{cell(self.normalized(m))},{cell(self.expert_return)},"
            f"{cell(self.random_return)},{cell(w, '.1f')},{cell(p)}"
            for (f, m, s), w, p in zip(self.rows, self.walls, self.success, strict=True)
        ]
        # replaced whole, with a digest file: a kill never empties it, a change is detected
        write_verified_text(self.path, "\n".join(lines) + "\n")

    def last_is_best(self) -> bool:
        """Whether the latest evaluation's mean return beats every earlier one (ties do not).

        Examples:
            >>> curve = EvalCurve("/dev/null", expert_return=None, random_return=None)
            >>> curve.rows = [(0, 1.0, 0.0), (100, 3.0, 0.0)]
            >>> curve.last_is_best()
            True
            >>> curve.rows.append((200, 3.0, 0.0))
            >>> curve.last_is_best()
            False
        """
        if not self.rows:
            return False
        *earlier, (_, last, _) = self.rows
        return all(last > mean for _, mean, _ in earlier)

    def restore(self, up_to_frames: int) -> None:
        """Reloads this curve's rows (wall times, success rates) up to ``up_to_frames`` from its CSV.

        Raises ``ValueError`` naming the file and line when a row cannot be read (a
        damaged file: a resume would otherwise restart or garble the curve).
        """
        rows, walls, success = [], [], []
        text = read_verified_text(self.path)
        reader = csv.DictReader(io.StringIO(text, newline=""))
        if reader.fieldnames is None or "env_frames" not in reader.fieldnames:
            raise ValueError(f"{self.path} has no eval.csv header: the file is damaged")
        for r in reader:
            try:
                frames = int(r["env_frames"])
                row = (frames, float(r["return_mean"]), float(r["return_std"]))
                wall = float(r["wall_s"]) if r.get("wall_s") else None
                rate = float(r["success_rate"]) if r.get("success_rate") else None
            except (TypeError, ValueError, KeyError) as err:
                raise ValueError(
                    f"{self.path}, line {reader.line_num}: cannot read the row ({err}); "
                    "the file is damaged: restore it or start the run over"
                ) from err
            if frames <= up_to_frames:
                rows.append(row)
                walls.append(wall)
                success.append(rate)
        self.rows, self.walls, self.success = rows, walls, success

    @staticmethod
    def read(path: str | Path) -> list[tuple[int, float, float]]:
        """The ``(frames, mean, std)`` rows of an existing ``eval.csv``."""
        with open(path, newline="") as f:
            return [
                (int(r["env_frames"]), float(r["return_mean"]), float(r["return_std"]))
                for r in csv.DictReader(f)
            ]
