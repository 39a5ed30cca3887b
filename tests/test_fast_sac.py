"""FastSACLoss and the SACUpdater paths agree with TorchRL's SACLoss + Adam + SoftUpdate."""

from __future__ import annotations

import copy
import warnings

import pytest
import torch
from tensordict import NonTensorData, TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SACLoss, ValueEstimators

from torchrl_lapal import ActionCVAE, Discriminator
from torchrl_lapal.data import UniformStorageSampler
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.objectives import FastSACLoss
from torchrl_lapal.trainers import ImitationStep, SACUpdater, make_adversarial_updater

OBS, ACT, B = 5, 3, 64


def _nets(low=-1.0, high=1.0, cells=(32, 32)):
    spec = Bounded(low, high, shape=(ACT,))
    return (
        spec,
        make_sac_actor(OBS, spec, num_cells=cells),
        make_sac_critic(OBS, ACT, num_cells=cells),
    )


def _batch(low=-1.0, high=1.0, n=B):
    return TensorDict(
        {
            "observation": torch.randn(n, OBS),
            "action": torch.rand(n, ACT) * (high - low) + low,
            ("next", "observation"): torch.randn(n, OBS),
            ("next", "reward"): torch.randn(n, 1),
            ("next", "done"): torch.rand(n, 1) < 0.2,
            ("next", "terminated"): torch.rand(n, 1) < 0.2,
        },
        batch_size=[n],
    )


def _pair(low=-1.0, high=1.0, **kwargs):
    """A SACLoss and a FastSACLoss with identical parameters."""
    spec, actor, critic = _nets(low, high)
    kwargs = {"alpha_init": 0.3, "action_spec": spec, **kwargs}
    ref = SACLoss(actor, critic, **kwargs)
    ref.make_value_estimator(gamma=0.9)
    ref(_batch(low, high))  # materialises SACLoss's lazy buffers
    fast = FastSACLoss(*_nets(low, high)[1:], **kwargs)
    fast.make_value_estimator(gamma=0.9)
    fast.load_state_dict(ref.state_dict())
    return ref, fast


@pytest.mark.parametrize("loss_function", ["smooth_l1", "l2"])
@pytest.mark.parametrize("bounds", [(-1.0, 1.0), (-2.0, 0.5)])
@pytest.mark.parametrize("n", [B, OBS - 1])  # first layer as obs @ W^T / as W @ obs^T
def test_same_losses_and_gradients_as_torchrl(loss_function, bounds, n):
    ref, fast = _pair(*bounds, loss_function=loss_function, min_alpha=0.01, max_alpha=10.0)
    assert set(ref.state_dict()) == set(fast.state_dict())  # checkpoints interchange
    batch = _batch(*bounds, n=n)
    outs, grads = [], []
    for loss in (ref, fast):
        torch.manual_seed(1)  # same noise: FastSACLoss draws it in SACLoss's order
        out = loss(batch.clone())
        loss.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        outs.append(out.detach())
        grads.append({n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None})
    for key in ("loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"):
        torch.testing.assert_close(outs[1][key], outs[0][key], rtol=1e-5, atol=1e-5)
    assert set(grads[0]) == set(grads[1]) and len(grads[0]) >= 13  # actor, critics, log_alpha
    for name in grads[0]:
        torch.testing.assert_close(grads[1][name], grads[0][name], rtol=1e-4, atol=1e-6)


def test_each_loss_term_reaches_only_its_parameters():
    _, fast = _pair()
    out = fast(_batch())
    groups = fast.parameter_groups()
    for term, owner in (
        ("loss_qvalue", "critic"),
        ("loss_actor", "actor"),
        ("loss_alpha", "alpha"),
    ):
        fast.zero_grad()
        out[term].backward(retain_graph=True)
        for name, params in groups.items():
            touched = any(p.grad is not None and p.grad.abs().sum() > 0 for p in params)
            assert touched == (name == owner), (term, name)


def _plain_and_with(alpha_init=0.3, **option):
    """Two FastSACLosses with identical parameters, without and with ``option``."""
    spec, actor, critic = _nets()
    kw = {"action_spec": spec, "alpha_init": alpha_init}
    plain = FastSACLoss(actor, critic, **kw)
    changed = FastSACLoss(*_nets()[1:], **kw, **option)
    for loss in (plain, changed):
        loss.make_value_estimator(gamma=0.9)
    changed.load_state_dict(plain.state_dict())
    return plain, changed


def test_latent_prior_adds_its_term_to_the_actor_loss_only():
    weight = 0.7
    plain, pulled = _plain_and_with(latent_prior_weight=weight)
    tensors = plain.batch_tensors(_batch())
    next_noise, noise = plain.draw_noise(tensors[0])
    outs = [
        loss.functional_objective(
            loss.parameter_groups(), loss.target_parameters(), tensors, next_noise, noise
        )
        for loss in (plain, pulled)
    ]
    # The term, from the actor's sample and the critics (computed here, not by the loss).
    obs = tensors[0]
    action, _ = plain.sample_action(plain.parameter_groups()["actor"], obs, noise)
    q = plain._critic_ensemble(plain.parameter_groups()["critic"], obs, action).min(0).values
    term = weight * q.abs().mean() * 0.5 * action.pow(2).sum(-1).mean()
    assert term > 0
    torch.testing.assert_close(outs[1][0], outs[0][0] + term)
    for name, a, b in zip(plain.output_names[1:], outs[0][1:], outs[1][1:]):
        torch.testing.assert_close(a, b, msg=name)  # critic, temperature: untouched


def test_latent_prior_pulls_the_policy_towards_the_prior_centre():
    batch = _batch()

    def mean_abs_action(weight):
        torch.manual_seed(3)
        _, loss = _plain_and_with(1e-4, latent_prior_weight=weight)  # next to no entropy bonus
        actor = loss.parameter_groups()["actor"]
        with torch.no_grad():  # start in a corner of the box: tanh(1.5) = 0.91
            actor[-1][:ACT] += 1.5  # the last layer's bias, loc half
        opt = torch.optim.Adam(actor, lr=1e-2)
        for _ in range(50):
            opt.zero_grad()
            loss(batch.clone())["loss_actor"].backward()
            opt.step()
        with torch.no_grad():
            loc, _ = loss._loc_scale(actor, batch["observation"])
        return loc.tanh().abs().mean().item()

    free, pulled = mean_abs_action(0.0), mean_abs_action(5.0)
    assert pulled < 0.5 * free, (free, pulled)


def test_latent_prior_in_task_aware_reads_the_latent_and_moves_only_the_actor():
    from torchrl_lapal.trainers import make_sac_loss

    latent_dim, weight = 2, 0.7
    cvae = ActionCVAE(OBS, ACT, latent_dim=latent_dim, num_cells=(16,))
    latent = Bounded(-1, 1, shape=(latent_dim,))

    def build(w):
        actor = make_sac_actor(OBS, latent, num_cells=(16,))
        critic = make_sac_critic(OBS, ACT, num_cells=(16,))
        kw = {"action_spec": latent, "consistency_weight": 0.0, "latent_prior_weight": w}
        loss = make_sac_loss(actor, critic, cvae=cvae, mode="task_aware", **kw)
        loss.make_value_estimator(gamma=0.9)
        return loss

    plain, pulled = build(0.0), build(weight)
    pulled.load_state_dict(plain.state_dict())
    batch = _batch()
    # (observation, env action, reward, next observation, terminated; no expert pairs)
    tensors = (*FastSACLoss.batch_tensors(plain, batch), None, None, None)
    next_noise, noise = plain.draw_noise(tensors[0])
    assert noise.shape[-1] == latent_dim
    actor_loss, grads = [], []
    for loss in (plain, pulled):
        groups = loss.parameter_groups()
        out = loss.functional_objective(
            groups, loss.target_parameters(), tensors, next_noise, noise
        )
        actor_loss.append(out[0])
        grads.append(torch.autograd.grad(out[0], [*groups["actor"], *groups["decoder"]]))
    groups = plain.parameter_groups()
    obs = tensors[0]
    z, _ = plain.sample_action(groups["actor"], obs, noise)
    q = plain._critic_ensemble(groups["critic"], obs, plain.decode(groups["decoder"], obs, z))
    term = weight * q.min(0).values.abs().mean() * 0.5 * z.pow(2).sum(-1).mean()
    torch.testing.assert_close(actor_loss[1], actor_loss[0] + term)  # on the latent z
    n_actor = len(groups["actor"])
    for a, b in zip(grads[0][n_actor:], grads[1][n_actor:]):
        torch.testing.assert_close(a, b)  # the decoder's gradient: unchanged by the term
    assert any(not torch.allclose(a, b) for a, b in zip(grads[0][:n_actor], grads[1][:n_actor]))


def _with_expert(batch, n=B):
    batch = batch.clone()
    batch["expert"] = TensorDict(
        observation=torch.randn(n, OBS), action=torch.rand(n, ACT) * 1.6 - 0.8, batch_size=[n]
    )
    return batch


def test_expert_bc_adds_its_term_to_the_actor_loss_only():
    weight = 0.7
    plain, cloning = _plain_and_with(expert_bc_weight=weight)
    batch = _with_expert(_batch())
    assert "expert_bc_mse" in cloning.output_names and "expert_bc_mse" not in plain.output_names
    tensors = cloning.batch_tensors(batch)
    next_noise, noise = plain.draw_noise(tensors[0])
    outs = [
        loss.functional_objective(
            loss.parameter_groups(), loss.target_parameters(), tensors, next_noise, noise
        )
        for loss in (plain, cloning)
    ]
    # The term, from the actor's deterministic action on expert states (computed here).
    groups = plain.parameter_groups()
    obs, expert_obs, expert_action = tensors[0], tensors[5], tensors[6]
    action, _ = plain.sample_action(groups["actor"], obs, noise)
    q = plain._critic_ensemble(groups["critic"], obs, action).min(0).values
    loc, _ = plain._loc_scale(groups["actor"], expert_obs)
    sq_err = (loc.tanh() - expert_action).pow(2).sum(-1).mean()  # the box is [-1, 1]
    term = weight * q.abs().mean() * 0.5 * sq_err
    assert term > 0
    torch.testing.assert_close(outs[1][0], outs[0][0] + term)
    torch.testing.assert_close(outs[1][-1], sq_err / ACT)  # expert_bc_mse
    for name, a, b in zip(plain.output_names[1:], outs[0][1:], outs[1][1:]):
        torch.testing.assert_close(a, b, msg=name)  # critic, temperature: untouched


def test_expert_bc_moves_the_policy_to_the_expert_and_needs_expert_pairs():
    batch = _with_expert(_batch())

    def bc_error(weight):
        torch.manual_seed(3)
        plain, cloning = _plain_and_with(1e-4, expert_bc_weight=weight)
        loss = cloning if weight > 0 else plain  # plain: the same start, without the term
        actor = loss.parameter_groups()["actor"]
        opt = torch.optim.Adam(actor, lr=1e-2)
        for _ in range(60):
            opt.zero_grad()
            loss(batch.clone())["loss_actor"].backward()
            opt.step()
        with torch.no_grad():
            loc, _ = loss._loc_scale(actor, batch["expert", "observation"])
            return float((loc.tanh() - batch["expert", "action"]).pow(2).mean())

    assert bc_error(5.0) < 0.5 * bc_error(0.0)
    _, cloning = _plain_and_with(expert_bc_weight=1.0)
    with pytest.raises(KeyError, match=r"expert_bc_weight=1\.0\) reads expert pairs"):
        cloning(_batch())
    spec, actor, critic = _nets()
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="expert_bc_weight must be finite and >= 0"):
            FastSACLoss(actor, critic, action_spec=spec, expert_bc_weight=bad)


def test_latent_prior_weight_is_checked():
    spec, actor, critic = _nets()
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="latent_prior_weight must be finite and >= 0"):
            FastSACLoss(actor, critic, action_spec=spec, latent_prior_weight=bad)


def _relabel_fn():
    w = torch.randn(OBS + ACT)
    return lambda obs, act: torch.cat([obs, act], -1) @ w


@pytest.mark.parametrize("n", [B, OBS - 1])  # first layer as obs @ W^T / as W @ obs^T
def test_updater_paths_agree_and_relabel_inside_the_step(n):
    """5 steps: SACLoss+Adam+SoftUpdate == FastSACLoss eager == compiled, rewards from reward_fn."""
    reward_fn = _relabel_fn()
    batch = _batch(-2.0, 0.5, n=n)
    relabelled = batch.clone()
    relabelled["next", "reward"] = reward_fn(batch["observation"], batch["action"]).unsqueeze(-1)
    ref, fast = _pair(-2.0, 0.5)
    compiled = copy.deepcopy(fast)
    steps = [
        (SACUpdater(ref, lr=1e-3, tau=0.05), relabelled),
        (SACUpdater(fast, lr=1e-3, tau=0.05, reward_fn=reward_fn), batch),
        (SACUpdater(compiled, lr=1e-3, tau=0.05, reward_fn=reward_fn, compile=True), batch),
        (
            SACUpdater(
                copy.deepcopy(fast),
                lr=1e-3,
                tau=0.05,
                reward_fn=reward_fn,
                compile=True,
                cpp_wrapper=False,
            ),
            batch,
        ),
    ]
    for step, data in steps:
        torch.manual_seed(3)
        for _ in range(5):
            out = step(data.clone())
        assert step.num_updates == 5
    # checked after the steps: a C++-wrapper compile that failed would have switched it off
    assert steps[2][0].compiled and steps[2][0].cpp_wrapper  # the CPU default
    assert steps[3][0].compiled and not steps[3][0].cpp_wrapper  # Inductor's Python wrapper
    states = [step.loss.state_dict() for step, _ in steps]
    for state in states[1:]:
        for key, value in states[0].items():
            torch.testing.assert_close(state[key], value, rtol=1e-4, atol=1e-5, msg=key)
    # The parameters moved (a comparison of unchanged weights would prove nothing).
    assert not torch.allclose(states[0]["log_alpha"], torch.tensor(0.3).log())
    assert float(out["alpha"]) > 0
    # Adam's state is a torch.optim.Adam state on every path: identical after 5 steps.
    for a, b in zip(
        steps[0][0].optimizer.state.values(), steps[2][0].optimizer.state.values(), strict=False
    ):
        assert float(a["step"]) == float(b["step"]) == 5


def test_expert_bc_compiled_step_matches_eager():
    """The compiled SAC step reads the expert pairs and reports expert_bc_mse as eager does."""
    batch = _with_expert(_batch())
    _, cloning = _plain_and_with(expert_bc_weight=1.0)
    steps = [
        SACUpdater(cloning, lr=1e-3, tau=0.05),
        SACUpdater(copy.deepcopy(cloning), lr=1e-3, tau=0.05, compile=True),
    ]
    outs = []
    for step in steps:
        torch.manual_seed(3)
        for _ in range(3):
            out = step(batch.clone())
        outs.append(out)
    assert steps[1].compiled
    assert set(outs[0].keys()) == set(outs[1].keys()) >= {"expert_bc_mse", "loss_actor"}
    torch.testing.assert_close(
        outs[1]["expert_bc_mse"], outs[0]["expert_bc_mse"], rtol=1e-4, atol=1e-6
    )
    for key, value in steps[0].loss.state_dict().items():
        torch.testing.assert_close(
            steps[1].loss.state_dict()[key], value, rtol=1e-4, atol=1e-5, msg=key
        )


def test_per_group_learning_rates():
    _, fast = _pair()
    step = SACUpdater(fast, lr={"actor": 0.0, "critic": 1e-3, "alpha": 0.0})
    groups = {g["name"]: g["lr"] for g in step.optimizer.param_groups}
    assert groups == {"actor": 0.0, "critic": 1e-3, "alpha": 0.0}
    before = {k: [p.clone() for p in v] for k, v in fast.parameter_groups().items()}
    step(_batch())
    after = fast.parameter_groups()
    assert all(torch.equal(a, b) for a, b in zip(before["actor"], after["actor"], strict=True))
    assert torch.equal(before["alpha"][0], after["alpha"][0])
    assert any(
        not torch.equal(a, b) for a, b in zip(before["critic"], after["critic"], strict=True)
    )
    with pytest.raises(ValueError, match="per-group"):
        SACUpdater(_pair()[0], lr={"actor": 1e-3})
    with pytest.raises(ValueError, match="per-group"):
        SACUpdater(_pair()[1], lr={"policy": 1e-3})


def test_state_dict_round_trip_between_paths():
    _, fast = _pair()
    eager = SACUpdater(fast)
    for _ in range(2):
        eager(_batch())
    state = copy.deepcopy(eager.state_dict())
    _, other = _pair()
    other.load_state_dict(fast.state_dict())
    resumed = SACUpdater(other)
    resumed.load_state_dict(state)
    assert resumed.num_updates == 2
    for a, b in zip(eager.optimizer.state.values(), resumed.optimizer.state.values(), strict=True):
        torch.testing.assert_close(a["exp_avg"], b["exp_avg"])


def test_compile_auto_falls_back_to_eager(monkeypatch):
    _, fast = _pair()

    def broken_compile(fn, **kwargs):
        def fail(*args, **kw):
            raise RuntimeError("no C++ compiler")

        return fail

    monkeypatch.setattr(torch, "compile", broken_compile)
    step = SACUpdater(fast, compile="auto")
    with pytest.warns(UserWarning, match="running SAC eagerly"):
        out = step(_batch())
    assert not step.compiled and step.num_updates == 1 and torch.isfinite(out["loss_qvalue"])
    strict = SACUpdater(copy.deepcopy(fast), compile=True)
    with pytest.raises(RuntimeError, match="no C"):
        strict(_batch())


def test_cpp_wrapper_failure_falls_back_to_the_python_wrapper(monkeypatch):
    _, fast = _pair()
    real_compile = torch.compile
    calls = []

    def compile_without_cpp_wrapper(fn, **kwargs):
        calls.append(kwargs)
        if kwargs.get("options", {}).get("cpp_wrapper"):

            def fail(*args, **kw):
                raise RuntimeError("C++ wrapper build failed")

            return fail
        return real_compile(fn, **kwargs)

    monkeypatch.setattr(torch, "compile", compile_without_cpp_wrapper)
    step = SACUpdater(fast, compile=True)
    assert step.cpp_wrapper
    with pytest.warns(UserWarning, match="Python wrapper"):
        out = step(_batch())
    assert step.compiled and not step.cpp_wrapper and torch.isfinite(out["loss_qvalue"])
    assert [c["options"]["cpp_wrapper"] for c in calls] == [True, False]
    assert all(c["options"]["cpp.use_decompose_tanh"] for c in calls)  # the default
    assert not SACUpdater(copy.deepcopy(fast), compile=True, compile_mode="default").cpp_wrapper


def test_each_compiled_updater_has_its_own_dynamo_cache():
    """Dynamo caches graphs per code object (recompile_limit of them); updaters must not share one.

    Sharing would make the (limit + 1)-th compiled updater of a process run eagerly
    without a word; here that is made an error, with a limit of 2.
    """
    with torch._dynamo.config.patch(recompile_limit=2, fail_on_recompile_limit_hit=True):
        for _ in range(3):
            step = SACUpdater(_pair()[1], compile=True)
            out = step(_batch())
            assert step.compiled and torch.isfinite(out["loss_qvalue"])


def test_rejects_what_it_does_not_implement():
    spec, actor, critic = _nets()
    value = TensorDictModule(nn.Linear(OBS, 1), ["observation"], ["state_value"])
    with pytest.raises(ValueError, match="v2"):
        FastSACLoss(actor, critic, value, action_spec=spec)
    with pytest.raises(ValueError, match="reduction"):
        FastSACLoss(actor, critic, action_spec=spec, reduction="none")
    with pytest.raises(ValueError, match="loss_function"):
        FastSACLoss(actor, critic, action_spec=spec, loss_function="huber")
    with pytest.raises(NotImplementedError, match="TD"):
        FastSACLoss(actor, critic, action_spec=spec).make_value_estimator(ValueEstimators.TDLambda)
    normed = TensorDictModule(
        nn.Sequential(nn.Linear(OBS + ACT, 8), nn.LayerNorm(8), nn.ReLU(), nn.Linear(8, 1)),
        ["observation", "action"],
        ["state_action_value"],
    )
    with pytest.raises(ValueError, match="LayerNorm"):
        FastSACLoss(actor, normed, action_spec=spec)
    with pytest.raises(ValueError, match="FastSACLoss"):
        SACUpdater(SACLoss(actor, critic, action_spec=spec), compile=True)


def test_uniform_storage_sampler():
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(50))
    sampler = UniformStorageSampler(rb, batch_size=4000)
    with pytest.raises(RuntimeError, match="empty"):
        sampler.sample()
    rb.extend(TensorDict(x=torch.arange(10.0), batch_size=[10]))
    values = sampler.sample()["x"]
    assert set(values.long().tolist()) == set(range(10))  # uniform over what is stored
    assert abs(values.mean().item() - 4.5) < 0.2
    # nested keys, several dtypes: the same rows as storage.get with the same random index
    nested = TensorDictReplayBuffer(storage=LazyTensorStorage(64))
    nested.extend(
        TensorDict(
            {
                "observation": torch.randn(20, 3),
                ("next", "observation"): torch.randn(20, 3),
                ("next", "done"): torch.rand(20, 1) > 0.5,
                "step": torch.arange(20),
            },
            batch_size=[20],
        )
    )
    torch.manual_seed(0)
    got = UniformStorageSampler(nested, 16).sample()
    torch.manual_seed(0)
    want = nested.storage.get(torch.randint(len(nested), (16,)))
    assert got.batch_size == want.batch_size == torch.Size([16])
    assert set(got.keys(True, True)) == set(want.keys(True, True))
    for key in want.keys(True, True):
        assert got[key].dtype == want[key].dtype and torch.equal(got[key], want[key]), key
    assert got["next"].batch_size == torch.Size([16])
    # what a flat gather would not rebuild is read with storage.get: the same keys and rows
    odd = TensorDictReplayBuffer(storage=LazyTensorStorage(64))
    odd.extend(
        TensorDict(
            {"x": torch.arange(20.0), "tag": NonTensorData("demo", batch_size=[20])},
            batch_size=[20],
        )
    )
    torch.manual_seed(1)
    got = UniformStorageSampler(odd, 8).sample()
    torch.manual_seed(1)
    want = odd.storage.get(torch.randint(len(odd), (8,)))
    assert "tag" in got and set(got.keys()) == set(want.keys())
    assert torch.equal(got["x"], want["x"]) and got.batch_size == torch.Size([8])
    wide = TensorDictReplayBuffer(storage=LazyTensorStorage(64))
    wide.extend(TensorDict({"sub": TensorDict(y=torch.randn(20, 3), batch_size=[20, 3])}, [20]))
    assert UniformStorageSampler(wide, 8).sample()["sub"].batch_size == torch.Size([8, 3])
    with pytest.raises(TypeError, match="TensorStorage"):
        UniformStorageSampler(object(), 4)
    with pytest.raises(ValueError, match="batch_size"):
        UniformStorageSampler(rb, 0)


def test_encode_once_at_collection_equals_reencoding_every_sample(arm_demos):
    """Fast LAPAL step (cached latent, reward inside SAC) sees the rewards of the transform path."""
    obs_dim, act_dim, lat = arm_demos["observation"].shape[-1], arm_demos["action"].shape[-1], 2
    data = TensorDict(
        {
            "observation": torch.randn(512, obs_dim),
            "action": torch.rand(512, lat) * 2 - 1,
            ("next", "observation"): torch.randn(512, obs_dim),
            ("next", "reward"): torch.zeros(512, 1),
            ("next", "done"): torch.zeros(512, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(512, 1, dtype=torch.bool),
            ("next", "env_action"): torch.rand(512, act_dim) * 2 - 1,
        },
        batch_size=[512],
    )
    cvae = ActionCVAE(obs_dim, act_dim, latent_dim=lat, num_cells=(16,)).requires_grad_(False)
    disc = Discriminator(obs_dim, lat, num_cells=(16,))
    spec = Bounded(-1.0, 1.0, shape=(lat,))
    actor = make_sac_actor(obs_dim, spec, num_cells=(16,))
    critic = make_sac_critic(obs_dim, lat, num_cells=(16,))
    rewards: dict[bool, list[torch.Tensor]] = {True: [], False: []}
    for inside in (True, False):
        loss = FastSACLoss(copy.deepcopy(actor), copy.deepcopy(critic), action_spec=spec)
        loss.make_value_estimator(gamma=0.99)
        updater = make_adversarial_updater(
            copy.deepcopy(disc), arm_demos, cvae=cvae, update_every_frames=8, batch_size=64
        )
        reward = updater.reward_model.reward

        def recording_reward(obs, z, reward=reward):
            rewards[True].append(reward(obs, z).reshape(-1))
            return rewards[True][-1]

        sac = SACUpdater(
            loss,
            reward_fn=recording_reward if inside else None,
            reward_keys=("observation", updater.reward_action_key),
        )
        if not inside:  # record what the relabelling transform wrote into each batch
            relabel = updater.relabel

            def recording_relabel(batch, relabel=relabel):
                out = relabel(batch)
                rewards[False].append(out["next", "reward"].reshape(-1))
                return out

            updater.relabel = recording_relabel
        rb = TensorDictReplayBuffer(storage=LazyTensorStorage(1000))
        rb.extend(updater.encode(data.clone()) if inside else data.clone())
        sample = UniformStorageSampler(rb, 64).sample
        if not inside:  # encode every sampled batch instead of once per stored transition
            sample = lambda sample=sample, encode=updater.encode: encode(sample())  # noqa: E731
        step = ImitationStep(sac, sample, updater)
        torch.manual_seed(7)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for frames in range(8, 80, 8):
                step(frames)
        assert updater.num_updates == 9 and sac.num_updates == 9
    assert len(rewards[True]) == len(rewards[False]) == 9
    for fast, slow in zip(rewards[True], rewards[False], strict=True):
        torch.testing.assert_close(fast, slow, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(rewards[True][0], rewards[True][-1])  # the discriminator moved


def test_compiled_step_resumes_from_a_state_dict():
    """A compiled updater built around a trained loss and given the optimiser state continues
    exactly like the original (building it leaves the trained target critics alone)."""
    _, fast = _pair()
    first = SACUpdater(fast, lr=1e-3, compile=True)
    batch = _batch()
    for _ in range(3):
        first(batch.clone())
    other = copy.deepcopy(fast)
    second = SACUpdater(other, lr=1e-3, compile=True)
    second.load_state_dict(copy.deepcopy(first.state_dict()))
    assert second.num_updates == 3
    for step in (first, second):
        torch.manual_seed(11)
        for _ in range(2):
            step(batch.clone())
    for key, value in fast.state_dict().items():
        torch.testing.assert_close(other.state_dict()[key], value, msg=key)
    assert all(float(s["step"]) == 5 for s in second.optimizer.state.values())


@pytest.mark.skipif(
    not torch.ops.mkldnn._is_mkldnn_bf16_supported(), reason="CPU without oneDNN bfloat16"
)
def test_bf16_matmul_precision_changes_products_not_losses_beyond_rounding():
    """``matmul_precision=bf16`` rounds matmul inputs: losses move by bf16 rounding only, then restore."""
    from torchrl_lapal.utils import set_matmul_precision

    torch.manual_seed(0)
    _, fast = _pair()
    batch = _batch()
    a, b = torch.randn(64, 300), torch.randn(300, 64)
    with set_matmul_precision("ieee"):
        exact = a @ b
        torch.manual_seed(1)
        ref = fast(batch)
    with set_matmul_precision("bf16"):
        rounded = a @ b
        torch.manual_seed(1)
        low = fast(batch)
        assert torch.backends.mkldnn.matmul.fp32_precision == "bf16"
    assert torch.backends.mkldnn.matmul.fp32_precision != "bf16"  # restored on exit
    # bf16 inputs (8-bit mantissa): products differ, by about 2^-8 of their size.
    err = (rounded - exact).abs().max() / exact.abs().max()
    if err < 1e-6:  # oneDNN reports bf16 support, yet some CPUs keep these products in fp32
        pytest.skip(
            f"this CPU's matmuls stayed in fp32 under bf16 precision (relative error {err:.1e})"
        )
    assert 1e-5 < err < 2e-2
    assert not torch.equal(ref["loss_qvalue"], low["loss_qvalue"])  # the loss used bf16 products
    for key in ("loss_actor", "loss_qvalue", "loss_alpha"):
        torch.testing.assert_close(low[key], ref[key], rtol=3e-2, atol=3e-2)
