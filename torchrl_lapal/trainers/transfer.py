r"""Moving a latent policy to another robot by training only a new action decoder (paper, Sec. 4.3).

A latent policy :math:`\bar\pi_s(\bar a \mid s)` trained with LAPAL on a source robot
acts through the source decoder :math:`h_s(s, \bar a)`. On a target robot with the
same state layout, a new CVAE :math:`(g_t, h_t)` is trained on target demonstrations
only (no env interaction), and the target policy is :math:`h_t \circ \bar\pi_s`.

:func:`transfer_latent_policy` builds that policy and evaluates it beside the rows
that make the number meaningful, all on the same target env and initial states:

* ``source_direct``: the source latent policy with the source decoder (no transfer);
* ``transferred``: the source latent policy with the target decoder (the paper's row);
* ``target_expert``: the demonstrator of the target robot;
* ``control_zero_latent``: the target decoder with :math:`\bar a = 0` at every step;
* ``control_prior_latent``: the target decoder with :math:`\bar a` drawn from the
  latent prior (:math:`b \tanh(u)`, :math:`u \sim \mathcal N(0, I)`) at every step;
* ``control_behaviour_cloning``: an MLP policy of the decoder's hidden sizes regressed
  on the same target demonstrations for the same number of steps, batch and learning
  rate as the target CVAE;
* ``random``: uniform random actions, the zero of the normalized return.

If a control scores as well as ``transferred``, the target decoder alone (or plain
cloning of the 64 demonstrations) explains the result, not the transferred latent policy.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.modules import MLP
from tqdm.auto import tqdm

from torchrl_lapal.envs.factory import SuccessFn
from torchrl_lapal.envs.transforms import LatentActionTransform
from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.trainers.cvae import train_cvae
from torchrl_lapal.trainers.evaluation import EpisodeStats, evaluate_episodes, random_policy

__all__ = [
    "TRANSFER_ROWS",
    "BehaviourCloningNet",
    "TransferResult",
    "latent_prior_policy",
    "train_behaviour_cloning",
    "transfer_latent_policy",
    "zero_latent_policy",
]

#: The rows of a transfer evaluation, in table order.
TRANSFER_ROWS = (
    "source_direct",
    "transferred",
    "target_expert",
    "control_zero_latent",
    "control_prior_latent",
    "control_behaviour_cloning",
    "random",
)
_DESCRIPTIONS = {
    "source_direct": "source latent policy + source decoder (no transfer)",
    "transferred": "source latent policy + target decoder",
    "target_expert": "target expert (demonstrator)",
    "control_zero_latent": "target decoder, latent action 0",
    "control_prior_latent": "target decoder, latent action from the prior",
    "control_behaviour_cloning": "behaviour cloning on the target demos",
    "random": "uniform random actions",
}

Policy = Callable[[TensorDictBase], TensorDictBase]


class BehaviourCloningNet(nn.Module):
    """Deterministic ``observation -> action`` MLP, squashed by ``tanh`` into the action box.

    Examples:
        >>> net = BehaviourCloningNet(5, 3, num_cells=(16,))
        >>> bool(net(torch.randn(4, 5)).abs().max() <= 1)
        True
    """

    action_loc: torch.Tensor
    action_scale: torch.Tensor

    def __init__(
        self,
        observation_dim: int,
        action_dim: int,
        *,
        num_cells: Sequence[int] = (256, 256),
        activation_class: type[nn.Module] = nn.LeakyReLU,
        action_low: float | torch.Tensor = -1.0,
        action_high: float | torch.Tensor = 1.0,
    ) -> None:
        super().__init__()
        self.net = MLP(
            in_features=observation_dim,
            out_features=action_dim,
            num_cells=list(num_cells),
            activation_class=activation_class,
        )
        low = torch.as_tensor(action_low, dtype=torch.float32).expand(action_dim).clone()
        high = torch.as_tensor(action_high, dtype=torch.float32).expand(action_dim).clone()
        self.register_buffer("action_loc", (high + low) / 2)
        self.register_buffer("action_scale", (high - low) / 2)

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        out = self.net(observation.to(self.action_loc.dtype))
        return self.action_loc + self.action_scale * torch.tanh(out)


def train_behaviour_cloning(
    demos: TensorDictBase,
    *,
    num_cells: Sequence[int] = (256, 256),
    iterations: int,
    batch_size: int = 256,
    lr: float = 3e-4,
    action_low: float | torch.Tensor = -1.0,
    action_high: float | torch.Tensor = 1.0,
    progress: bool = True,
) -> tuple[TensorDictModule, dict[str, float]]:
    """Regresses a :class:`BehaviourCloningNet` on ``(observation, action)`` pairs (MSE).

    Returns the policy (a ``TensorDictModule`` writing ``"action"``) and its final MSE
    per action dimension on the whole demonstration set.

    Examples:
        >>> from tensordict import TensorDict
        >>> obs = torch.randn(512, 3)
        >>> demos = TensorDict(observation=obs, action=torch.tanh(obs[:, :2]), batch_size=[512])
        >>> policy, m = train_behaviour_cloning(demos, num_cells=(32,), iterations=300,
        ...                                     lr=3e-3, progress=False)
        >>> m["mse"] < 0.05
        True
    """
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    obs, act = demos["observation"], demos["action"]
    net = BehaviourCloningNet(
        obs.shape[-1],
        act.shape[-1],
        num_cells=num_cells,
        action_low=action_low,
        action_high=action_high,
    )
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(demos.shape[0]), batch_size=batch_size
    )
    buffer.extend(demos.select("observation", "action"))
    optim = torch.optim.Adam(net.parameters(), lr=lr)
    net.train()
    bar = tqdm(range(iterations), desc="BC", disable=not progress, mininterval=1.0)
    for it in bar:
        batch = buffer.sample()
        loss = (net(batch["observation"]) - batch["action"].to(torch.float32)).pow(2).mean()
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        if it % 200 == 0:
            bar.set_postfix(mse=f"{float(loss.detach()):.4f}")
    net.eval()
    with torch.no_grad():
        mse = float((net(obs) - act.to(torch.float32)).pow(2).mean())
    return TensorDictModule(net, in_keys=["observation"], out_keys=["action"]), {"mse": mse}


def zero_latent_policy(latent_dim: int) -> Policy:
    """Writes the latent action ``0`` (the centre of the latent box) at every step."""

    def policy(td: TensorDictBase) -> TensorDictBase:
        return td.set("action", torch.zeros(*td.batch_size, latent_dim))

    return policy


def latent_prior_policy(cvae: ActionCVAE, *, generator: torch.Generator | None = None) -> Policy:
    r"""Writes a latent action from the CVAE's prior, :math:`b \tanh(u)` with :math:`u \sim \mathcal N(0, I)`."""

    def policy(td: TensorDictBase) -> TensorDictBase:
        u = torch.randn(*td.batch_size, cvae.latent_dim, generator=generator)
        return td.set("action", cvae.squash(u))

    return policy


@dataclass
class TransferResult:
    """The evaluations of :func:`transfer_latent_policy` and what was trained for them."""

    rows: dict[str, EpisodeStats]
    target_cvae: ActionCVAE
    behaviour_cloning: TensorDictModule
    cvae_metrics: dict[str, float]
    bc_metrics: dict[str, float]
    settings: dict = field(default_factory=dict)

    def fraction_of_expert(self, row: str) -> float:
        """Mean return of ``row`` over the target expert's (meaningful for positive returns)."""
        return self.rows[row].mean / self.rows["target_expert"].mean

    def normalized(self, row: str) -> float:
        """``(row - random) / (expert - random)``: 0 for random actions, 1 for the expert."""
        rand, expert = self.rows["random"].mean, self.rows["target_expert"].mean
        return (self.rows[row].mean - rand) / (expert - rand)

    def measure(self, row: str) -> float:
        """What the verdicts compare: the fraction of the expert's return where the expert's
        return is positive and random actions score >= 0 (Door), else the normalized return."""
        return self.fraction_of_expert(row) if self._positive_returns() else self.normalized(row)

    def _positive_returns(self) -> bool:
        return self.rows["target_expert"].mean > 0 and self.rows["random"].mean >= 0

    def verdicts(
        self, *, transferred_min: float = 0.85, source_max: float = 0.1
    ) -> dict[str, bool]:
        """The paper's pattern: transferred near the expert, no transfer far below, controls below.

        Compared on :meth:`measure`. A control counts as "clearly below" when its mean
        return plus one standard deviation stays under the transferred policy's mean.
        """
        out = {
            f"transferred_at_least_{transferred_min}_of_expert": self.measure("transferred")
            >= transferred_min,
            f"source_direct_at_most_{source_max}_of_expert": self.measure("source_direct")
            <= source_max,
        }
        best = self.rows["transferred"].mean
        for row in TRANSFER_ROWS:
            if row.startswith("control_"):
                stats = self.rows[row]
                out[f"{row}_clearly_below_transferred"] = stats.mean + stats.std < best
        return out

    def summary(self) -> dict:
        """Everything as plain JSON types: rows, fractions, verdicts, training metrics, settings."""
        return {
            "rows": {
                row: {
                    **stats.summary(),
                    "fraction_of_expert": self.fraction_of_expert(row),
                    "normalized_return": self.normalized(row),
                    "description": _DESCRIPTIONS[row],
                }
                for row, stats in self.rows.items()
            },
            "verdicts": self.verdicts(),
            "verdict_measure": "fraction_of_expert"
            if self._positive_returns()
            else "normalized_return",
            "target_cvae": self.cvae_metrics,
            "behaviour_cloning": self.bc_metrics,
            **self.settings,
        }

    def table(self) -> str:
        """A markdown table: return mean ± std, success rate, fraction of the expert."""
        lines = [
            "| policy | return (mean ± std) | success | fraction of expert | normalized |",
            "|---|---|---|---|---|",
        ]
        for row, stats in self.rows.items():
            rate = stats.success_rate
            success = (
                "n/a"
                if rate is None
                else f"{round(rate * stats.returns.numel())}/{stats.returns.numel()}"
            )
            lines.append(
                f"| {_DESCRIPTIONS[row]} (`{row}`) | {stats.mean:.1f} ± {stats.std:.1f} | "
                f"{success} | {self.fraction_of_expert(row):.3f} | {self.normalized(row):.3f} |"
            )
        return "\n".join(lines) + "\n"

    def write(self, out_dir: str | Path, *, title: str = "") -> Path:
        """Writes ``table.md``, ``summary.json`` and ``transfer.png`` into ``out_dir``."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table.md").write_text((f"# {title}\n\n" if title else "") + self.table())
        (out / "summary.json").write_text(json.dumps(self.summary(), indent=2))
        plot_transfer(self, out / "transfer.png", title=title)
        return out


def plot_transfer(result: TransferResult, out_png: str | Path, *, title: str = "") -> Path:
    """Bar chart of each row's mean return (± std), with its success rate above the bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(result.rows)
    means = [result.rows[r].mean for r in rows]
    stds = [result.rows[r].std for r in rows]
    colors = ["tab:blue" if r == "transferred" else "tab:gray" for r in rows]
    colors[rows.index("target_expert")] = "k"
    fig, ax = plt.subplots(figsize=(8, 4), dpi=110)
    bars = ax.bar(range(len(rows)), means, yerr=stds, color=colors, capsize=3)
    for bar, r in zip(bars, rows):
        rate = result.rows[r].success_rate
        if rate is not None:
            ax.annotate(
                f"{rate:.0%}",
                (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                ha="center",
                va="bottom",
                fontsize=8,
            )
    ax.set_xticks(range(len(rows)), [r.replace("control_", "ctrl: ") for r in rows], rotation=25)
    ax.set_ylabel("return (mean ± std)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out_png)
    plt.close(fig)
    return Path(out_png)


def transfer_latent_policy(
    latent_policy: Policy,
    source_cvae: ActionCVAE,
    target_demos: TensorDictBase,
    make_target_env: Callable[[], EnvBase],
    target_expert: Policy,
    *,
    episodes: int = 16,
    max_steps: int = 1000,
    success_fn: SuccessFn | None = None,
    cvae_iterations: int = 100_000,
    cvae_beta: float = 1e-3,
    cvae_lr: float = 3e-4,
    batch_size: int = 256,
    seed: int = 0,
    target_init: str = "scratch",
    progress: bool = True,
) -> TransferResult:
    """Trains the target CVAE and the behaviour-cloning control, then evaluates every row.

    Args:
        latent_policy: the source latent policy (a LAPAL actor writing ``"action"`` in
            the source CVAE's latent box).
        source_cvae: the source robot's CVAE (its decoder gives ``source_direct``).
        target_demos: target-robot ``(observation, action)`` demonstrations.
        make_target_env: builds the target base env; called once per row, so every row
            starts from the same seeded initial states.
        target_expert: the target robot's demonstrator.

    Keyword Args:
        episodes: deterministic evaluation episodes per row (paper: 16).
        max_steps: episode cap.
        success_fn: per-step success test (Door: the door is open), or ``None``.
        cvae_iterations, cvae_beta, cvae_lr, batch_size: the target CVAE's training, which
            the behaviour-cloning control gets too (iterations, batch, learning rate).
        seed: torch seed of the two trainings and of the prior control's draws.
        target_init: ``"scratch"``: the target CVAE starts from a fresh initialisation
            (the paper's Section 4.4: a new encoder-decoder trained on the target demos);
            ``"source"``: it starts from the source CVAE's weights and is fine-tuned on
            the target demos (the abstract's "fine-tuning the action encoder-decoder"),
            which may keep the latent actions' meaning closer to the source's. The
            target's own action bounds are kept either way.
    """
    if target_init not in ("scratch", "source"):
        raise ValueError(f"target_init must be 'scratch' or 'source', got {target_init!r}")
    obs_dim = target_demos["observation"].shape[-1]
    if obs_dim != source_cvae.observation_dim:
        raise ValueError(
            f"target demos have {obs_dim}-dim observations, the source CVAE reads "
            f"{source_cvae.observation_dim}: the robots must share the state layout"
        )
    probe = make_target_env()
    spec = probe.action_spec
    action_dim = spec.shape[-1]
    low = spec.space.low.reshape(-1, action_dim)[0]
    high = spec.space.high.reshape(-1, action_dim)[0]
    probe.close()
    torch.manual_seed(seed)
    target_cvae = ActionCVAE(
        obs_dim,
        action_dim,
        latent_dim=source_cvae.latent_dim,
        num_cells=source_cvae.num_cells,
        activation_class=source_cvae.activation_class,
        action_low=low,
        action_high=high,
        latent_bound=source_cvae.latent_bound,
    )
    if target_init == "source":  # every weight of the source; the target's action bounds
        bounds = ("action_loc", "action_scale")
        weights = {k: v for k, v in source_cvae.state_dict().items() if k not in bounds}
        target_cvae.load_state_dict(weights, strict=False)
    cvae_metrics = train_cvae(
        target_cvae,
        target_demos,
        iterations=cvae_iterations,
        batch_size=batch_size,
        lr=cvae_lr,
        beta=cvae_beta,
        progress=progress,
    )
    target_cvae.requires_grad_(False)
    torch.manual_seed(seed)
    bc, bc_metrics = train_behaviour_cloning(
        target_demos,
        num_cells=source_cvae.num_cells,
        iterations=cvae_iterations,
        batch_size=batch_size,
        lr=cvae_lr,
        action_low=low,
        action_high=high,
        progress=progress,
    )
    prior_draws = torch.Generator().manual_seed(seed)

    def latent_env(cvae: ActionCVAE) -> EnvBase:
        return TransformedEnv(make_target_env(), LatentActionTransform(cvae))

    plain = make_target_env
    setups: dict[str, tuple[Callable[[], EnvBase], Callable[[EnvBase], Policy]]] = {
        "source_direct": (lambda: latent_env(source_cvae), lambda env: latent_policy),
        "transferred": (lambda: latent_env(target_cvae), lambda env: latent_policy),
        "target_expert": (plain, lambda env: target_expert),
        "control_zero_latent": (
            lambda: latent_env(target_cvae),
            lambda env: zero_latent_policy(target_cvae.latent_dim),
        ),
        "control_prior_latent": (
            lambda: latent_env(target_cvae),
            lambda env: latent_prior_policy(target_cvae, generator=prior_draws),
        ),
        "control_behaviour_cloning": (plain, lambda env: bc),
        "random": (plain, random_policy),
    }
    rows: dict[str, EpisodeStats] = {}
    for row in TRANSFER_ROWS:
        make_env, make_policy = setups[row]
        env = make_env()
        rows[row] = evaluate_episodes(
            env,
            make_policy(env),
            num_episodes=episodes,
            max_steps=max_steps,
            success_fn=success_fn,
        )
        env.close()
        if progress:
            print(f"[transfer] {row}: {rows[row].mean:.1f} ± {rows[row].std:.1f}", flush=True)
    return TransferResult(
        rows,
        target_cvae,
        bc,
        cvae_metrics,
        bc_metrics,
        settings={
            "episodes": episodes,
            "target_demo_transitions": int(target_demos.shape[0]),
            "cvae_iterations": cvae_iterations,
            "cvae_beta": cvae_beta,
            "cvae_lr": cvae_lr,
            "batch_size": batch_size,
            "seed": seed,
        },
    )
