"""The collect / store / update / evaluate loop shared by the training scripts."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase, Transform, TransformedEnv
from tqdm.auto import tqdm

from torchrl_lapal.data.finite import check_finite
from torchrl_lapal.envs.factory import make_base_env
from torchrl_lapal.trainers.loggers import ScalarMeans

#: What :class:`OffPolicyLoop` checks in every collected batch before storing it.
COLLECTED_KEYS: tuple = (("next", "observation"), ("next", "reward"), "observation")

__all__ = ["OffPolicyLoop", "collector_from_config", "make_collector"]


def whole_batches(frames: int, frames_per_batch: int) -> int:
    """``frames`` rounded up to whole batches, as TorchRL's collectors count them.

    Examples:
        >>> whole_batches(100, 64), whole_batches(128, 64), whole_batches(0, 64)
        (128, 128, 0)
    """
    return -(-frames // frames_per_batch) * frames_per_batch


def collection_budget(
    frames: int,
    total_frames: int,
    frames_per_batch: int,
    init_random_frames: int,
    resumed: bool,
    workers: int = 1,
) -> tuple[int, int] | None:
    """The frames a collector still has to gather and how many of them are random, or
    ``None`` when ``frames`` already reached ``total_frames``.

    Both are whole batches. A fresh run starts with ``init_random_frames`` random actions,
    shared among ``workers`` (each worker's share rounded up to its whole batches, as each
    of TorchRL's remote collectors counts its own); a resumed run acts with its policy at
    once.

    Examples:
        >>> collection_budget(0, 100, 64, 10, resumed=False)
        (128, 64)
        >>> collection_budget(0, 1000, 64, 100, resumed=False, workers=2)
        (1024, 128)
        >>> collection_budget(500, 1000, 64, 100, resumed=True), collection_budget(1000, 1000, 64, 0, True)
        ((512, 0), None)
    """
    if frames >= total_frames:
        return None
    share = -(-init_random_frames // workers)
    random_frames = 0 if resumed else whole_batches(share, frames_per_batch) * workers
    return whole_batches(total_frames - frames, frames_per_batch), random_frames


def make_collector(
    env: EnvBase,
    policy,
    *,
    frames: int,
    total_frames: int,
    frames_per_batch: int,
    init_random_frames: int,
    resumed: bool,
    device="cpu",
) -> Collector | None:
    """TorchRL's ``Collector`` for the frames left (``None`` when none are).

    A fresh run starts with ``init_random_frames`` uniform random actions; a resumed
    run acts with its restored policy from the first frame. Both counts are rounded up
    to whole batches here (:func:`collection_budget`), as the collector would do (with a
    warning) itself.

    Examples:
        >>> from torchrl_lapal.envs import ArmReachEnv
        >>> env = ArmReachEnv(2, batch_size=[4], seed=0)
        >>> c = make_collector(env, None, frames=0, total_frames=100, frames_per_batch=64,
        ...                    init_random_frames=10, resumed=False)
        >>> c.total_frames, c.init_random_frames
        (128, 64)
    """
    budget = collection_budget(frames, total_frames, frames_per_batch, init_random_frames, resumed)
    if budget is None:
        return None
    frames_left, random_frames = budget
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=frames_left,
        init_random_frames=random_frames,
        device=device,
        # The actors here need no InitTracker (no recurrent state): keep the env as given.
        auto_register_policy_transforms=False,
    )


def collector_from_config(
    cfg,
    env_name: str,
    policy,
    *,
    seed: int,
    frames: int,
    resumed: bool,
    transform: Transform | None = None,
    decoder_of=None,
    device="cpu",
    **base_kwargs,
):
    """The run's collector as a ``collector`` config group asks: local or on Ray.

    ``collector.backend=local``: :func:`make_collector` on ``num_envs`` envs of
    :func:`~torchrl_lapal.envs.make_base_env` (behind ``transform``), seeded ``seed``.
    ``collector.backend=ray``: :func:`~torchrl_lapal.trainers.distributed.make_ray_collector`
    with ``ray_workers`` workers, each building the same envs from an
    :class:`~torchrl_lapal.trainers.distributed.EnvFactory` with its own seed (worker 0
    gets ``seed``); ``decoder_of`` is the CVAE whose decoder trains (task-aware LAPAL).
    ``base_kwargs`` go to :func:`make_base_env`. ``None`` when no frames are left.

    Examples:
        >>> from torchrl_lapal.trainers.configs import CollectorConfig
        >>> c = collector_from_config(CollectorConfig(total_frames=128, num_envs=4), "ArmReach-3",
        ...                           None, seed=0, frames=0, resumed=False)
        >>> type(c).__name__, c.env.batch_size
        ('Collector', torch.Size([4]))
    """
    budget = {
        "frames": frames,
        "total_frames": cfg.total_frames,
        "frames_per_batch": cfg.frames_per_batch,
        "init_random_frames": cfg.init_random_frames,
        "resumed": resumed,
    }
    if cfg.backend == "ray":
        from torchrl_lapal.trainers.distributed import (
            EnvFactory,
            make_ray_collector,
            worker_seeds,
        )

        options = cfg.ray_options()
        factories = [
            EnvFactory(
                env_name,
                num_envs=cfg.num_envs,
                seed=worker_seed,
                transform=transform,
                device=device,
                **base_kwargs,
            )
            for worker_seed in worker_seeds(seed, options.workers)
        ]
        return make_ray_collector(
            factories, policy, **budget, options=options, decoder_of=decoder_of
        )
    if frames >= cfg.total_frames:
        return None
    env = make_base_env(env_name, num_envs=cfg.num_envs, seed=seed, device=device, **base_kwargs)
    if transform is not None:
        env = TransformedEnv(env, transform)
    return make_collector(env, policy, **budget, device=device)


class OffPolicyLoop:
    """Collects batches, stores them, runs ``utd`` updates per stored frame, evaluates on a schedule.

    Args:
        collector: the data collector (``None``: nothing left to collect).
        store: adds a collected batch to the replay buffer.
        update: one update (``update(frames)`` returns its losses).
        on_evaluate: called at every evaluation point with the loop (``frames``,
            ``losses``, ``bar``); returning ``True`` stops the loop early.
        on_log: called as ``on_log(loop, means)`` after the first batch at or past each
            multiple of ``log_every_frames`` env frames, and once more when the loop ends
            (budget, early stop or wall time), whenever updates ran since the previous call:
            ``means`` maps each loss to its mean over those updates (``loop.losses`` holds
            the last update's alone). Defaults to ``None``: no such calls.

    Keyword Args:
        frames: env frames already collected (a resumed run's count).
        total_frames: the frame budget.
        learning_starts: no update before this many frames. By default
            :meth:`learning_starts_after` decides from ``init_random_frames``, ``resumed``
            and ``restored_rows``: a fresh run waits for its random frames, a resumed run
            whose replay buffer was restored updates at once, one with an empty buffer
            refills ``init_random_frames`` frames first.
        utd: updates per collected frame.
        eval_every_frames: frames between evaluations (one also runs at the budget).
        log_every_frames: frames between ``on_log`` calls (needed with ``on_log``).
        max_wall_s, run_seconds: stop (after an evaluation) once ``run_seconds()``
            reaches ``max_wall_s``.
        progress, desc: the progress bar.
        finite_keys: entries of every collected batch checked for NaN, inf and absurd
            magnitudes before it is stored (``None``: no check); the losses of the last
            update of each batch are checked too. A bad value stops the loop with a
            :class:`~torchrl_lapal.data.NonFiniteError` naming the key, the sub-env and
            step, and the frame count, before any evaluation or checkpoint sees it.
    """

    def __init__(
        self,
        collector: Collector | None,
        store: Callable[[TensorDictBase], None],
        update: Callable[[int], TensorDictBase],
        on_evaluate: Callable[[OffPolicyLoop], bool | None],
        *,
        frames: int,
        total_frames: int,
        learning_starts: int | None = None,
        init_random_frames: int = 0,
        resumed: bool = False,
        restored_rows: int = 0,
        utd: float,
        eval_every_frames: int,
        on_log: Callable[[OffPolicyLoop, dict[str, float]], None] | None = None,
        log_every_frames: int | None = None,
        max_wall_s: float | None = None,
        run_seconds: Callable[[], float] | None = None,
        progress: bool = True,
        desc: str = "",
        finite_keys: Sequence | None = COLLECTED_KEYS,
    ) -> None:
        if utd <= 0:
            raise ValueError(f"utd must be > 0, got {utd}")
        if eval_every_frames < 1:
            raise ValueError(f"eval_every_frames must be >= 1, got {eval_every_frames}")
        if on_log is not None and (log_every_frames is None or log_every_frames < 1):
            raise ValueError(f"on_log needs log_every_frames >= 1, got {log_every_frames}")
        self.collector = collector
        self.store = store
        self.update = update
        self.on_evaluate = on_evaluate
        self.frames = frames
        self.total_frames = total_frames
        if learning_starts is None:
            learning_starts = self.learning_starts_after(
                frames,
                resumed=resumed,
                restored_rows=restored_rows,
                init_random_frames=init_random_frames,
            )
        self.learning_starts = learning_starts
        self.utd = utd
        self.eval_every_frames = eval_every_frames
        self.on_log = on_log
        self.log_every_frames = log_every_frames
        #: Means of the losses of the updates since the last ``on_log`` call.
        self.loss_means = ScalarMeans()
        self.max_wall_s = max_wall_s
        self.run_seconds = run_seconds
        self.progress = progress
        self.desc = desc
        self.finite_keys = finite_keys
        self.losses: TensorDictBase | None = None
        self.stopped_by_time = False
        self.stopped_early = False
        self.bar: tqdm | None = None
        #: ``time.time()`` when :meth:`run` started, and the seconds it took.
        self.started_at = 0.0
        self.train_seconds = 0.0

    @staticmethod
    def learning_starts_after(
        frames: int, *, resumed: bool, restored_rows: int, init_random_frames: int
    ) -> int:
        """When updates may start: after the random frames of a fresh run; at once for a
        resumed run whose replay buffer was restored; after ``init_random_frames`` frames of
        the restored policy for a resumed run that starts with an empty buffer."""
        if resumed and restored_rows:
            return frames
        return frames + init_random_frames

    def run(self) -> OffPolicyLoop:
        """Runs until the budget, an early stop or the wall-time limit; returns ``self``."""
        t0 = self.started_at = time.time()
        next_eval = (self.frames // self.eval_every_frames + 1) * self.eval_every_frames
        log_every = self.log_every_frames or 1
        next_log = (self.frames // log_every + 1) * log_every
        self.bar = tqdm(
            total=self.total_frames,
            initial=self.frames,
            desc=self.desc,
            disable=not self.progress,
            mininterval=1.0,
        )
        credit = 0.0
        try:
            collector = self.collector if self.collector is not None else ()
            for data in collector:
                if self.finite_keys is not None:
                    check_finite(
                        data,
                        self.finite_keys,
                        where=f"the env data collected after {self.frames} env frames "
                        "(batch index: sub-env, step)",
                    )
                self.store(data)
                self.frames += data.numel()
                self.bar.update(data.numel())
                if self.frames >= self.learning_starts:
                    credit += self.utd * data.numel()
                updated = credit >= 1
                while credit >= 1:
                    self.losses = self.update(self.frames)
                    if self.on_log is not None:
                        self.loss_means.add(self.losses)
                    credit -= 1
                if updated and self.finite_keys is not None and self.losses is not None:
                    check_finite(
                        self.losses, where=f"the losses of the update at {self.frames} env frames"
                    )
                collector.update_policy_weights_()  # type: ignore[union-attr]
                if self.on_log is not None and self.frames >= next_log:
                    next_log = (self.frames // log_every + 1) * log_every
                    if self.loss_means.count:
                        self.on_log(self, self.loss_means.pop())
                out_of_time = (
                    self.max_wall_s is not None
                    and self.run_seconds is not None
                    and self.run_seconds() >= self.max_wall_s
                )
                if self.frames >= next_eval or self.frames >= self.total_frames or out_of_time:
                    next_eval += self.eval_every_frames
                    if self.on_evaluate(self):
                        self.stopped_early = True
                        break
                    if out_of_time:
                        self.stopped_by_time = True
                        break
            if self.on_log is not None and self.loss_means.count:  # the updates since the last
                self.on_log(self, self.loss_means.pop())
        finally:
            self.bar.close()
            if self.collector is not None:
                self.collector.shutdown()
            self.train_seconds = time.time() - t0
        return self
