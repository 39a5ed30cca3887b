"""OffPolicyLoop: the update schedule, evaluation points and stops both training scripts share."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchrl_lapal.trainers import OffPolicyLoop


class _Collector:
    """Yields ``n`` batches of ``size`` frames and records weight pushes and shutdown."""

    def __init__(self, n: int, size: int) -> None:
        self.n, self.size, self.pushes, self.closed = n, size, 0, False

    def __iter__(self):
        for i in range(self.n):
            yield TensorDict({"x": torch.full((self.size,), float(i))}, [self.size])

    def update_policy_weights_(self):
        self.pushes += 1

    def shutdown(self):
        self.closed = True


def _loop(collector, evaluations, *, stop_at=None, **kw):
    stored, updates = [], []

    def on_evaluate(loop):
        evaluations.append((loop.frames, len(updates)))
        return stop_at is not None and loop.frames >= stop_at

    options = {"frames": 0, "total_frames": 80, "learning_starts": 20, "utd": 0.5}
    options.update(eval_every_frames=30, progress=False, **kw)
    loop = OffPolicyLoop(
        collector,
        stored.append,
        lambda f: updates.append(f) or TensorDict(),
        on_evaluate,
        **options,
    )
    return loop.run(), stored, updates


def test_updates_follow_utd_after_learning_starts_and_evaluations_follow_the_schedule():
    collector, evaluations = _Collector(8, 10), []
    loop, stored, updates = _loop(collector, evaluations)
    assert loop.frames == 80 and len(stored) == 8
    # No update before 20 frames, then 0.5 per frame: 5 per batch of 10 from the 2nd batch on.
    assert updates == [f for f in range(20, 81, 10) for _ in range(5)]
    assert evaluations == [(30, 10), (60, 25), (80, 35)]  # every 30 frames and at the budget
    assert collector.pushes == 8 and collector.closed
    assert not loop.stopped_early and not loop.stopped_by_time


def test_early_stop_and_wall_time_stop():
    evaluations = []
    loop, *_ = _loop(_Collector(8, 10), evaluations, stop_at=60)
    assert loop.stopped_early and loop.frames == 60 and len(evaluations) == 2
    clock = iter(range(100))
    evaluations = []
    loop, *_ = _loop(_Collector(8, 10), evaluations, max_wall_s=3, run_seconds=lambda: next(clock))
    # run_seconds() is read once per batch: 0, 1, 2, 3 -> stop after the 4th batch's evaluation.
    assert loop.stopped_by_time and loop.frames == 40 and evaluations[-1][0] == 40


def test_resumed_runs_start_updating_at_once_only_with_their_buffer():
    start = OffPolicyLoop.learning_starts_after
    assert start(0, resumed=False, restored_rows=0, init_random_frames=100) == 100
    assert start(500, resumed=True, restored_rows=500, init_random_frames=100) == 500
    assert start(500, resumed=True, restored_rows=0, init_random_frames=100) == 600


def _logged(update, log_every_frames):
    """Runs 8 batches of 10 frames (updates from 20 frames, 0.5 per frame) with ``on_log``."""
    calls = []
    loop = OffPolicyLoop(
        _Collector(8, 10),
        lambda data: None,
        update,
        lambda loop: None,
        frames=0,
        total_frames=80,
        learning_starts=20,
        utd=0.5,
        eval_every_frames=100,
        on_log=lambda loop, means: calls.append((loop.frames, means)),
        log_every_frames=log_every_frames,
        progress=False,
    ).run()
    return loop, calls


def test_on_log_gets_the_mean_losses_of_the_updates_since_the_last_call():
    loop, calls = _logged(
        lambda f: TensorDict({"loss": torch.tensor(float(f)), "sub": {"x": torch.ones(2) * f}}), 20
    )
    # 5 updates per batch from 20 frames on, each losing its frame count: a log every 20
    # frames averages the batches since the last (none before updates start at 20 frames).
    assert calls == [
        (20, {"loss": 20.0, "sub/x": 20.0}),
        (40, {"loss": 35.0, "sub/x": 35.0}),
        (60, {"loss": 55.0, "sub/x": 55.0}),
        (80, {"loss": 75.0, "sub/x": 75.0}),
    ]
    assert loop.loss_means.count == 0 and loop.losses["loss"] == 80.0
    # Every 30 frames: logs at 30 and 60, and the updates after 60 when the loop ends.
    _, calls = _logged(lambda f: TensorDict({"loss": torch.tensor(float(f))}), 30)
    assert calls == [(30, {"loss": 25.0}), (60, {"loss": 50.0}), (80, {"loss": 75.0})]
    with pytest.raises(ValueError, match="log_every_frames"):
        OffPolicyLoop(
            None,
            print,
            print,
            print,
            frames=0,
            total_frames=1,
            utd=1.0,
            eval_every_frames=1,
            on_log=print,
        )
