"""SAC actor and critic factories (paper sizes), for env or latent action spaces."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

__all__ = ["make_sac_actor", "make_sac_critic"]


def make_sac_actor(
    observation_dim: int,
    action_spec: TensorSpec,
    *,
    num_cells: Sequence[int] = (256, 256, 256),
    observation_key: NestedKey = "observation",
    action_key: NestedKey = "action",
) -> ProbabilisticActor:
    """Tanh-Gaussian SAC actor over a bounded action spec.

    Args:
        observation_dim (int): state dimension.
        action_spec (TensorSpec): bounded spec of the action the actor emits (the
            latent spec for LAPAL, the env's for GAIL).

    Keyword Args:
        num_cells (sequence of int, optional): hidden sizes. Defaults to ``(256, 256, 256)`` (paper).
        observation_key (NestedKey, optional): Defaults to ``"observation"``.
        action_key (NestedKey, optional): Defaults to ``"action"``.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> actor = make_sac_actor(5, Bounded(-1, 1, shape=(2,)), num_cells=(16,))
        >>> td = actor(TensorDict(observation=torch.randn(3, 5), batch_size=[3]))
        >>> td["action"].shape, bool(td["action"].abs().max() <= 1)
        (torch.Size([3, 2]), True)
    """
    action_dim = action_spec.shape[-1]
    net = nn.Sequential(
        MLP(
            in_features=observation_dim,
            out_features=2 * action_dim,
            num_cells=list(num_cells),
            activation_class=nn.ReLU,
        ),
        NormalParamExtractor(scale_mapping="biased_softplus_1.0", scale_lb=1e-4),
    )
    module = TensorDictModule(net, in_keys=[observation_key], out_keys=["loc", "scale"])
    low = action_spec.space.low
    high = action_spec.space.high
    return ProbabilisticActor(
        module,
        in_keys=["loc", "scale"],
        out_keys=[action_key],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={
            "low": low[(0,) * (low.ndim - 1)],
            "high": high[(0,) * (high.ndim - 1)],
        },
        return_log_prob=False,
        default_interaction_type="random",
    )


class _QNet(nn.Module):
    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        dtype = action.dtype
        return self.net(torch.cat([observation.to(dtype), action], -1))


def make_sac_critic(
    observation_dim: int,
    action_dim: int,
    *,
    num_cells: Sequence[int] = (256, 256),
    observation_key: NestedKey = "observation",
    action_key: NestedKey = "action",
) -> ValueOperator:
    """Q(s, a) critic as a :class:`~torchrl.modules.ValueOperator`.

    For LAPAL the critic lives in the latent space: ``action_dim`` is the latent
    dimension and ``action_key`` the policy's latent action.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> q = make_sac_critic(5, 2, num_cells=(16,))
        >>> q(TensorDict(observation=torch.randn(3, 5), action=torch.randn(3, 2), batch_size=[3]))[
        ...     "state_action_value"].shape
        torch.Size([3, 1])
    """
    net = MLP(
        in_features=observation_dim + action_dim,
        out_features=1,
        num_cells=list(num_cells),
        activation_class=nn.ReLU,
    )
    return ValueOperator(_QNet(net), in_keys=[observation_key, action_key])
