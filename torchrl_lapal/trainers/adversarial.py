"""Discriminator schedule and reward relabelling, for a plain loop or TorchRL's trainer."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import Tensor, nn
from torch.nn.utils import parametrize
from torchrl.data import ReplayBuffer
from torchrl.envs.transforms import Transform
from torchrl.trainers import TrainerHookBase

from torchrl_lapal.envs.transforms import DiscriminatorReward
from torchrl_lapal.modules.functional import has_hooks
from torchrl_lapal.objectives.discriminator import DiscriminatorLoss
from torchrl_lapal.trainers.compiled import (
    AdamState,
    CompiledStep,
    adam_update_,
    clip_grad_norm_,
    unsupported_adam,
)
from torchrl_lapal.trainers.loggers import ScalarMeans

if TYPE_CHECKING:
    from torchrl_lapal.trainers.sac import SACUpdater

__all__ = ["AdversarialRewardUpdater", "DiscriminatorHook", "ImitationStep"]


class _LossTerms(nn.Module):
    """``DiscriminatorLoss.loss_terms`` as a module's forward, for ``torch.func.functional_call``."""

    def __init__(self, loss: DiscriminatorLoss) -> None:
        super().__init__()
        self.loss = loss

    def forward(self, *tensors: Tensor) -> dict[str, Tensor]:
        return self.loss.loss_terms(*tensors)


class AdversarialRewardUpdater(CompiledStep):
    """Updates the discriminator on a frame schedule and relabels agent batches.

    Call it on every sampled agent batch with the number of env frames collected
    so far: it aims at ``floor(frames / update_every_frames)`` discriminator
    updates in total, each on the agent batch and a fresh expert batch, running
    at most ``max_updates_per_call`` per call (a backlog, such as the one built up
    during random warm-up frames, drains over the following batches instead of
    fitting one batch many times). It keeps up only if it is called at least
    once per ``update_every_frames * max_updates_per_call`` frames; raise
    ``max_updates_per_call`` for lower update-to-data ratios. Then it writes the
    current discriminator's reward into the batch with ``reward_transform``.
    The authors' code updates once per 256 env steps.

    Args:
        loss (DiscriminatorLoss): the discriminator objective (its keys
            ``expert_*``/``agent_*`` are filled from the batches below).
        optimizer (torch.optim.Optimizer): optimiser over the parameters the
            discriminator step may move (discriminator, plus encoder in task-aware mode).
        expert_buffer (ReplayBuffer): samples expert transitions.
        reward_transform (Transform): relabels a sampled batch (for example a
            :class:`~torchrl_lapal.DiscriminatorReward`, possibly in a ``Compose``).

    Keyword Args:
        update_every_frames (int, optional): env frames per discriminator update.
            Defaults to ``256`` (the authors' code).
        agent_observation_key (NestedKey, optional): Defaults to ``"observation"``.
        agent_action_key (NestedKey, optional): env action of agent transitions
            (``("next", "env_action")`` behind a :class:`~torchrl_lapal.LatentActionTransform`).
            Defaults to ``"action"``.
        expert_observation_key (NestedKey, optional): Defaults to ``"observation"``.
        expert_action_key (NestedKey, optional): Defaults to ``"action"``.
        max_grad_norm (float, optional): gradient-norm clip (authors: 10). Defaults to ``10.0``.
        max_updates_per_call (int, optional): cap on updates per call. Defaults to ``1``.
        lr_decay_frames (int, optional): the optimiser's learning rates fall linearly from
            their initial values to 0 at this many env frames (each update runs at the
            rate of the frames it is due at); ``None`` keeps them constant. Defaults to
            ``None``.
        compile (bool or str, optional): run each discriminator update (the loss terms,
            ``torch.func.grad_and_value``, gradient clipping and Adam) as one
            ``torch.compile``\\d function, like :class:`~torchrl_lapal.trainers.SACUpdater`'s
            step. It needs a plain ``torch.optim.Adam`` over parameters of ``loss``, no
            gradient penalty (its ``autograd.grad`` does not compose with
            ``torch.func``) and no parametrized layers (spectral norm updates its
            buffers in place; likewise forward hooks and batch norm), and a loss whose
            ``forward`` is :class:`DiscriminatorLoss`'s (it differentiates
            :meth:`DiscriminatorLoss.loss_terms`). ``True`` raises if those do not
            hold, ``"auto"`` then runs eagerly, and also falls back to eager, with a
            warning, if compilation fails. The compiled update applies Adam's rule to
            the optimiser's state itself: ``optimizer.step`` and its hooks do not run,
            ``p.grad`` stays ``None``, and a parameter of the optimiser that the loss
            does not reach gets a zero gradient (Adam still counts the step and decays
            its moments, where eager Adam skips it). Learning rates are read from the
            optimiser's groups at every update, so schedulers work. Build the updater
            after moving the networks to their device: Adam's state is created then.
            Defaults to ``False``.
        compile_mode (str, optional): as for :class:`~torchrl_lapal.trainers.SACUpdater`.
            Defaults to ``None``.
        cpp_wrapper (bool, optional): as for :class:`~torchrl_lapal.trainers.SACUpdater`.
            Defaults to ``None`` (on when the parameters are on the CPU).
        decompose_tanh (bool, optional): as for :class:`~torchrl_lapal.trainers.SACUpdater`.
            Defaults to ``True``.
        reward_model (DiscriminatorReward, optional): the reward a fast loop computes
            inside its SAC step (``updater.reward_model.reward``). Defaults to
            ``reward_transform`` when that is a ``DiscriminatorReward``, else ``None``.
        encode (Transform, optional): the frozen encoder's transform that writes each
            collected transition's latent action (task-agnostic LAPAL), or ``None``.

    Attributes:
        reward_action_key: the agent action key the discriminator and the reward read
            (``agent_action_key``).
        metric_means: ``None`` (the default), or a :class:`~torchrl_lapal.trainers.ScalarMeans`
            a caller sets to collect the metrics of every update, to read as means with
            ``pop()`` (``last_metrics`` holds the latest update's alone).

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_lapal import Discriminator, DiscriminatorLoss, DiscriminatorReward
        >>> disc = Discriminator(3, 2, num_cells=(16,))
        >>> expert = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=8)
        >>> _ = expert.extend(TensorDict(observation=torch.randn(100, 3),
        ...                              action=torch.ones(100, 2), batch_size=[100]))
        >>> updater = AdversarialRewardUpdater(
        ...     DiscriminatorLoss(disc), torch.optim.Adam(disc.parameters(), 1e-3), expert,
        ...     DiscriminatorReward(disc), update_every_frames=4)
        >>> batch = TensorDict({"observation": torch.randn(8, 3), "action": -torch.ones(8, 2),
        ...                     ("next", "reward"): torch.zeros(8, 1)}, batch_size=[8])
        >>> batch = updater(batch, frames=8)  # two updates are due at 8 frames, one runs now
        >>> batch = updater(batch, frames=8)  # and the other on the next batch
        >>> updater.num_updates, batch["next", "env_reward"].shape
        (2, torch.Size([8, 1]))
    """

    def __init__(
        self,
        loss: DiscriminatorLoss,
        optimizer: torch.optim.Optimizer,
        expert_buffer: ReplayBuffer,
        reward_transform: Transform,
        *,
        update_every_frames: int = 256,
        agent_observation_key: NestedKey = "observation",
        agent_action_key: NestedKey = "action",
        expert_observation_key: NestedKey = "observation",
        expert_action_key: NestedKey = "action",
        max_grad_norm: float | None = 10.0,
        max_updates_per_call: int = 1,
        lr_decay_frames: int | None = None,
        compile: bool | str = False,
        compile_mode: str | None = None,
        cpp_wrapper: bool | None = None,
        decompose_tanh: bool = True,
        reward_model: DiscriminatorReward | None = None,
        encode: Transform | None = None,
    ) -> None:
        if compile not in (True, False, "auto"):
            raise ValueError(f"compile must be True, False or 'auto', got {compile!r}")
        if update_every_frames < 1:
            raise ValueError(f"update_every_frames must be >= 1, got {update_every_frames}")
        if lr_decay_frames is not None and lr_decay_frames < 1:
            raise ValueError(f"lr_decay_frames must be >= 1 or None, got {lr_decay_frames}")
        self.lr_decay_frames = lr_decay_frames
        #: The optimiser groups' initial learning rates, which ``lr_decay_frames`` scales.
        self.initial_lrs = [float(g["lr"]) for g in optimizer.param_groups]
        self.loss = loss
        self.optimizer = optimizer
        self.expert_buffer = expert_buffer
        self.reward_transform = reward_transform
        self.update_every_frames = update_every_frames
        self.agent_keys = (agent_observation_key, agent_action_key)
        self.expert_keys = (expert_observation_key, expert_action_key)
        self.max_grad_norm = max_grad_norm
        self.max_updates_per_call = max_updates_per_call
        self.num_updates = 0
        self.last_metrics: TensorDictBase | None = None
        self.metric_means: ScalarMeans | None = None
        if reward_model is None and isinstance(reward_transform, DiscriminatorReward):
            reward_model = reward_transform
        #: The :class:`DiscriminatorReward` whose ``reward`` a compiled SAC step computes.
        self.reward_model = reward_model
        #: Writes the frozen encoder's ``"latent_action"`` into collected data (or ``None``).
        self.encode = encode
        self._params = [p for g in optimizer.param_groups for p in g["params"]]
        self._terms = _LossTerms(loss)
        names = {id(p): name for name, p in self._terms.named_parameters()}
        why_not = self._why_not_compiled(names)
        if compile is True and why_not:
            raise ValueError(
                f"compile=True: the discriminator update cannot be compiled: {why_not}"
            )
        #: The parameters' names in ``loss`` for ``functional_call``, per optimiser group.
        self._param_names = (
            [] if why_not else [[names[id(p)] for p in g["params"]] for g in optimizer.param_groups]
        )
        first = next(iter(self._params), None)
        self._setup_compile(
            bool(compile) and not why_not,
            strict=compile is True,
            compile_mode=compile_mode,
            cpp_wrapper=cpp_wrapper,
            decompose_tanh=decompose_tanh,
            device=None if first is None else first.device,
        )

    @property
    def reward_action_key(self) -> NestedKey:
        return self.agent_keys[1]

    _step_name = "the discriminator update"
    _warn_stacklevel = 5  # _run_compiled < update < maybe_update < __call__ < caller

    def _why_not_compiled(self, names: dict[int, str]) -> str:
        """Why the compiled update does not apply (empty when it does)."""
        problem = unsupported_adam(self.optimizer)
        if problem:
            return problem
        if self.loss.gradient_penalty > 0:
            return "the gradient penalty's autograd.grad does not compose with torch.func"
        if type(self.loss).forward is not DiscriminatorLoss.forward:
            return "the loss overrides forward (the compiled update calls loss_terms)"
        modules = list(self.loss.modules())
        if any(parametrize.is_parametrized(m) for m in modules):
            return "parametrized layers (spectral norm) update their buffers in place"
        # The loss's own pre-hook is TorchRL's target-updater check; its forward is not called.
        if any(has_hooks(m) for m in modules[1:]):
            return "modules with forward hooks (hook-based spectral or weight norm)"
        if any(isinstance(m, nn.modules.batchnorm._NormBase) for m in modules):
            return "normalisation layers with running statistics update them in place"
        if any(id(p) not in names for p in self._params):
            return "the optimiser holds parameters that are not the loss's"
        return ""

    def update(self, agent_batch: TensorDictBase) -> TensorDictBase:
        """One discriminator step on ``agent_batch`` and a fresh expert batch."""
        missing = [k for k in self.agent_keys if k not in agent_batch.keys(True)]
        if missing:
            raise KeyError(
                f"the agent batch has no {missing}; with a frozen encoder the latent is "
                "written at collection: apply the updater's `encode` to collected data"
                if "latent_action" in missing
                else f"the agent batch has no {missing}"
            )
        expert = self.expert_buffer.sample()
        n = min(expert.shape[0], agent_batch.shape[0])
        tensors = (
            expert.get(self.expert_keys[0])[:n],
            expert.get(self.expert_keys[1])[:n],
            agent_batch.get(self.agent_keys[0])[:n],
            agent_batch.get(self.agent_keys[1])[:n],
        )
        self.loss.discriminator.train()
        if self.loss.train_encoder and self.loss.action_encoder is not None:
            self.loss.action_encoder.train()
        out = None
        if self.compiled:
            metrics = self._run_compiled((self._adam_state(), tensors))
            if metrics is not None:  # else compiling failed: eager from now on
                out = TensorDict(metrics, batch_size=[])
        if out is None:
            out = self._eager_update(tensors)
        self.num_updates += 1
        self.last_metrics = out.detach()
        if self.metric_means is not None:
            self.metric_means.add(self.last_metrics)
        return out

    def _eager_update(self, tensors: tuple[Tensor, ...]) -> TensorDictBase:
        keys = self.loss.tensor_keys
        names = (
            keys.expert_observation,
            keys.expert_action,
            keys.agent_observation,
            keys.agent_action,
        )
        data = TensorDict(dict(zip(names, tensors, strict=True)), batch_size=[tensors[0].shape[0]])
        out = self.loss(data)
        total = torch.stack([v for k, v in out.items() if k.startswith("loss_")]).sum()
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self._params, self.max_grad_norm)
        self.optimizer.step()
        return out

    def _functional_step(
        self,
        adam: AdamState,
        tensors: tuple[Tensor, ...],
    ) -> dict[str, Tensor]:
        names = self._param_names

        def objective(flat: list[list[Tensor]]):
            mapping = {n: p for ns, ps in zip(names, flat) for n, p in zip(ns, ps)}
            out = torch.func.functional_call(self._terms, mapping, tensors, strict=False)
            total = sum(v for k, v in out.items() if k.startswith("loss_"))
            return total, {k: v.detach() for k, v in out.items()}

        grads, (_, metrics) = torch.func.grad_and_value(objective, has_aux=True)(adam.params)
        with torch.no_grad():
            if self.max_grad_norm is not None:
                clip_grad_norm_([g for gs in grads for g in gs], self.max_grad_norm)
            adam_update_(adam, grads)
        return metrics

    def maybe_update(self, agent_batch: TensorDictBase, frames: int) -> int:
        """Runs the discriminator updates due at ``frames`` (capped); returns how many ran."""
        due = frames // self.update_every_frames - self.num_updates
        n = min(max(due, 0), self.max_updates_per_call)
        for _ in range(n):
            if self.lr_decay_frames is not None:  # at the frames this update is due at
                due_at = (self.num_updates + 1) * self.update_every_frames
                self.set_lr_scale(max(0.0, 1.0 - due_at / self.lr_decay_frames))
            self.update(agent_batch)
        return n

    def set_lr_scale(self, scale: float) -> None:
        """Sets every optimiser group's learning rate to ``scale`` times its initial one."""
        for group, lr in zip(self.optimizer.param_groups, self.initial_lrs, strict=True):
            group["lr"] = lr * scale

    def relabel(self, batch: TensorDictBase) -> TensorDictBase:
        """Writes the current discriminator's reward into ``batch``."""
        return self.reward_transform(batch)

    def __call__(self, batch: TensorDictBase, frames: int) -> TensorDictBase:
        self.maybe_update(batch, frames)
        return self.relabel(batch)

    def state_dict(self) -> dict[str, Any]:
        return {"optimizer": self.optimizer.state_dict(), "num_updates": self.num_updates}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state_dict["optimizer"])
        self.num_updates = int(state_dict["num_updates"])


class DiscriminatorHook(TrainerHookBase):
    """Runs an :class:`AdversarialRewardUpdater` inside a TorchRL ``Trainer``.

    Registered on ``process_optim_batch``, it updates the discriminator on the
    updater's schedule (counting ``trainer.collected_frames``) and relabels each
    sampled batch before the SAC loss sees it.

    Args:
        updater (AdversarialRewardUpdater): the schedule and relabelling.

    The docs tutorial "LAPAL inside TorchRL's SACTrainer" (``docs/tutorials_src/
    tutorial_4_sac_trainer.py``) trains LAPAL with ``SACTrainer`` and this hook.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_lapal import Discriminator, DiscriminatorLoss, DiscriminatorReward
        >>> disc = Discriminator(3, 2, num_cells=(8,))
        >>> expert = TensorDictReplayBuffer(storage=LazyTensorStorage(16), batch_size=4)
        >>> _ = expert.extend(TensorDict(observation=torch.randn(16, 3), action=torch.rand(16, 2),
        ...                              batch_size=[16]))
        >>> hook = DiscriminatorHook(AdversarialRewardUpdater(
        ...     DiscriminatorLoss(disc), torch.optim.Adam(disc.parameters()), expert,
        ...     DiscriminatorReward(disc), update_every_frames=2))
        >>> class FakeTrainer:  # stands in for torchrl.trainers.Trainer
        ...     collected_frames = 2
        ...     ops = []
        ...     def register_op(self, dest, op): self.ops.append(dest)
        ...     def register_module(self, name, module): pass
        >>> trainer = FakeTrainer()
        >>> hook.register(trainer)
        >>> trainer.ops
        ['process_optim_batch']
        >>> batch = hook(TensorDict({"observation": torch.randn(4, 3), "action": torch.rand(4, 2),
        ...                          ("next", "reward"): torch.zeros(4, 1)}, batch_size=[4]))
        >>> hook.updater.num_updates, "env_reward" in batch["next"].keys()
        (1, True)
    """

    def __init__(self, updater: AdversarialRewardUpdater) -> None:
        self.updater = updater
        self._trainer: Any = None

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        frames = self._trainer.collected_frames if self._trainer is not None else 0
        return self.updater(batch, frames)

    def register(self, trainer, name: str = "discriminator") -> None:
        self._trainer = trainer
        trainer.register_op("process_optim_batch", self)
        trainer.register_module(name, self)

    def state_dict(self) -> dict[str, Any]:
        return self.updater.state_dict()

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        self.updater.load_state_dict(state_dict)


#: The SAC optimiser's groups that ``ImitationStep(actor_delay_frames=...)`` holds back.
POLICY_GROUPS = frozenset({"actor", "alpha", "decoder"})


class ImitationStep:
    """One optimisation step of adversarial imitation: sample, discriminator schedule, relabel, SAC.

    Calling it with the env frames collected so far samples an agent batch, runs
    the discriminator updates that are due (:meth:`AdversarialRewardUpdater.maybe_update`),
    then the SAC step. The reward comes from the current discriminator: computed
    inside the SAC step when ``sac_step`` has a ``reward_fn`` (the fast, compiled
    path), else written by ``adversarial.relabel`` before it.

    Args:
        sac_step (SACUpdater): the SAC update.
        sample (callable): returns an agent batch (``replay.sample`` or
            :meth:`~torchrl_lapal.data.UniformStorageSampler.sample`).
        adversarial (AdversarialRewardUpdater, optional): discriminator schedule and
            relabelling; ``None`` trains on the batch's own reward (oracle runs).
        expert_sample (callable, optional): returns an expert batch (``observation``,
            ``action``: the env action, or the frozen encoder's latent in task-agnostic
            LAPAL) of the agent batch's size, attached under ``"expert"`` for
            losses that read expert pairs (:class:`~torchrl_lapal.objectives.TaskAwareSACLoss`'s
            decoder consistency term, :class:`~torchrl_lapal.objectives.FastSACLoss`'s
            ``expert_bc_weight``). Defaults to ``None``.
        actor_delay_frames (int, optional): env frames before the policy side of SAC
            (the ``actor``, ``alpha`` and task-aware ``decoder`` groups of the SAC
            optimiser) takes its first step: until then their learning rate is 0 while
            the critic and the discriminator learn, so the critic first fits the
            value of the policy the run starts with. Their gradients are still computed
            and Adam's moments and step counts still advance. Needs the per-group
            optimiser of a :class:`~torchrl_lapal.objectives.FastSACLoss`, built before
            a checkpoint's optimiser state is loaded. Defaults to ``0`` (all groups learn
            from the first update).
        post_optim (sequence of callables, optional): called with no argument after
            every SAC update, in order (as TorchRL's trainer calls its ``post_optim``
            hooks), for example to update a moving average of the actor's weights
            (:func:`~torchrl_lapal.trainers.make_actor_average`). Defaults to none.

    Examples:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
        >>> from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
        >>> from torchrl_lapal.objectives import FastSACLoss
        >>> from torchrl_lapal.trainers import SACUpdater
        >>> spec = Bounded(-1, 1, shape=(2,))
        >>> loss = FastSACLoss(make_sac_actor(3, spec, num_cells=(8,)),
        ...                    make_sac_critic(3, 2, num_cells=(8,)), action_spec=spec)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> rb = TensorDictReplayBuffer(storage=LazyTensorStorage(64), batch_size=16)
        >>> _ = rb.extend(TensorDict({"observation": torch.randn(64, 3), "action": torch.rand(64, 2),
        ...     ("next", "observation"): torch.randn(64, 3), ("next", "reward"): torch.randn(64, 1),
        ...     ("next", "done"): torch.zeros(64, 1, dtype=torch.bool),
        ...     ("next", "terminated"): torch.zeros(64, 1, dtype=torch.bool)}, batch_size=[64]))
        >>> step = ImitationStep(SACUpdater(loss), rb.sample)
        >>> float(step(frames=64)["alpha"]) > 0
        True
    """

    def __init__(
        self,
        sac_step: SACUpdater,
        sample: Callable[[], TensorDictBase],
        adversarial: AdversarialRewardUpdater | None = None,
        expert_sample: Callable[[], TensorDictBase] | None = None,
        actor_delay_frames: int = 0,
        post_optim: Sequence[Callable[[], None]] = (),
    ) -> None:
        self.sac_step = sac_step
        self.post_optim = list(post_optim)
        self.sample = sample
        self.adversarial = adversarial
        self.expert_sample = expert_sample
        if actor_delay_frames < 0:
            raise ValueError(f"actor_delay_frames must be >= 0, got {actor_delay_frames}")
        self.actor_delay_frames = int(actor_delay_frames)
        groups = sac_step.optimizer.param_groups
        #: The delayed groups' learning rates, which they take at ``actor_delay_frames``.
        self.policy_lrs = {
            i: float(g["lr"]) for i, g in enumerate(groups) if g.get("name") in POLICY_GROUPS
        }
        if self.actor_delay_frames and not self.policy_lrs:
            raise ValueError(
                "actor_delay_frames needs a SAC optimiser with per-group learning rates "
                "(a FastSACLoss's actor and alpha groups, and a TaskAwareSACLoss's decoder); "
                f"got groups {[g.get('name') for g in groups]}"
            )
        if self.actor_delay_frames and not all(self.policy_lrs.values()):
            raise ValueError(
                "actor_delay_frames: build the ImitationStep before loading a checkpoint's "
                "optimiser state (a group's learning rate is already 0)"
            )
        self._released = not self.actor_delay_frames

    def _schedule_policy(self, frames: int) -> None:
        """The delayed groups' learning rate: 0 before ``actor_delay_frames``, then their own once."""
        on = frames >= self.actor_delay_frames
        groups = self.sac_step.optimizer.param_groups
        for i, lr in self.policy_lrs.items():
            groups[i]["lr"] = lr if on else 0.0
        self._released = on  # from then on the rates are left to any other schedule

    def __call__(self, frames: int) -> TensorDictBase:
        batch = self.sample()
        if self.expert_sample is not None:
            expert = self.expert_sample()
            if expert.shape != batch.shape:
                raise ValueError(
                    f"expert batch {tuple(expert.shape)} and agent batch {tuple(batch.shape)} "
                    "differ in size: sample both with the same batch_size"
                )
            batch.set("expert", expert.select("observation", "action"))
        if self.adversarial is not None:
            self.adversarial.maybe_update(batch, frames)
            if self.sac_step.reward_fn is None:
                batch = self.adversarial.relabel(batch)
        if not self._released:
            self._schedule_policy(frames)
        losses = self.sac_step(batch)
        for hook in self.post_optim:
            hook()
        return losses
