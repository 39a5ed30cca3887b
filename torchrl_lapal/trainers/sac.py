"""One SAC optimisation step over TorchRL's ``SACLoss``, shared by the example and benchmarks."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import SACLoss, SoftUpdate

__all__ = ["SACUpdater"]


class SACUpdater:
    """Actor, critic and temperature step on one batch, then the target soft update.

    The three SAC losses are summed under one Adam optimiser: ``SACLoss`` detaches
    the critic inside the actor loss and the log-probability inside the alpha
    loss, so each term's gradient reaches only its own parameters.

    Args:
        loss (SACLoss): the loss module (its value estimator already made).

    Keyword Args:
        lr (float, optional): Adam learning rate. Defaults to ``3e-4``.
        tau (float, optional): target soft-update rate. Defaults to ``0.005``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
        >>> actor = make_sac_actor(3, Bounded(-1, 1, shape=(2,)), num_cells=(8,))
        >>> loss = SACLoss(actor, make_sac_critic(3, 2, num_cells=(8,)), action_spec=Bounded(-1, 1, shape=(2,)))
        >>> loss.make_value_estimator(gamma=0.99)
        >>> step = SACUpdater(loss)
        >>> batch = TensorDict({"observation": torch.randn(4, 3), "action": torch.rand(4, 2),
        ...     ("next", "observation"): torch.randn(4, 3), ("next", "reward"): torch.randn(4, 1),
        ...     ("next", "done"): torch.zeros(4, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(4, 1, dtype=torch.bool)}, batch_size=[4])
        >>> sorted(k for k in step(batch).keys() if k.startswith("loss"))
        ['loss_actor', 'loss_alpha', 'loss_qvalue']
    """

    def __init__(self, loss: SACLoss, *, lr: float = 3e-4, tau: float = 0.005) -> None:
        self.loss = loss
        self.optimizer = torch.optim.Adam(loss.parameters(), lr=lr)
        self.target_updater = SoftUpdate(loss, tau=tau)
        self.num_updates = 0

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        losses = self.loss(batch)
        total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target_updater.step()
        self.num_updates += 1
        return losses.detach()
