"""A moving average of the actor's weights, to evaluate and deploy instead of the online actor.

Adversarial imitation moves the policy with the discriminator, and a deterministic policy's
score can turn on small changes of its weights: on Humanoid-v5 8 SAC updates moved one
from 0.687 to 0.985 of the expert's return on the same 5 evaluation episodes
(``benchmarks/mujoco/humanoid_survival``). An exponential moving average of the weights
(Polyak averaging, as PyTorch's :class:`~torch.optim.swa_utils.AveragedModel` with
:func:`~torch.optim.swa_utils.get_ema_multi_avg_fn` computes it) moves more slowly, so what
is evaluated and saved depends less on where the last update happened to leave the actor.
The collector keeps acting with the online actor: the average changes neither the data nor
the updates.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
from torch import nn

__all__ = ["ActorAverage", "make_actor_average"]


class ActorAverage:
    """An exponential moving average of a policy's parameters (its buffers are copied once).

    :meth:`update_parameters` moves the average by ``1 - decay`` towards the policy's
    current weights (the first call copies them), with one ``torch._foreach_lerp_`` and a
    Python counter, so no step reads a device tensor back (PyTorch's ``AveragedModel``
    moves its update count to the parameters' device on every call: a host-device copy per
    SAC update on a GPU). :attr:`module` is a copy of the policy, acting as it would with
    the averaged weights.

    Args:
        policy: the online policy.
        decay: the weight of the previous average, in ``(0, 1)``; ``1 / (1 - decay)``
            updates is the average's horizon (``0.999``: about a thousand).

    Examples:
        >>> import torch
        >>> actor = torch.nn.Linear(2, 1)
        >>> average = ActorAverage(actor, decay=0.5)
        >>> average.update_parameters(actor)  # the first update copies the weights
        >>> with torch.no_grad():
        ...     _ = actor.bias.fill_(1.0)
        >>> before = float(average.module.bias)
        >>> average.update_parameters(actor)
        >>> abs(float(average.module.bias) - (before + 1.0) / 2) < 1e-6, average.num_updates
        (True, 2)
    """

    def __init__(self, policy: nn.Module, decay: float) -> None:
        if isinstance(decay, bool) or not 0.0 < decay < 1.0:
            raise ValueError(f"decay must be in (0, 1), got {decay!r}")
        self.decay = float(decay)
        self.module = copy.deepcopy(policy).requires_grad_(False)
        self._averaged: list[torch.Tensor] = [p.data for p in self.module.parameters()]
        self.num_updates = 0

    @torch.no_grad()
    def update_parameters(self, policy: nn.Module) -> None:
        """One step of the average towards ``policy``'s parameters (same layout as :attr:`module`)."""
        current = [p.detach() for p in policy.parameters()]
        if len(current) != len(self._averaged):
            raise ValueError(
                f"policy has {len(current)} parameters, the average {len(self._averaged)}"
            )
        if self.num_updates == 0:
            torch._foreach_copy_(self._averaged, current)
        else:
            torch._foreach_lerp_(self._averaged, current, 1.0 - self.decay)
        self.num_updates += 1

    def state_dict(self) -> dict[str, Any]:
        """The averaged weights, the decay and the number of updates, for checkpoints."""
        return {
            "module": self.module.state_dict(),
            "decay": self.decay,
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        if float(state_dict["decay"]) != self.decay:
            raise ValueError(
                f"the saved average has decay {state_dict['decay']}, this one {self.decay}"
            )
        self.module.load_state_dict(state_dict["module"])
        self.num_updates = int(state_dict["num_updates"])


def make_actor_average(actor: nn.Module, decay: float) -> ActorAverage:
    """An :class:`ActorAverage` of ``actor`` with ``decay``, its parameters not trainable.

    Examples:
        >>> import torch
        >>> average = make_actor_average(torch.nn.Linear(2, 1), decay=0.999)
        >>> average.num_updates, any(p.requires_grad for p in average.module.parameters())
        (0, False)
    """
    return ActorAverage(actor, decay)
