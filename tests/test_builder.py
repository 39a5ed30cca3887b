"""build_imitation: each variant comes out complete, wired the way it is documented."""

from __future__ import annotations

import inspect

import pytest
import torch

from torchrl_lapal import ActionCVAE, FastSACLoss, TaskAwareSACLoss
from torchrl_lapal.data import collect_demonstrations, load_cvae_with_metadata, save_cvae
from torchrl_lapal.envs import ArmReachEnv
from torchrl_lapal.trainers import (
    build_imitation,
    cvae_fit,
    get_algorithm,
    make_expert_policy,
)
from torchrl_lapal.trainers.builder import ALGORITHMS
from torchrl_lapal.trainers.configs import FAST_SAC_ONLY, SACConfig, refuse_fast_only

N, LATENT = 3, 2


@pytest.fixture(scope="module")
def demos():
    env = ArmReachEnv(N, batch_size=[4], seed=0)
    return collect_demonstrations(env, make_expert_policy(f"ArmReach-{N}", env), 4, max_steps=50)


def _build(algo, mode, demos, **kw):
    torch.manual_seed(0)
    env = ArmReachEnv(N, batch_size=[4], seed=1)
    options = {
        "latent_dim": LATENT,
        "cvae_iterations": 20,
        "actor_cells": (16,),
        "critic_cells": (16,),
        "batch_size": 32,
        "compile": False,
        "progress": False,
        **kw,
    }
    return env, build_imitation(get_algorithm(algo, mode), demos, env.action_spec, **options)


@pytest.mark.parametrize(
    ("algo", "mode", "loss_cls", "policy_dim", "critic_dim", "reward_key"),
    [
        ("gail", "task_agnostic", FastSACLoss, N, N, "action"),
        ("lapal", "task_agnostic", FastSACLoss, LATENT, LATENT, "latent_action"),
        ("lapal", "task_aware", TaskAwareSACLoss, LATENT, N, ("next", "env_action")),
    ],
)
def test_each_variant_is_wired_as_documented(
    demos, algo, mode, loss_cls, policy_dim, critic_dim, reward_key
):
    env, run = _build(algo, mode, demos)
    assert type(run.loss) is loss_cls
    assert run.policy_spec.shape[-1] == policy_dim
    first = next(m for m in run.critic.modules() if isinstance(m, torch.nn.Linear))
    assert first.in_features == demos["observation"].shape[-1] + critic_dim
    assert run.adversarial.reward_action_key == reward_key
    assert run.sac_step.reward_fn == run.adversarial.reward_model.reward
    assert (run.cvae is None) == (algo == "gail")
    if run.cvae is not None:  # trained, frozen unless task-aware
        assert run.cvae_metrics["reconstruction_mse"] < float(demos["action"].var(0).mean())
        trainable = {p.requires_grad for p in run.cvae.parameters()}
        assert trainable == {mode == "task_aware"}
    assert (run.adversarial.encode is not None) == (algo == "lapal" and mode == "task_agnostic")
    assert (run.step.expert_sample is not None) == (mode == "task_aware")
    # A collected rollout is stored with exactly the keys the updates read, then trained on.
    with torch.no_grad():  # as a collector runs the policy
        run.store(run.wrap_env(env).rollout(16, run.actor))
    assert len(run.replay) == 64
    assert set(run.replay.storage[:1].keys(True, True)) - {"index"} == {
        k if isinstance(k, str) else tuple(k) for k in run.stored_keys
    }
    before = [p.clone() for p in run.actor.parameters()]
    run.step(frames=64)
    assert run.sac_step.num_updates == 1 and run.adversarial.num_updates == 1
    assert any(not torch.equal(a, b) for a, b in zip(before, run.actor.parameters()))


def test_gradient_penalty_through_the_encoder_is_wired_task_aware_only(demos):
    env, run = _build(
        "lapal", "task_aware", demos, gradient_penalty=1.0, gradient_penalty_space="env_action"
    )
    assert run.adversarial.loss.gradient_penalty_through_encoder
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    run.step(frames=64)
    assert run.adversarial.num_updates == 1
    _, default = _build("lapal", "task_aware", demos, gradient_penalty=1.0)
    assert not default.adversarial.loss.gradient_penalty_through_encoder
    with pytest.raises(ValueError, match="needs gradient_penalty > 0"):
        _build("lapal", "task_aware", demos, gradient_penalty_space="env_action")
    for algo, mode in (("gail", "task_agnostic"), ("lapal", "task_agnostic")):
        with pytest.raises(ValueError, match="needs a CVAE and mode='task_aware'"):
            _build(algo, mode, demos, gradient_penalty=1.0, gradient_penalty_space="env_action")


@pytest.mark.parametrize("algo", ["lapal", "gail"])
def test_expert_bc_reads_the_expert_buffers_pairs_in_the_policys_space(demos, algo):
    env, run = _build(algo, "task_agnostic", demos, expert_bc_weight=0.5)
    assert run.loss.expert_bc_weight == pytest.approx(0.5)
    assert run.step.expert_sample is not None
    expert = run.step.expert_sample()
    assert expert["action"].shape[-1] == run.policy_spec.shape[-1]  # latents for LAPAL
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    out = run.step(frames=64)
    assert 0 < float(out["expert_bc_mse"]) < 4  # actions in a [-1, 1]-scaled box
    with pytest.raises(ValueError, match="expert_bc_weight is for GAIL and task-agnostic"):
        _build("lapal", "task_aware", demos, expert_bc_weight=0.5)
    with pytest.raises(ValueError, match="env_reward=True is the oracle"):
        _build(algo, "task_agnostic", demos, expert_bc_weight=0.5, env_reward=True)


def test_state_dict_round_trip_restores_every_piece(demos):
    env, run = _build("lapal", "task_aware", demos)
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    for _ in range(3):
        run.step(frames=64)
    state = run.state_dict()
    _, again = _build("lapal", "task_aware", demos, cvae_state=state["cvae"])
    assert again.cvae_metrics == {}  # restored, not trained
    again.load_state_dict(state)
    assert again.sac_step.num_updates == 3
    for a, b in zip(run.loss.parameters(), again.loss.parameters()):
        assert torch.equal(a, b)
    for a, b in zip(run.discriminator.parameters(), again.discriminator.parameters()):
        assert torch.equal(a, b)
    assert again.adversarial.num_updates == run.adversarial.num_updates


def test_a_saved_cvae_is_used_as_is_and_a_mismatched_one_refused(demos, tmp_path):
    _, first = _build("lapal", "task_agnostic", demos)
    with torch.no_grad():  # weights that retraining with the same seed would not give
        for p in first.cvae.parameters():
            p.add_(0.01 * torch.randn_like(p))
    save_cvae(first.cvae, tmp_path / "cvae")
    _, shared = _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "cvae")
    for a, b in zip(first.cvae.state_dict().values(), shared.cvae.state_dict().values()):
        assert torch.equal(a, b)
    assert shared.cvae_metrics == cvae_fit(first.cvae, demos)  # its fit on these demos
    assert all(not p.requires_grad for p in shared.cvae.parameters())  # frozen, as trained ones
    with pytest.raises(ValueError, match=r"latent_dim 2 \(this run: 3\)"):
        _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "cvae", latent_dim=3)
    with pytest.raises(ValueError, match=r"num_cells \(256, 256\) \(this run: \(8,\)\)"):
        _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "cvae", cvae_cells=(8,))
    other = ActionCVAE(N + 1, N, latent_dim=LATENT, action_low=-2.0, action_high=2.0)
    save_cvae(other, tmp_path / "other")  # another env's: more observations, wider actions
    with pytest.raises(
        ValueError, match=r"observation_dim 4 \(this run: 12\); action_scale \[2\.0"
    ):
        _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "other")
    save_cvae(first.cvae, tmp_path / "tagged", metadata={"env": "ArmReach-4"})
    loaded, info = load_cvae_with_metadata(tmp_path / "tagged")
    assert info["env"] == "ArmReach-4" and info["latent_dim"] == LATENT
    assert all(torch.equal(a, b) for a, b in zip(loaded.parameters(), first.cvae.parameters()))
    with pytest.raises(ValueError, match=r"env ArmReach-4 \(this run: ArmReach-3\)"):
        _build(
            "lapal", "task_agnostic", demos, cvae_path=tmp_path / "tagged", env_name="ArmReach-3"
        )
    _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "tagged", env_name="ArmReach-4")
    _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "cvae", env_name="ArmReach-3")
    with pytest.raises(ValueError, match="is a folder"):
        _build("lapal", "task_agnostic", demos, cvae_path=tmp_path)
    with pytest.raises(FileNotFoundError, match="not found"):
        _build("lapal", "task_agnostic", demos, cvae_path=tmp_path / "missing")
    with pytest.raises(ValueError, match="cvae_path is for LAPAL; gail has no CVAE"):
        _build("gail", "task_agnostic", demos, cvae_path=tmp_path / "cvae")


@pytest.mark.parametrize(
    ("mode", "compile"),
    [
        ("task_agnostic", False),
        ("task_aware", False),
        # The compiled step reads each group's rate at every call (~20 s to compile).
        pytest.param("task_agnostic", True, marks=pytest.mark.slow),
    ],
)
def test_actor_delay_holds_the_policy_side_while_the_critic_learns(demos, mode, compile):
    env, run = _build("lapal", mode, demos, actor_delay_frames=128, compile=compile)
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    groups = {g["name"]: g["params"] for g in run.sac_step.optimizer.param_groups}
    held = [n for n in groups if n != "critic"]
    assert sorted(held) == sorted(
        ["actor", "alpha"] + (["decoder"] if mode == "task_aware" else [])
    )

    def snapshot():
        return {n: [p.detach().clone() for p in ps] for n, ps in groups.items()}

    def moved(before):
        return {
            n
            for n, ps in groups.items()
            if any(not torch.equal(a, b) for a, b in zip(before[n], ps))
        }

    before = snapshot()
    for frames in (64, 96, 127):
        run.step(frames=frames)
    assert moved(before) == {"critic"}  # the policy side is held
    before = snapshot()
    run.step(frames=128)
    assert moved(before) == set(groups)  # from actor_delay_frames on, every group learns
    lrs = {g["name"]: g["lr"] for g in run.sac_step.optimizer.param_groups}
    assert lrs["actor"] == lrs["critic"] == pytest.approx(3e-4)


def test_a_run_resumed_inside_the_actor_delay_releases_the_policy_at_its_frame(demos):
    env, run = _build("lapal", "task_agnostic", demos, actor_delay_frames=128)
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    run.step(frames=64)
    state = run.state_dict()  # saved inside the delay: the actor's rate is 0 in it
    assert {g["name"]: g["lr"] for g in state["sac_optimizer"]["param_groups"]}["actor"] == 0
    _, again = _build(
        "lapal", "task_agnostic", demos, actor_delay_frames=128, cvae_state=state["cvae"]
    )
    again.load_state_dict(state)
    again.replay.extend(run.replay[:])
    actor = [p.clone() for p in again.actor.parameters()]
    again.step(frames=96)
    assert all(torch.equal(a, b) for a, b in zip(actor, again.actor.parameters()))
    again.step(frames=128)
    assert any(not torch.equal(a, b) for a, b in zip(actor, again.actor.parameters()))
    lrs = {g["name"]: g["lr"] for g in again.sac_step.optimizer.param_groups}
    assert lrs["actor"] == lrs["alpha"] == pytest.approx(3e-4)
    # Released once: a later change to the rates (a user's scheduler) is left alone.
    again.sac_step.optimizer.param_groups[0]["lr"] = 1e-5
    again.step(frames=192)
    assert again.sac_step.optimizer.param_groups[0]["lr"] == 1e-5


FAST_ONLY_VALUES = {
    "actor_lr": 1e-5,
    "actor_delay_frames": 10,
    "latent_prior_weight": 0.1,
    "expert_bc_weight": 0.1,
}


@pytest.mark.parametrize("name", sorted(FAST_SAC_ONLY))
def test_fast_only_options_are_refused_with_torchrls_sac_loss(demos, name):
    value = {name: FAST_ONLY_VALUES[name]}
    why = FAST_SAC_ONLY[name][1]
    with pytest.raises(ValueError, match=f"{name} needs sac_loss='fast' \\({why}"):
        _build("lapal", "task_agnostic", demos, sac_loss="torchrl", **value)
    with pytest.raises(ValueError, match=f"sac.{name} needs sac.loss=fast"):
        SACConfig(loss="torchrl", **value)
    _build("lapal", "task_agnostic", demos, **value)  # the fast loss takes it


def test_only_an_unused_fast_only_option_passes_with_torchrls_sac_loss():
    unused = {name: default for name, (default, _) in FAST_SAC_ONLY.items()}
    refuse_fast_only("torchrl", unused)
    with pytest.raises(ValueError, match="actor_lr needs"):  # 0.0 is a rate, not "unset"
        refuse_fast_only("torchrl", {**unused, "actor_lr": 0.0})
    with pytest.raises(KeyError):
        refuse_fast_only("torchrl", {"actor_lr": None})


@pytest.mark.parametrize("name", sorted(FAST_SAC_ONLY))
def test_a_fast_only_options_unused_value_is_its_default_everywhere(name):
    # A default that drifted from the table would make the default config refuse
    # sac.loss=torchrl, or let a set value through unnoticed.
    unused = FAST_SAC_ONLY[name][0]
    assert getattr(SACConfig(), name) == unused
    assert inspect.signature(build_imitation).parameters[name].default == unused


@pytest.mark.parametrize("mode", ["task_agnostic", "task_aware"])
def test_latent_prior_weight_reaches_the_sac_loss(demos, mode):
    _, run = _build("lapal", mode, demos, latent_prior_weight=0.1)
    assert run.loss.latent_prior_weight == pytest.approx(0.1)


def test_latent_prior_weight_is_refused_where_there_is_no_latent_policy(demos):
    with pytest.raises(ValueError, match="gail has no latent space"):
        _build("gail", "task_agnostic", demos, latent_prior_weight=0.1)


@pytest.mark.parametrize("mode", ["task_agnostic", "task_aware"])
def test_the_actor_gets_its_own_learning_rate(demos, mode):
    _, run = _build("lapal", mode, demos, actor_lr=3e-5, decoder_lr=1e-4)
    lrs = {g["name"]: g["lr"] for g in run.sac_step.optimizer.param_groups}
    assert lrs["actor"] == pytest.approx(3e-5)
    assert lrs["critic"] == lrs["alpha"] == pytest.approx(3e-4)
    assert lrs.get("decoder") == (pytest.approx(1e-4) if mode == "task_aware" else None)


def test_the_same_seed_builds_the_same_run(demos):
    _, first = _build("lapal", "task_agnostic", demos)
    _, second = _build("lapal", "task_agnostic", demos)
    for a, b in zip(first.loss.parameters(), second.loss.parameters()):
        assert torch.equal(a, b)
    for a, b in zip(first.cvae.parameters(), second.cvae.parameters()):
        assert torch.equal(a, b)


def test_bad_choices_are_refused(demos):
    assert set(ALGORITHMS) == {
        ("gail", "task_agnostic"),
        ("lapal", "task_agnostic"),
        ("lapal", "task_aware"),
    }
    with pytest.raises(ValueError, match="algo must be"):
        get_algorithm("bc")
    with pytest.raises(ValueError, match="mode must be one of"):
        get_algorithm("lapal", "aware")
    with pytest.raises(ValueError, match="needs sac_loss='fast'"):
        _build("lapal", "task_aware", demos, sac_loss="torchrl")
    with pytest.raises(ValueError, match="sac_loss must be"):
        _build("gail", "task_agnostic", demos, sac_loss="sb3")


@pytest.mark.parametrize("compile", [False, True])
def test_the_actor_average_follows_every_sac_update(demos, compile):
    decay = 0.5  # a short horizon: each update moves the average visibly
    env, run = _build("lapal", "task_agnostic", demos, actor_average_decay=decay, compile=compile)
    assert run.eval_actor is run.actor_average.module and run.eval_actor is not run.actor
    with torch.no_grad():
        run.store(run.wrap_env(env).rollout(16, run.actor))
    start = [p.detach().clone() for p in run.actor.parameters()]
    expected = None
    for _ in range(4):
        run.step(frames=64)
        online = [p.detach().clone() for p in run.actor.parameters()]
        # the first update copies the weights, each later one moves by 1 - decay towards them
        expected = (
            online if expected is None else [e.lerp(o, 1 - decay) for e, o in zip(expected, online)]
        )
    assert any(not torch.equal(a, b) for a, b in zip(start, online))  # the actor learned
    for got, want in zip(run.actor_average.module.parameters(), expected):
        torch.testing.assert_close(got, want)
    assert run.actor_average.num_updates == run.sac_step.num_updates == 4
    assert run.sac_step.compiled == compile
    # checkpoints carry it; a run built without one keeps none
    state = run.state_dict()
    _, again = _build("lapal", "task_agnostic", demos, actor_average_decay=decay)
    again.load_state_dict(state)
    for a, b in zip(again.eval_actor.parameters(), run.eval_actor.parameters()):
        assert torch.equal(a, b)
    _, plain = _build("lapal", "task_agnostic", demos)
    assert plain.actor_average is None and plain.eval_actor is plain.actor
    assert "actor_average" not in plain.state_dict()
    with pytest.raises(ValueError, match="no averaged actor"):
        again.load_state_dict(plain.state_dict())
    _, other = _build("lapal", "task_agnostic", demos, actor_average_decay=0.9)
    with pytest.raises(ValueError, match=r"decay 0\.5, this one 0\.9"):
        other.load_state_dict(state)


@pytest.mark.parametrize("decay", [-0.1, 1.0, 1.5])
def test_an_actor_average_decay_outside_its_range_is_refused(demos, decay):
    with pytest.raises(ValueError, match="actor_average_decay must be in"):
        _build("gail", "task_agnostic", demos, actor_average_decay=decay)
    with pytest.raises(ValueError, match=r"sac\.actor_average_decay must be in"):
        SACConfig(actor_average_decay=decay)
