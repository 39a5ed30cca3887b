"""One SAC optimisation step (losses, gradients, Adam, target update, relabelling), eager or compiled."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor
from torchrl.objectives import SACLoss, SoftUpdate

from torchrl_lapal.objectives.sac import FastSACLoss
from torchrl_lapal.trainers.compiled import AdamState, CompiledStep, adam_update_

__all__ = ["SACUpdater"]

RewardFn = Callable[[Tensor, Tensor], Tensor]


class SACUpdater(CompiledStep):
    """Actor, critic and temperature step on one batch, then the target soft update.

    Works with TorchRL's :class:`~torchrl.objectives.SACLoss` (eager, the reference
    path) and with :class:`~torchrl_lapal.objectives.FastSACLoss`, where it can run
    the whole update as one ``torch.compile``\\d function: reward relabelling,
    ``torch.func.grad_and_value`` of the SAC losses, Adam on every parameter group
    and the target-critic lerp. Adam's state lives in a regular
    ``torch.optim.Adam`` (:attr:`optimizer`) on every path, so ``state_dict`` and
    checkpoints are the same whether or not the step is compiled; the compiled
    step applies ``torch.optim.Adam``'s update rule to that state itself.

    Each SAC loss term's gradient reaches only its own parameters (the critic is
    detached inside the actor loss, the log-probability inside the alpha loss), so
    the three terms share one backward pass; each parameter group has its own
    learning rate.

    Args:
        loss (SACLoss): the loss module (its value estimator already made).

    Keyword Args:
        lr (float or mapping, optional): Adam learning rate, or a mapping from the
            loss's parameter-group names (``"actor"``, ``"critic"``, ``"alpha"``, and
            ``"decoder"`` for :class:`~torchrl_lapal.objectives.TaskAwareSACLoss`) to
            rates; groups left out get ``3e-4``. Defaults to ``3e-4``.
        tau (float, optional): target soft-update rate. Defaults to ``0.005``.
        compile (bool or str, optional): ``True`` compiles the whole step (needs a
            :class:`FastSACLoss`), ``False`` runs eagerly, ``"auto"`` compiles when
            the loss is a :class:`FastSACLoss` and falls back to eager, with a
            warning, if compilation fails. Defaults to ``False``.
        compile_mode (str, optional): ``torch.compile`` mode (for example
            ``"reduce-overhead"`` for CUDA graphs on a GPU). Defaults to ``None``.
        cpp_wrapper (bool, optional): compile the step with Inductor's C++ wrapper
            (``options={"cpp_wrapper": True}``) instead of its Python one, which
            calls the step's ~40 kernels with less per-call overhead; ignored
            when ``compile_mode`` is given (``torch.compile`` takes a mode or
            options, not both). If compiling with it fails, the step is compiled
            once more without it. Defaults to ``None``: used when the loss's
            parameters are on the CPU (measured there with
            ``benchmarks/throughput.py``: +5.4% updates/s for the LAPAL step at
            HalfCheetah sizes, +2.7% at Humanoid sizes).
        decompose_tanh (bool, optional): inside the compiled step on the CPU, compute
            ``tanh`` (the discriminator's activations, the policy's squashing) as
            ``2 / (1 + exp(-2x)) - 1`` in float32 (Inductor's
            ``cpp.use_decompose_tanh``) instead of Sleef's vectorised ``tanh``:
            1.6-2.1% more updates/s in ``benchmarks/step_ablation.py``, within that
            benchmark's noise. Its largest absolute deviation from the exact value
            is 1.8e-7, against 6e-8 for Sleef's (measured over [-20, 20]), but its
            relative error near 0 is large (a few percent for ``|x| < 1e-3``, and
            the sign of a tiny result can flip; Inductor leaves it off by default
            for that reason, pytorch#148241). The step uses ``tanh`` only where
            absolute error matters (activations, squashing; the log-probability
            uses ``softplus``), but the option also covers any ``tanh`` in a
            ``reward_fn`` compiled into the step: pass ``False`` if yours divides
            by one. Ignored when ``compile_mode`` is given, like ``cpp_wrapper``.
            Defaults to ``True``.
        reward_fn (callable, optional): ``(observation, action) -> reward`` that
            replaces the batch's ``("next", reward)`` before the losses (for example
            :meth:`~torchrl_lapal.DiscriminatorReward.reward`); evaluated without
            gradient inside the compiled step. Defaults to ``None`` (use the batch's reward).
        reward_keys (tuple of NestedKey, optional): batch keys of the observation
            and action given to ``reward_fn``. Defaults to ``("observation", "action")``.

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

    _step_name = "SAC"

    def __init__(
        self,
        loss: SACLoss,
        *,
        lr: float | Mapping[str, float] = 3e-4,
        tau: float = 0.005,
        compile: bool | str = False,
        compile_mode: str | None = None,
        cpp_wrapper: bool | None = None,
        decompose_tanh: bool = True,
        reward_fn: RewardFn | None = None,
        reward_keys: tuple[NestedKey, NestedKey] = ("observation", "action"),
    ) -> None:
        if compile not in (True, False, "auto"):
            raise ValueError(f"compile must be True, False or 'auto', got {compile!r}")
        fast = isinstance(loss, FastSACLoss)
        if compile is True and not fast:
            raise ValueError(
                "compile=True needs a FastSACLoss (torchrl's SACLoss runs eagerly); "
                "pass compile='auto' to fall back to eager"
            )
        self.loss = loss
        self.tau = tau
        self.reward_fn = reward_fn
        self.reward_keys = reward_keys
        self.optimizer = torch.optim.Adam(self._param_groups(loss, lr))
        # SoftUpdate copies the critics into their targets when it is built; keep the targets
        # as they are, so that an updater built around a trained or restored loss resumes it.
        targets = {k: v.clone() for k, v in loss.state_dict().items() if "target_" in k}
        self.target_updater = SoftUpdate(loss, tau=tau)
        loss.load_state_dict(targets, strict=False)
        self.num_updates = 0
        first = next(iter(loss.parameters()), None)
        self._setup_compile(
            bool(compile) and fast,
            strict=compile is True,
            compile_mode=compile_mode,
            cpp_wrapper=cpp_wrapper,
            decompose_tanh=decompose_tanh,
            device=None if first is None else first.device,
        )
        if self.compiled:
            self._gamma = loss.discount()

    @staticmethod
    def _param_groups(loss: SACLoss, lr: float | Mapping[str, float]) -> list[dict]:
        if isinstance(loss, FastSACLoss):
            groups = loss.parameter_groups()
        else:
            groups = {"all": list(loss.parameters())}
        if isinstance(lr, Mapping):
            unknown = set(lr) - set(groups)
            if unknown or not isinstance(loss, FastSACLoss):
                raise ValueError(
                    "per-group learning rates need a FastSACLoss and keys among its parameter "
                    f"groups {sorted(groups)}; got {sorted(lr)}"
                )
            return [
                {"params": p, "lr": float(lr.get(name, 3e-4)), "name": name}
                for name, p in groups.items()
            ]
        return [{"params": p, "lr": float(lr), "name": name} for name, p in groups.items()]

    # ---- eager path -------------------------------------------------------------------------
    def _relabel(self, batch: TensorDictBase) -> TensorDictBase:
        if self.reward_fn is None:
            return batch
        obs, act = (batch.get(k) for k in self.reward_keys)
        with torch.no_grad():
            reward = self.reward_fn(obs, act)
        batch.set(("next", self.loss.tensor_keys.reward), reward.reshape(*batch.shape, 1))
        return batch

    def _eager_step(self, batch: TensorDictBase) -> TensorDictBase:
        losses = self.loss(self._relabel(batch))
        total = torch.stack(
            [v for k, v in losses.items() if k.startswith("loss_") and v is not None]
        ).sum()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target_updater.step()
        return losses.detach()

    # ---- compiled path ------------------------------------------------------------------------
    def _functional_step(
        self,
        adam: AdamState,
        targets: list[Tensor],
        tensors: tuple[Tensor | None, ...],
        reward_inputs: tuple[Tensor, Tensor] | None,
        next_noise: Tensor,
        noise: Tensor,
    ) -> Tensor:
        loss = self.loss
        assert isinstance(loss, FastSACLoss)
        if reward_inputs is not None and self.reward_fn is not None:
            with torch.no_grad():
                reward = self.reward_fn(*reward_inputs)
            tensors = (*tensors[:2], reward, *tensors[3:])
        names = [g["name"] for g in self.optimizer.param_groups]
        summed = [i for i, n in enumerate(loss.output_names) if n.startswith("loss_")]

        def objective(flat: dict[str, list[Tensor]]):
            out = loss.functional_objective(
                flat, targets, tensors, next_noise, noise, gamma=self._gamma
            )
            total = out[summed[0]]
            for i in summed[1:]:
                total = total + out[i]
            return total, torch.stack([o.detach() for o in out])

        grads, (_, metrics) = torch.func.grad_and_value(objective, has_aux=True)(
            dict(zip(names, adam.params, strict=True))
        )
        with torch.no_grad():
            adam_update_(adam, [grads[n] for n in names])
            critic = adam.params[names.index("critic")]
            torch._foreach_lerp_(targets, critic, self.tau)
        return metrics

    def _compiled(self, batch: TensorDictBase) -> TensorDictBase:
        loss = self.loss
        assert isinstance(loss, FastSACLoss)
        tensors = loss.batch_tensors(batch)
        reward_inputs = None
        if self.reward_fn is not None:
            reward_inputs = tuple(batch.get(k) for k in self.reward_keys)
        next_noise, noise = loss.draw_noise(tensors[0])
        args = (
            self._adam_state(),
            loss.target_parameters(),
            tensors,
            reward_inputs,
            next_noise,
            noise,
        )
        metrics = self._run_compiled(args)
        if metrics is None:  # compiling failed: eager from now on
            return self._eager_step(batch)
        names = loss.output_names
        return TensorDict(dict(zip(names, metrics.unbind(0), strict=True)), batch_size=[])

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        out = self._compiled(batch) if self.compiled else self._eager_step(batch)
        self.num_updates += 1
        return out

    def state_dict(self) -> dict[str, Any]:
        """Optimiser state and update count (the networks belong to the loss's ``state_dict``)."""
        return {"optimizer": self.optimizer.state_dict(), "num_updates": self.num_updates}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state_dict["optimizer"])
        self.num_updates = int(state_dict["num_updates"])
