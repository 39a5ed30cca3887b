"""A moving average of the actor's weights, to evaluate and deploy instead of the online actor.

Adversarial imitation moves the policy with the discriminator: two actors a few hundred
updates apart can score far apart (on Humanoid-v5 one fell in most evaluation episodes
and the other in none). An exponential moving average of the weights (Polyak averaging,
PyTorch's :class:`~torch.optim.swa_utils.AveragedModel`) changes slowly, so what is
evaluated and saved depends less on where the last update happened to leave the actor.
The collector keeps acting with the online actor: the average changes neither the data
nor the updates.
"""

from __future__ import annotations

from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

__all__ = ["make_actor_average"]


def make_actor_average(actor: nn.Module, decay: float) -> AveragedModel:
    """An :class:`~torch.optim.swa_utils.AveragedModel` of ``actor`` with EMA weights.

    Each ``update_parameters(actor)`` moves the average by ``1 - decay`` towards the
    actor's current weights (the first one copies them); ``average.module`` is a policy
    of the same class, acting like ``actor`` would with the averaged weights. Its
    ``state_dict`` holds the weights and the number of updates, for checkpoints.

    Args:
        actor: the online policy (its parameters, not its buffers, are averaged).
        decay: the weight of the previous average, in ``(0, 1)``; ``1 / (1 - decay)``
            updates is the average's horizon (``0.999``: about a thousand).

    Examples:
        >>> import torch
        >>> actor = torch.nn.Linear(2, 1)
        >>> average = make_actor_average(actor, decay=0.5)
        >>> average.update_parameters(actor)  # the first update copies the weights
        >>> with torch.no_grad():
        ...     _ = actor.bias.fill_(1.0)
        >>> before = float(average.module.bias)
        >>> average.update_parameters(actor)
        >>> abs(float(average.module.bias) - (before + 1.0) / 2) < 1e-6
        True
    """
    if not 0.0 < decay < 1.0:
        raise ValueError(f"decay must be in (0, 1), got {decay!r}")
    average = AveragedModel(actor, multi_avg_fn=get_ema_multi_avg_fn(decay))
    average.requires_grad_(False)
    return average
