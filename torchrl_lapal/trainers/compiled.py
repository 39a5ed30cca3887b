"""What the compiled optimisation steps share: in-graph Adam, per-updater compile, eager fallback.

:class:`~torchrl_lapal.trainers.SACUpdater` and
:class:`~torchrl_lapal.trainers.AdversarialRewardUpdater` each run one optimisation
step (losses, ``torch.func.grad_and_value``, Adam, ...) as one ``torch.compile``\\d
function, their ``_functional_step``. Adam's state stays in a regular
``torch.optim.Adam``, so checkpoints are the same compiled or eager.
"""

from __future__ import annotations

import types
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import torch
from torch import Tensor

__all__ = ["AdamState", "CompiledStep", "adam_update_", "clip_grad_norm_", "unsupported_adam"]


def unsupported_adam(optimizer: torch.optim.Optimizer) -> str:
    """Why :func:`adam_update_` cannot stand for ``optimizer.step`` (empty when it can)."""
    if type(optimizer) is not torch.optim.Adam:  # a subclass may step differently
        return f"the compiled step implements torch.optim.Adam only, not {type(optimizer).__name__}"
    if any(g["amsgrad"] or g["maximize"] or g["weight_decay"] for g in optimizer.param_groups):
        return "the compiled step implements plain Adam only (no amsgrad, maximize or weight_decay)"
    return ""


class AdamState(NamedTuple):
    """What a compiled step's Adam update reads and updates in place, per parameter group.

    Built by :meth:`CompiledStep._adam_state` from a ``torch.optim.Adam``'s own
    parameters and state tensors (so the optimiser's ``state_dict`` stays the truth),
    and passed to the compiled step as one argument (a tuple to ``torch.compile``).
    """

    #: The parameters of each group.
    params: list[list[Tensor]]
    #: Adam's first and second moments, per parameter of each group.
    exp_avg: list[list[Tensor]]
    exp_avg_sq: list[list[Tensor]]
    #: Adam's step counts (tensors), per parameter of each group.
    steps: list[list[Tensor]]
    #: Each group's ``(lr, beta1, beta2, eps)``, read at every step (a schedule may change lr).
    hyper: list[tuple[float, float, float, float]]


def adam_update_(adam: AdamState, grads: Sequence[Sequence[Tensor]]) -> None:
    """``torch.optim.Adam``'s single-tensor update, term for term, per parameter group.

    ``grads`` is per group like ``adam.params``; runs under ``torch.no_grad`` inside a
    compiled step.
    """
    for ps, gs, ms, vs, ss, (lr, beta1, beta2, eps) in zip(
        adam.params, grads, adam.exp_avg, adam.exp_avg_sq, adam.steps, adam.hyper, strict=True
    ):
        for p, g, m, v, s in zip(ps, gs, ms, vs, ss, strict=True):
            s.add_(1)
            m.lerp_(g, 1 - beta1)
            v.mul_(beta2).addcmul_(g, g, value=1 - beta2)
            bias1 = 1 - beta1**s
            bias2_sqrt = (1 - beta2**s).sqrt()
            p.sub_(m / (v.sqrt() / bias2_sqrt).add_(eps) * (lr / bias1))


def clip_grad_norm_(grads: Sequence[Tensor], max_norm: float) -> Tensor:
    """``torch.nn.utils.clip_grad_norm_`` on gradient tensors (2-norm); returns the total norm."""
    total = torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g) for g in grads]))
    coef = torch.clamp(max_norm / (total + 1e-6), max=1.0)
    torch._foreach_mul_(list(grads), coef)
    return total


class CompiledStep:
    """Mixin: compiles ``self._functional_step`` and runs it, with Adam on :attr:`optimizer`.

    A subclass calls :meth:`_setup_compile` in its ``__init__``, builds the step's
    arguments with :meth:`_adam_state` and runs it with :meth:`_run_compiled`, which
    returns ``None`` once it fell back to eager.
    """

    optimizer: torch.optim.Optimizer
    num_updates: int
    #: What the warnings call the step ("SAC", "the discriminator update").
    _step_name = "the step"
    #: Frames from a compile warning up to the user's call (``_run_compiled`` is 1).
    _warn_stacklevel = 4

    def _setup_compile(
        self,
        compile: bool,
        *,
        strict: bool,
        compile_mode: str | None,
        cpp_wrapper: bool | None,
        decompose_tanh: bool,
        device: torch.device | None,
    ) -> None:
        self.compiled = compile
        self._strict_compile = strict
        self._compile_mode = compile_mode
        if cpp_wrapper is None:
            cpp_wrapper = device is None or device.type == "cpu"
        self.cpp_wrapper = bool(cpp_wrapper) and compile_mode is None
        self.decompose_tanh = decompose_tanh
        self._compiled_step: Any = None
        #: Whether a compiled call succeeded in this process (a resumed run starts at False).
        self._compiled_once = False
        self._state_lists: tuple | None = None
        if compile:
            self._init_adam_state()

    def _init_adam_state(self) -> None:
        """Creates ``torch.optim.Adam``'s per-parameter state eagerly (it is lazy otherwise)."""
        problem = unsupported_adam(self.optimizer)
        if problem:
            raise ValueError(problem)
        for group in self.optimizer.param_groups:
            for p in group["params"]:
                state = self.optimizer.state[p]
                if state:  # the compiled update keeps the step count beside its parameter
                    state["step"] = state["step"].to(p.device)
                else:
                    state["step"] = torch.tensor(0.0, device=p.device)
                    state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
                    state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)

    def _adam_state(self) -> AdamState:
        """The optimiser's parameters, Adam moments, step counts and hyperparameters."""
        groups = self.optimizer.param_groups
        state = self.optimizer.state
        if self._state_lists is None or self._state_lists[0] is not state:
            # Rebuilt only when the optimiser's state is replaced (Optimizer.load_state_dict
            # makes a new one), which may hold no moments yet for some parameters.
            self._init_adam_state()
            self._state_lists = (
                state,
                [list(g["params"]) for g in groups],
                [[state[p]["exp_avg"] for p in g["params"]] for g in groups],
                [[state[p]["exp_avg_sq"] for p in g["params"]] for g in groups],
                [[state[p]["step"] for p in g["params"]] for g in groups],
            )
        _, params, exp_avg, exp_avg_sq, steps = self._state_lists
        hyper = [(g["lr"], *g["betas"], g["eps"]) for g in groups]  # read each step: lr may change
        return AdamState(params, exp_avg, exp_avg_sq, steps, hyper)

    def _own_step(self) -> Callable:
        """``self._functional_step`` on a copy of its code object.

        Dynamo keeps its compiled graphs per code object, at most
        ``torch._dynamo.config.recompile_limit`` (8) of them: every updater would share
        ``_functional_step``'s code, so from the ninth compiled updater in a process on,
        a step would silently run eagerly. A code object of its own gives each updater
        its own cache.
        """
        fn = type(self)._functional_step  # type: ignore[attr-defined]
        code = fn.__code__.replace()
        own = types.FunctionType(code, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
        own.__kwdefaults__ = fn.__kwdefaults__
        return types.MethodType(own, self)

    def _compile(self) -> Callable:
        step = self._own_step()
        if self._compile_mode is not None:  # torch.compile takes a mode or options, not both
            return torch.compile(step, mode=self._compile_mode)
        options: dict[str, Any] = {
            "cpp_wrapper": self.cpp_wrapper,
            "cpp.use_decompose_tanh": self.decompose_tanh,
        }
        return torch.compile(step, options=options)

    def _run_compiled(self, args: tuple) -> Any:
        """The compiled step on ``args``; ``None`` when compiling failed and the step is now eager.

        A failure of the first call with the C++ wrapper compiles once more with the
        Python one; a failure of that (or of any call after a compiled one succeeded
        in this process) is raised with ``compile=True`` or after a success, and
        otherwise turns the updater eager with a warning. A resumed run counts from
        its own first call, so its fallbacks are those of a fresh one.
        """
        if self._compiled_step is None:
            self._compiled_step = self._compile()
        try:
            try:
                out = self._compiled_step(*args)
                self._compiled_once = True
                return out
            except Exception as err:
                if not self.cpp_wrapper or self._compiled_once:
                    raise
                # Compile once more with the Python wrapper; an error that is not the C++
                # wrapper's (a bad batch, a failing reward_fn) fails there too and is raised.
                self.cpp_wrapper = False
                self._compiled_step = self._compile()
                out = self._compiled_step(*args)
                self._compiled_once = True
                warnings.warn(
                    f"torch.compile with the C++ wrapper failed ({type(err).__name__}: {err}); "
                    f"{self._step_name} runs compiled with the Python wrapper",
                    stacklevel=self._warn_stacklevel,
                )
                return out
        except Exception as err:  # any compiler failure falls back to eager
            if self._strict_compile or self._compiled_once:
                raise
            warnings.warn(
                f"torch.compile failed ({type(err).__name__}: {err}); "
                f"running {self._step_name} eagerly",
                stacklevel=self._warn_stacklevel,
            )
            self.compiled = False
            return None
