"""Non-finite (and absurdly large) values, caught where they enter a run."""

from __future__ import annotations

from collections.abc import Iterable

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey

__all__ = ["MAX_ABS", "NonFiniteError", "check_finite", "find_non_finite"]

#: Values beyond this magnitude are refused like NaN and inf: no observation, action or
#: reward of the supported envs comes near it, and one such value in a batch is enough
#: to overflow a network's activations or an Adam moment.
MAX_ABS = 1e8


class NonFiniteError(ValueError):
    """A NaN, an inf or a value beyond :data:`MAX_ABS` reached a run."""


def _key_name(key: NestedKey) -> str:
    return ".".join(key) if isinstance(key, tuple) else str(key)


def find_non_finite(
    data: TensorDictBase, keys: Iterable[NestedKey] | None = None, *, max_abs: float = MAX_ABS
) -> str | None:
    """Where the first bad value of ``data`` is (``None`` when every value is fine).

    Checks floating-point entries ``keys`` (default: all of them) for NaN, inf and
    magnitudes above ``max_abs``, and names the first bad one: its key, its index in
    ``data``'s batch dimensions (for a collected batch of shape ``[envs, steps]``, the
    sub-env and the step) and the value. The check is one fused reduction per key; the
    position is computed only when something is wrong.

    Examples:
        >>> from tensordict import TensorDict
        >>> td = TensorDict({"observation": torch.zeros(2, 3, 4)}, batch_size=[2, 3])
        >>> find_non_finite(td) is None
        True
        >>> td["observation"][1, 2, 0] = float("nan")
        >>> find_non_finite(td)
        "'observation' at batch index (1, 2) holds nan"
    """
    if keys is None:
        keys = data.keys(include_nested=True, leaves_only=True)
    for key in keys:
        value = data.get(key, None)
        if not isinstance(value, torch.Tensor) or not value.is_floating_point():
            continue
        if bool((value.abs() <= max_abs).all()):  # False for NaN too
            continue
        bad = ~(value.abs() <= max_abs)
        where = tuple(int(i) for i in bad.nonzero()[0])
        batch = where[: data.batch_dims]
        shown = value[where].item()
        return f"{_key_name(key)!r} at batch index {batch} holds {shown:g}"
    return None


def check_finite(
    data: TensorDictBase,
    keys: Iterable[NestedKey] | None = None,
    *,
    where: str,
    max_abs: float = MAX_ABS,
) -> None:
    """Raises :class:`NonFiniteError` naming ``where`` and the bad value (see :func:`find_non_finite`)."""
    problem = find_non_finite(data, keys, max_abs=max_abs)
    if problem is not None:
        raise NonFiniteError(f"{where}: {problem} (NaN, inf or |x| > {max_abs:g})")
