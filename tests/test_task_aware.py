"""Task-aware LAPAL: gradient routing per parameter group (all three modes), the generator
objective against a module-level reference, moving-encoder rewards, optimisers and their state."""

from __future__ import annotations

import copy
import re

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from torchrl_lapal import (
    ActionCVAE,
    Discriminator,
    DiscriminatorLoss,
    TaskAwareSACLoss,
    logits_to_reward,
)
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import (
    ImitationStep,
    SACUpdater,
    make_adversarial_updater,
    make_sac_loss,
)

OBS, ACT, LAT, B = 6, 5, 2, 16
MODES = ["gail", "task_agnostic", "task_aware"]


class Pipeline:
    """Every network of one run, built the way ``examples/lapal_sac.py`` builds them."""

    def __init__(
        self,
        mode: str,
        consistency_weight: float = 1.0,
        seed: int = 0,
        compile_discriminator: bool = False,
    ) -> None:
        torch.manual_seed(seed)
        self.mode = mode
        self.cvae = (
            None if mode == "gail" else ActionCVAE(OBS, ACT, latent_dim=LAT, num_cells=(16,))
        )
        if self.cvae is not None and mode == "task_agnostic":
            self.cvae.requires_grad_(False)
        policy_dim = ACT if mode == "gail" else LAT
        self.policy_spec = Bounded(-1, 1, shape=(policy_dim,))
        self.actor = make_sac_actor(OBS, self.policy_spec, num_cells=(16,))
        critic_dim = ACT if mode in ("gail", "task_aware") else LAT
        self.critic = make_sac_critic(OBS, critic_dim, num_cells=(16,))
        self.disc = Discriminator(OBS, policy_dim, num_cells=(16,))
        self.demos = TensorDict(
            observation=torch.randn(64, OBS), action=torch.rand(64, ACT) * 2 - 1, batch_size=[64]
        )
        lapal_mode = "task_agnostic" if mode == "gail" else mode
        self.sac = make_sac_loss(
            self.actor,
            self.critic,
            cvae=self.cvae,
            mode=lapal_mode,
            consistency_weight=consistency_weight,
            action_spec=self.policy_spec,
        )
        self.sac.make_value_estimator(gamma=0.99)
        self.updater = make_adversarial_updater(
            self.disc,
            self.demos,
            cvae=self.cvae,
            mode=lapal_mode,
            encoder_lr=1e-3,
            consistency_weight=consistency_weight,
            lr=1e-2,
            update_every_frames=1,
            batch_size=B,
            compile=compile_discriminator,
        )

    def groups(self) -> dict[str, list[torch.Tensor]]:
        """Every trainable tensor of the run, by the group it belongs to."""
        groups = {
            "discriminator": list(self.disc.parameters()),
            "actor": list(self.sac.actor_network_params.values(True, True)),
            "critic": list(self.sac.qvalue_network_params.values(True, True)),
            "alpha": [self.sac.log_alpha],
        }
        if self.cvae is not None:
            groups["encoder"] = list(self.cvae.encoder.parameters())
            groups["decoder"] = list(self.cvae.decoder.parameters())
        return groups

    def agent_batch(self) -> TensorDict:
        policy_dim = self.policy_spec.shape[-1]
        td = TensorDict(
            {
                "observation": torch.randn(B, OBS),
                "action": torch.rand(B, policy_dim) * 2 - 1,
                ("next", "observation"): torch.randn(B, OBS),
                ("next", "reward"): torch.zeros(B, 1),
                ("next", "done"): torch.zeros(B, 1, dtype=torch.bool),
                ("next", "terminated"): torch.zeros(B, 1, dtype=torch.bool),
                ("next", "env_action"): torch.rand(B, ACT) * 2 - 1,
                ("expert", "observation"): self.demos["observation"][:B],
                ("expert", "action"): self.demos["action"][:B],
            },
            batch_size=[B],
        )
        if self.updater.encode is not None:  # task-agnostic: latent written at collection
            td = self.updater.encode(td)
        return td


def _disc_data(run: Pipeline, batch: TensorDict, expert: TensorDict) -> TensorDict:
    """The discriminator loss's input: an expert batch and the agent batch at the updater's keys."""
    return TensorDict(
        expert_observation=expert["observation"],
        expert_action=expert["action"],
        agent_observation=batch["observation"],
        agent_action=batch.get(run.updater.agent_keys[1]),
        batch_size=[B],
    )


def _reached(groups: dict[str, list[torch.Tensor]]) -> set[str]:
    """The groups in which some tensor got a non-zero gradient."""
    return {
        name
        for name, ps in groups.items()
        if any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in ps)
    }


def _zero_grads(groups) -> None:
    for ps in groups.values():
        for p in ps:
            p.grad = None


DISC_REACHES = {
    "gail": {"discriminator"},
    "task_agnostic": {"discriminator"},
    "task_aware": {"discriminator", "encoder"},
}
GEN_REACHES = {
    "gail": {"actor", "critic", "alpha"},
    "task_agnostic": {"actor", "critic", "alpha"},
    "task_aware": {"actor", "critic", "alpha", "decoder"},
}


@pytest.mark.parametrize("mode", MODES)
def test_gradient_routing_per_parameter_group(mode):
    """Discriminator step: D (+ encoder, task-aware); generator step: policy, critic, alpha (+ decoder)."""
    run = Pipeline(mode)
    groups = run.groups()
    batch = run.agent_batch()
    out = run.updater.loss(_disc_data(run, batch, run.updater.expert_buffer.sample()))
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    assert _reached(groups) == DISC_REACHES[mode]

    _zero_grads(groups)
    out = run.sac(run.updater.relabel(batch))
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    assert _reached(groups) == GEN_REACHES[mode]


@pytest.mark.parametrize(
    ("mode", "compiled"),
    [("gail", False), ("task_agnostic", False), ("task_aware", False), ("task_aware", True)],
)
def test_optimiser_steps_move_only_their_groups(mode, compiled):
    """The same routing through the real updaters (optimiser steps, compiled steps included)."""
    run = Pipeline(mode, compile_discriminator=compiled)
    groups = run.groups()
    before = {k: [p.detach().clone() for p in ps] for k, ps in groups.items()}

    def moved() -> set[str]:
        return {
            k
            for k, ps in groups.items()
            if any(not torch.equal(a, p) for a, p in zip(before[k], ps, strict=True))
        }

    run.updater.update(run.agent_batch())
    assert moved() == DISC_REACHES[mode]
    before = {k: [p.detach().clone() for p in ps] for k, ps in groups.items()}
    step = SACUpdater(
        run.sac,
        lr=1e-2,
        compile=compiled,
        reward_fn=run.updater.reward_model.reward,
        reward_keys=("observation", run.updater.reward_action_key),
    )
    step(run.agent_batch())
    assert moved() == GEN_REACHES[mode]


def _reference_generator_losses(loss: TaskAwareSACLoss, batch, next_noise, noise):
    """The task-aware losses written with the modules (cvae.decode, the critic ValueOperators)."""
    cvae, alpha = loss.cvae, loss.log_alpha.exp()

    def critic(params, obs, act):
        qs = []
        for i in range(loss.num_qvalue_nets):
            td = TensorDict(observation=obs, action=act, batch_size=obs.shape[:1])
            with params[i].to_module(loss.qvalue_network):
                qs.append(loss.qvalue_network(td)["state_action_value"].squeeze(-1))
        return torch.stack(qs)

    obs, next_obs = batch["observation"], batch["next", "observation"]
    with torch.no_grad():
        z_next, logp_next = loss.sample_action(loss._actor_params(), next_obs, next_noise)
        a_next = cvae.decode(next_obs, z_next)
        q_next = critic(loss.target_qvalue_network_params, next_obs, a_next)
        target = (
            batch["next", "reward"].squeeze(-1) + 0.99 * (q_next - alpha * logp_next).min(0).values
        )
    q = critic(loss.qvalue_network_params, obs, batch["next", "env_action"])
    loss_q = (
        torch.nn.functional.smooth_l1_loss(q, target.expand_as(q), reduction="none").sum(0).mean()
    )
    z, logp = loss.sample_action(loss._actor_params(), obs, noise)
    detached = loss.qvalue_network_params.detach()
    q_pi = critic(detached, obs, cvae.decode(obs, z)).min(0).values
    loss_actor = (alpha.detach() * logp - q_pi).mean()
    return loss_actor, loss_q


def test_generator_objective_matches_module_reference():
    """Critic on env actions, TD target through the current decoder, decoder gradient via Q(s, h(s, z))."""
    run = Pipeline("task_aware", consistency_weight=0.0)
    loss = run.sac
    batch = run.agent_batch()
    next_noise, noise = loss.draw_noise(batch["observation"])
    out = loss.functional_objective(
        loss.parameter_groups(),
        loss.target_parameters(),
        loss.batch_tensors(batch),
        next_noise,
        noise,
    )
    named = dict(zip(loss.output_names, out, strict=True))
    ref_actor, ref_q = _reference_generator_losses(loss, batch, next_noise, noise)
    torch.testing.assert_close(named["loss_qvalue"], ref_q, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(named["loss_actor"], ref_actor, rtol=1e-5, atol=1e-5)
    decoder = list(run.cvae.decoder.parameters())
    got = torch.autograd.grad(named["loss_actor"], decoder)
    want = torch.autograd.grad(ref_actor, decoder)
    for g, w in zip(got, want, strict=True):
        assert g.abs().sum() > 0
        torch.testing.assert_close(g, w, rtol=1e-4, atol=1e-6)
    # The entropy is the latent policy's; its target is -latent_dim.
    assert float(loss.target_entropy) == -LAT


def test_consistency_terms_reach_only_their_network_and_reduce_reconstruction():
    run = Pipeline("task_aware", consistency_weight=1.0)
    batch = run.agent_batch()
    out = run.sac(batch)
    groups = run.groups()
    out["loss_decoder"].backward()
    assert _reached(groups) == {"decoder"}
    _zero_grads(groups)
    data = _disc_data(run, batch, run.updater.expert_buffer.sample())
    run.updater.loss(data)["loss_encoder_consistency"].backward()
    assert _reached(groups) == {"encoder"}
    # Training the decoder on its consistency term alone lowers the reconstruction error.
    opt = torch.optim.Adam(run.cvae.decoder.parameters(), lr=1e-2)
    first = float(run.sac(batch)["reconstruction_mse"])
    for _ in range(50):
        opt.zero_grad()
        run.sac(batch)["loss_decoder"].backward()
        opt.step()
    assert float(run.sac(batch)["reconstruction_mse"]) < 0.5 * first


def test_missing_expert_pairs_and_bad_options_raise():
    run = Pipeline("task_aware", consistency_weight=1.0)
    batch = run.agent_batch().exclude("expert")
    with pytest.raises(KeyError, match="expert_sample"):
        run.sac(batch)
    assert "loss_decoder" in Pipeline("task_aware", consistency_weight=0.0).sac(batch).keys()  # noqa: SIM118
    with pytest.raises(ValueError, match="mode must be one of"):
        make_sac_loss(run.actor, run.critic, cvae=run.cvae, mode="task-aware")
    with pytest.raises(ValueError, match="consistency_weight"):
        TaskAwareSACLoss(run.actor, run.critic, run.cvae, consistency_weight=-1.0)
    with pytest.raises(ValueError, match="critic"):  # a latent-space critic is rejected
        TaskAwareSACLoss(run.actor, make_sac_critic(OBS, LAT, num_cells=(16,)), run.cvae)


def test_rewards_use_the_current_encoder_for_expert_and_agent():
    run = Pipeline("task_aware")
    batch = run.agent_batch()
    obs, act = batch["observation"], batch["next", "env_action"]
    before = run.updater.reward_model.reward(obs, act)
    with torch.no_grad():
        for p in run.cvae.encoder.parameters():
            p.add_(0.5 * torch.randn_like(p))
    after = run.updater.reward_model.reward(obs, act)
    with torch.no_grad():
        expected = logits_to_reward(run.disc(obs, run.cvae.encode(obs, act)), "log_d")
    assert not torch.allclose(before, after)
    torch.testing.assert_close(after, expected)
    # The discriminator loss encodes expert and agent env actions with that same encoder.
    expert = run.updater.expert_buffer.sample()
    with torch.no_grad():
        out = run.updater.loss(_disc_data(run, batch, expert))
        logits_e = run.disc(
            expert["observation"], run.cvae.encode(expert["observation"], expert["action"])
        )
        logits_a = run.disc(obs, run.cvae.encode(obs, act))
    torch.testing.assert_close(out["logits_expert"], logits_e.mean())
    torch.testing.assert_close(out["logits_agent"], logits_a.mean())


def test_separate_optimisers_learning_rates_and_state_round_trip():
    run = Pipeline("task_aware")
    step = SACUpdater(run.sac, lr={"actor": 1e-3, "critic": 2e-3, "alpha": 3e-3, "decoder": 4e-4})
    rates = {g["name"]: g["lr"] for g in step.optimizer.param_groups}
    assert rates == {"actor": 1e-3, "critic": 2e-3, "alpha": 3e-3, "decoder": 4e-4}
    disc_rates = {g["name"]: g["lr"] for g in run.updater.optimizer.param_groups}
    assert disc_rates == {"discriminator": 1e-2, "encoder": 1e-3}
    sampler = ImitationStep(step, run.agent_batch, run.updater, expert_sample=lambda: run.demos[:B])
    for frames in range(1, 4):
        sampler(frames)
    saved = {
        "sac": run.sac.state_dict(),
        "sac_step": step.state_dict(),
        "cvae": run.cvae.state_dict(),
        "disc": run.disc.state_dict(),
        "updater": run.updater.state_dict(),
    }
    fresh = Pipeline("task_aware", seed=1)
    fresh_step = SACUpdater(
        fresh.sac, lr={"actor": 1e-3, "critic": 2e-3, "alpha": 3e-3, "decoder": 4e-4}
    )
    fresh.cvae.load_state_dict(saved["cvae"])
    fresh.sac.load_state_dict(saved["sac"])
    fresh.disc.load_state_dict(saved["disc"])
    fresh_step.load_state_dict(saved["sac_step"])
    fresh.updater.load_state_dict(saved["updater"])
    for name, ps in run.groups().items():
        for a, b in zip(ps, fresh.groups()[name], strict=True):
            assert torch.equal(a, b), name
    for opt_a, opt_b in (
        (step.optimizer, fresh_step.optimizer),
        (run.updater.optimizer, fresh.updater.optimizer),
    ):
        for ga, gb in zip(opt_a.param_groups, opt_b.param_groups, strict=True):
            assert ga["name"] == gb["name"] and ga["lr"] == gb["lr"]
            for pa, pb in zip(ga["params"], gb["params"], strict=True):
                for key in ("exp_avg", "exp_avg_sq"):
                    assert torch.equal(opt_a.state[pa][key], opt_b.state[pb][key])
    assert fresh_step.num_updates == 3 and fresh.updater.num_updates == 3


def _assert_same_updaters(runs, names) -> None:
    """The two runs' parameters of the groups ``names`` and all their Adam state agree."""
    groups = [run.groups() for run in runs]
    for name in names:
        for a, b in zip(groups[0][name], groups[1][name], strict=True):
            torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
    opts = [run.updater.optimizer for run in runs]
    for g0, g1 in zip(opts[0].param_groups, opts[1].param_groups, strict=True):
        for p0, p1 in zip(g0["params"], g1["params"], strict=True):
            s0, s1 = opts[0].state[p0], opts[1].state[p1]
            assert float(s0["step"]) == float(s1["step"])
            for key in ("exp_avg", "exp_avg_sq"):
                torch.testing.assert_close(s1[key], s0[key], rtol=1e-4, atol=1e-7)


@pytest.mark.parametrize("mode", MODES)
def test_compiled_discriminator_update_matches_eager(mode):
    """The compiled update (loss terms, grad_and_value, clipping, Adam) is the eager one's.

    Without the encoder consistency term (it draws noise) both runs see the same
    batches, so losses, metrics, the moved parameters and every Adam moment agree
    within float tolerance; a small max_grad_norm makes the gradient clip active
    (checked on the eager run's gradients).
    """
    runs = [Pipeline(mode, consistency_weight=0.0, compile_discriminator=c) for c in (False, True)]
    assert [r.updater.compiled for r in runs] == [False, True]
    for run in runs:
        run.updater.max_grad_norm = 0.05
    for _ in range(3):
        batch = runs[0].agent_batch()
        outs = []
        for run in runs:
            torch.manual_seed(0)  # the same expert batch
            outs.append(run.updater.update(batch.clone()).detach())
        grads = [p.grad for p in runs[0].updater._params if p.grad is not None]
        # Clipped in place to the bound: the clip acted (an unclipped norm would be below it).
        assert float(torch.stack([g.norm() for g in grads]).norm()) == pytest.approx(0.05, 1e-4)
        assert set(outs[0].keys()) == set(outs[1].keys())
        for key in outs[0].keys():  # noqa: SIM118 (iterating a TensorDict walks its batch)
            torch.testing.assert_close(outs[1][key], outs[0][key], rtol=1e-4, atol=1e-5)
    _assert_same_updaters(runs, DISC_REACHES[mode])
    assert float(runs[1].updater.optimizer.state[runs[1].updater._params[0]]["step"]) == 3


def test_compiled_discriminator_update_with_consistency_matches_eager():
    """Task-aware with the encoder consistency term: the same noise (Inductor's
    ``fallback_random``) gives the eager update's terms, encoder and discriminator."""
    runs = [Pipeline("task_aware", consistency_weight=1.0, compile_discriminator=c) for c in (0, 1)]
    batch = runs[0].agent_batch()
    outs = []
    with torch._inductor.config.patch(fallback_random=True):
        for run in runs:
            for _ in range(2):
                torch.manual_seed(1)
                out = run.updater.update(batch.clone()).detach()
            outs.append(out)
    assert runs[1].updater.compiled and float(outs[0]["loss_encoder_consistency"]) > 0
    for key in ("loss_encoder_consistency", "encoder_reconstruction_mse", "loss_discriminator"):
        torch.testing.assert_close(outs[1][key], outs[0][key], rtol=1e-4, atol=1e-6)
    _assert_same_updaters(runs, DISC_REACHES["task_aware"])


def test_compiled_discriminator_update_resumes_an_eager_checkpoint():
    """A compiled updater that already ran loads an eager run's state and goes on as eager does."""
    run = Pipeline("task_aware", consistency_weight=0.0)
    for _ in range(2):
        run.updater.update(run.agent_batch())
    saved = run.updater.state_dict(), run.disc.state_dict(), run.cvae.state_dict()
    batch = run.agent_batch()
    copies = []
    for compiled in (False, True):
        fresh = Pipeline(
            "task_aware", consistency_weight=0.0, seed=1, compile_discriminator=compiled
        )
        fresh.updater.update(fresh.agent_batch())  # builds (and compiles) before the load
        # A copy: Optimizer.load_state_dict keeps the very tensors it is given.
        fresh.updater.load_state_dict(copy.deepcopy(saved[0]))
        fresh.disc.load_state_dict(saved[1])
        fresh.cvae.load_state_dict(saved[2])
        torch.manual_seed(0)
        fresh.updater.update(batch.clone())
        copies.append(fresh)
    assert copies[1].updater.compiled and copies[1].updater.num_updates == 3
    _assert_same_updaters(copies, DISC_REACHES["task_aware"])


class _OwnForwardLoss(DiscriminatorLoss):
    def forward(self, tensordict):
        return super().forward(tensordict)


def test_discriminator_compile_failure_falls_back_to_eager_also_when_resumed(monkeypatch):
    """A compiler failure under compile="auto" warns and runs eagerly, in a fresh and a resumed run."""
    from torchrl_lapal.trainers import compiled as compiled_module

    def broken_compile(fn, **kwargs):
        def fail(*args):
            raise RuntimeError("no C++ compiler here")

        return fail

    monkeypatch.setattr(compiled_module.torch, "compile", broken_compile)
    for resumed in (False, True):
        run = Pipeline("gail")
        updater = make_adversarial_updater(
            run.disc, run.demos, lr=1e-2, batch_size=B, compile="auto"
        )
        if resumed:
            updater.load_state_dict({**updater.state_dict(), "num_updates": 5})
        with pytest.warns(UserWarning, match="running the discriminator update eagerly"):
            out = updater.update(run.agent_batch())
        assert not updater.compiled and torch.isfinite(out["loss_discriminator"])
        assert updater.num_updates == 6 if resumed else 1
    strict = make_adversarial_updater(run.disc, run.demos, batch_size=B, compile=True)
    with pytest.raises(RuntimeError, match="no C"):
        strict.update(run.agent_batch())


def test_discriminator_compile_options():
    from torchrl_lapal import DiscriminatorReward
    from torchrl_lapal.trainers import AdversarialRewardUpdater

    run = Pipeline("gail")
    disc, buffer = run.disc, run.updater.expert_buffer

    def updater(loss, optimizer, compile):
        return AdversarialRewardUpdater(
            loss, optimizer, buffer, DiscriminatorReward(disc), compile=compile
        )

    adam = torch.optim.Adam(disc.parameters())
    hooked = Discriminator(OBS, ACT, num_cells=(8,))
    hooked.net[0].register_forward_pre_hook(lambda module, args: None)
    cases = [
        (DiscriminatorLoss(disc, gradient_penalty=1.0), adam, "gradient penalty"),
        (DiscriminatorLoss(disc), torch.optim.SGD(disc.parameters(), 0.1), "SGD"),
        (DiscriminatorLoss(disc), torch.optim.Adam(disc.parameters(), amsgrad=True), "plain"),
        (
            DiscriminatorLoss(disc),
            torch.optim.Adam([torch.zeros(2, requires_grad=True)]),
            "not the loss's",
        ),
        (DiscriminatorLoss(Discriminator(OBS, ACT, spectral_norm=True)), adam, "parametrized"),
        (_OwnForwardLoss(disc), adam, "overrides forward"),
        (DiscriminatorLoss(hooked), torch.optim.Adam(hooked.parameters()), "hooks"),
    ]
    for loss, optimizer, match in cases:
        with pytest.raises(ValueError, match=match):
            updater(loss, optimizer, True)
        assert not updater(loss, optimizer, "auto").compiled  # "auto" runs those eagerly
    with pytest.raises(ValueError, match="compile must be"):
        updater(DiscriminatorLoss(disc), adam, "yes")
    # "auto" with a gradient penalty still updates (eagerly) and reports the penalty.
    eager = updater(DiscriminatorLoss(disc, gradient_penalty=1.0), adam, "auto")
    assert "loss_gradient_penalty" in eager.update(run.agent_batch()).keys()  # noqa: SIM118


def _bias_gemms(code: str) -> list[str]:
    """The addmm/baddbmm calls of Inductor's C++ wrapper ``code`` that add something other
    than an earlier product: a bias, copied into the output before the product.

    An addmm whose input is the output buffer of an earlier mm/bmm/addmm only accumulates
    a second product (a weight gradient summed over two uses of the weight) and is kept.
    """
    calls = list(re.finditer(r"aoti_torch_cpu_(b?addmm|b?mm)_out\((\w+), (\w+)", code))
    bias = []
    for i, call in enumerate(calls):
        if call.group(1) in ("addmm", "baddbmm"):
            earlier = {c.group(2) for c in calls[:i]}  # buffers products were written to
            if call.group(3) not in earlier:
                bias.append(call.group(0))
    return bias


@pytest.mark.parametrize("mode", ["task_agnostic", "task_aware"])
def test_compiled_steps_keep_bias_adds_out_of_the_gemms(mode):
    """The generated code of both compiled steps (SAC with its in-step discriminator
    reward, and the discriminator update) runs every linear layer as a product plus a
    separate bias add: no addmm/baddbmm onto a bias, whose broadcast copy
    ``modules.functional.linear`` avoids."""
    from torch._inductor.utils import run_and_get_code

    run = Pipeline(mode, compile_discriminator=True)
    step = SACUpdater(
        run.sac,
        compile=True,
        reward_fn=run.updater.reward_model.reward,
        reward_keys=("observation", run.updater.reward_action_key),
    )
    _, sac_code = run_and_get_code(step, run.agent_batch())
    _, disc_code = run_and_get_code(run.updater.update, run.agent_batch())
    for code in ("\n".join(sac_code), "\n".join(disc_code)):
        assert "aoti_torch_cpu_mm_out" in code  # C++ wrapper code, with its products
        assert _bias_gemms(code) == []
    # The check does catch a bias GEMM: F.linear's lowering, compiled the same way.
    x, w, b = torch.randn(8, 4), torch.randn(3, 4), torch.randn(3)
    compiled = torch.compile(torch.nn.functional.linear, options={"cpp_wrapper": True})
    _, code = run_and_get_code(compiled, x, w, b)
    assert len(_bias_gemms("\n".join(code))) == 1
