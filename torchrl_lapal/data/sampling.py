"""Uniform minibatches read straight from a TorchRL storage, for the hot loop."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import ReplayBuffer
from torchrl.data.replay_buffers.storages import TensorStorage

__all__ = ["UniformStorageSampler"]


class UniformStorageSampler:
    """Samples ``batch_size`` transitions uniformly, with replacement, from a TorchRL storage.

    It draws the same distribution as a ``TensorDictReplayBuffer`` with its default
    ``RandomSampler``, but reads the storage with one ``torch.randint`` and one
    ``index_select`` per stored tensor: no sampler bookkeeping, no buffer
    transforms, no ``index`` entry written into the batch. (On this project's CPU
    machine that gather took 73 us instead of ``storage.get(index)``'s 172 us at
    HalfCheetah sizes, and 158 instead of 453 us at Humanoid sizes, batch 256.)
    Storages that do not hold a one-dimensional tree of plain TensorDicts and
    tensors (a ``LazyMemmapStorage``'s memory-mapped tensors, non-tensor data,
    lazy stacks, tensorclasses) are read with ``storage.get(index)``: the same
    rows, without the speed-up. Use it where a loop samples thousands
    of times per second; use the buffer's ``sample()`` where its transforms or
    prioritised sampling matter. Store only the keys the loop reads (``extend``
    with ``data.select(...)``) to keep the gather short.

    Args:
        storage (TensorStorage or ReplayBuffer): a ``LazyTensorStorage``/``LazyMemmapStorage``,
            or a buffer holding one.
        batch_size (int): transitions per sample.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(100))
        >>> _ = rb.extend(TensorDict(observation=torch.arange(10.0).unsqueeze(-1), batch_size=[10]))
        >>> batch = UniformStorageSampler(rb, batch_size=32).sample()
        >>> batch.shape, bool((batch["observation"] < 10).all())
        (torch.Size([32]), True)
    """

    def __init__(self, storage: TensorStorage | ReplayBuffer, batch_size: int) -> None:
        if isinstance(storage, ReplayBuffer):
            storage = storage.storage
        if not isinstance(storage, TensorStorage):
            raise TypeError(
                f"UniformStorageSampler reads a TensorStorage (LazyTensorStorage, "
                f"LazyMemmapStorage), got {type(storage).__name__}"
            )
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.storage = storage
        self.batch_size = batch_size

    def sample(self) -> TensorDictBase:
        size = len(self.storage)
        if size == 0:
            raise RuntimeError("cannot sample from an empty storage")
        index = torch.randint(size, (self.batch_size,), device=self.storage.device)
        data = getattr(self.storage, "_storage", None)
        if not isinstance(data, TensorDict) or data.batch_dims != 1:
            return self.storage.get(index)
        leaves = _plain_leaves(data)
        if not leaves:
            return self.storage.get(index)
        return TensorDict(
            {k: t.index_select(0, index.to(t.device)) for k, t in leaves.items()},
            batch_size=[self.batch_size],
            device=data.device,
        )


def _plain_leaves(data: TensorDictBase, prefix: tuple[str, ...] = ()) -> dict | None:
    """``{nested key: tensor}`` of a tree of plain TensorDicts and tensors, else ``None``.

    ``None`` (read with ``storage.get``) for anything a flat gather would not rebuild
    as it was: non-tensor data, lazy stacks, tensorclasses, tensor subclasses (memory-
    mapped tensors), nested TensorDicts with more batch dimensions or none of their
    own entries, dimension names.
    """
    if type(data) is not TensorDict or any(n is not None for n in data.names):
        return None
    out: dict = {}
    for key, value in data.items():
        if type(value) is torch.Tensor:
            out[(*prefix, key) if prefix else key] = value
        elif isinstance(value, TensorDictBase) and value.batch_size == data.batch_size:
            sub = _plain_leaves(value, (*prefix, key))
            if not sub:
                return None
            out.update(sub)
        else:
            return None
    return out
