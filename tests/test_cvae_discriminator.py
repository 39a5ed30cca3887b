"""Behaviour of the learned pieces: the CVAE reconstructs expert actions, the discriminator separates."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import nn

from torchrl_lapal import ActionCVAE, CVAELoss, Discriminator, DiscriminatorLoss
from torchrl_lapal.trainers import train_cvae


def test_cvae_reconstructs_arm_reach_expert_actions(arm_demos):
    cvae = ActionCVAE(26, 10, latent_dim=2, num_cells=(128, 128))
    action_var = float(arm_demos["action"].var(0).mean())
    metrics = train_cvae(cvae, arm_demos, iterations=1500, beta=1e-3, progress=False)
    # The expert's actions live on a 2-D subspace: a 2-D latent reconstructs them.
    assert metrics["reconstruction_mse"] < 0.01
    assert metrics["reconstruction_mse"] < 0.05 * action_var
    z = cvae.encode(arm_demos["observation"], arm_demos["action"])
    assert z.abs().max() < cvae.latent_bound  # inside the latent policy's support


@pytest.mark.slow  # two 1500-iteration CVAE trainings (about 11 s)
def test_cvae_latent_dimension_one_is_not_enough(arm_demos):
    """A 1-D latent cannot hold a 2-D expert subspace: the bound above is not trivially met."""
    cvae = ActionCVAE(26, 10, latent_dim=1, num_cells=(128, 128))
    two = ActionCVAE(26, 10, latent_dim=2, num_cells=(128, 128))
    one = train_cvae(cvae, arm_demos, iterations=1500, progress=False)["reconstruction_mse"]
    two = train_cvae(two, arm_demos, iterations=1500, progress=False)["reconstruction_mse"]
    assert one > 2 * two


def test_cvae_observation_noise_moves_the_action_into_the_latent():
    """Actions that are a function of the state: the decoder reads the state, unless training
    noises the states so much that only the latent still tells the action."""
    torch.manual_seed(0)
    obs = torch.randn(2048, 3)
    demos = TensorDict(observation=obs, action=torch.tanh(obs[:, :2]), batch_size=[2048])

    def spread_over_latents(noise: float) -> float:
        torch.manual_seed(0)
        cvae = ActionCVAE(3, 2, latent_dim=2, num_cells=(64, 64))
        train_cvae(
            cvae, demos, iterations=600, lr=3e-3, beta=1e-4, observation_noise=noise, progress=False
        )
        with torch.no_grad():
            decoded = torch.stack([cvae.decode(obs, torch.rand(2048, 2) * 2 - 1) for _ in range(8)])
        return float(decoded.var(0).mean())

    assert spread_over_latents(5.0) > 5 * spread_over_latents(0.0)
    with pytest.raises(ValueError, match="observation_noise"):
        train_cvae(ActionCVAE(3, 2), demos, iterations=1, observation_noise=-1.0, progress=False)


def test_cvae_loss_keys_and_beta():
    cvae = ActionCVAE(4, 3, latent_dim=2, num_cells=(16,))
    data = TensorDict(obs=torch.randn(32, 4), act=torch.rand(32, 3) * 2 - 1, batch_size=[32])
    loss = CVAELoss(cvae, beta=0.5)
    loss.set_keys(observation="obs", action="act")
    out = loss(data)
    torch.testing.assert_close(out["loss_kl"], 0.5 * out["kl"])
    assert out["loss_reconstruction"].requires_grad


def test_decoder_respects_action_bounds():
    cvae = ActionCVAE(
        4,
        2,
        latent_dim=2,
        num_cells=(16,),
        action_low=torch.tensor([-2.0, 0.0]),
        action_high=torch.tensor([2.0, 0.5]),
    )
    for p in cvae.decoder.parameters():
        p.data.mul_(50)  # saturate the output
    a = cvae.decode(torch.randn(1000, 4), torch.randn(1000, 2))
    assert (a[:, 0] >= -2).all() and (a[:, 0] <= 2).all()
    assert (a[:, 1] >= 0).all() and (a[:, 1] <= 0.5).all()


def test_discriminator_separates_expert_from_random_actions(arm_demos):
    disc = Discriminator(26, 10)
    loss = DiscriminatorLoss(disc)
    optim = torch.optim.Adam(disc.parameters(), lr=1e-3)
    n = arm_demos.shape[0]
    obs = arm_demos["observation"]
    train, test = slice(0, n // 2), slice(n // 2, n)

    def batch(sl, size=256):
        idx = torch.randint(sl.start, sl.stop, (size,))
        return TensorDict(
            expert_observation=obs[idx],
            expert_action=arm_demos["action"][idx],
            agent_observation=obs[idx],
            agent_action=torch.rand(size, 10) * 2 - 1,
            batch_size=[size],
        )

    for _ in range(300):
        out = loss(batch(train))
        optim.zero_grad()
        out["loss_discriminator"].backward()
        optim.step()
    with torch.no_grad():
        out = loss(batch(test, 1024))
    assert out["accuracy_expert"] > 0.9 and out["accuracy_agent"] > 0.9


def test_gradient_penalty_is_reported_and_differentiable():
    disc = Discriminator(4, 2, num_cells=(16,))
    loss = DiscriminatorLoss(disc, gradient_penalty=10.0)
    data = TensorDict(
        expert_observation=torch.randn(8, 4),
        expert_action=torch.randn(8, 2),
        agent_observation=torch.randn(8, 4),
        agent_action=torch.randn(8, 2),
        batch_size=[8],
    )
    out = loss(data)
    assert out["loss_gradient_penalty"] > 0
    out["loss_gradient_penalty"].backward()
    # Input gradients depend on every weight (not on the output bias).
    weights = [m.weight for m in disc.net if isinstance(m, torch.nn.Linear)]
    assert all(w.grad is not None and w.grad.abs().sum() > 0 for w in weights)


def _env_pairs(n=64, obs_dim=5, act_dim=3):
    torch.manual_seed(0)
    return TensorDict(
        expert_observation=torch.randn(n, obs_dim),
        expert_action=torch.rand(n, act_dim) * 2 - 1,
        agent_observation=torch.randn(n, obs_dim),
        agent_action=torch.rand(n, act_dim) * 2 - 1,
        batch_size=[n],
    )


def _task_aware_penalty(weight: float, through_encoder: bool):
    """``(cvae, discriminator, loss)``: a task-aware discriminator loss with a gradient penalty."""
    torch.manual_seed(1)
    cvae = ActionCVAE(5, 3, latent_dim=2, num_cells=(16,))
    disc = Discriminator(5, 2, num_cells=(16,))
    loss = DiscriminatorLoss(
        disc,
        action_encoder=cvae,
        train_encoder=True,
        gradient_penalty=weight,
        gradient_penalty_through_encoder=through_encoder,
    )
    return cvae, disc, loss


def _penalty_grads(through_encoder: bool):
    cvae, disc, loss = _task_aware_penalty(10.0, through_encoder)
    torch.manual_seed(2)  # the same interpolation weights for both spaces
    penalty = loss(_env_pairs())["loss_gradient_penalty"]
    penalty.backward()
    enc = [p.grad for p in cvae.encoder.parameters()]
    return float(penalty.detach()), enc, [p.grad for p in disc.parameters()]


def test_gradient_penalty_through_the_encoder_reaches_it():
    """The default penalty holds the latents fixed; through the encoder it trains the encoder."""
    fixed, enc_fixed, disc_fixed = _penalty_grads(False)
    assert any(g is not None and g.abs().sum() > 0 for g in disc_fixed)
    through, enc_through, disc_through = _penalty_grads(True)
    assert all(g is None or g.abs().sum() == 0 for g in enc_fixed)
    assert all(g is not None and g.abs().sum() > 0 for g in enc_through)
    assert any(g is not None and g.abs().sum() > 0 for g in disc_through)
    assert fixed > 0 and through > 0 and abs(fixed - through) > 1e-6  # different inputs


def test_gradient_penalty_through_the_encoder_is_the_composed_classifiers():
    """Its value is (|grad_u D(s, g(s, a))| - 1)^2 on env pairs u mixed as the loss mixes them."""
    cvae, disc, loss = _task_aware_penalty(2.0, True)
    data = _env_pairs(n=16)
    torch.manual_seed(3)
    got = loss(data)["loss_gradient_penalty"]
    torch.manual_seed(3)
    eps = torch.rand(16, 1)
    expert = torch.cat([data["expert_observation"], data["expert_action"]], -1)
    agent = torch.cat([data["agent_observation"], data["agent_action"]], -1)
    u = (eps * expert + (1 - eps) * agent).requires_grad_(True)
    x = disc(u[:, :5], cvae.encode(u[:, :5], u[:, 5:]))
    (grad,) = torch.autograd.grad(x.sum(), u)
    want = 2.0 * (grad.norm(dim=-1) - 1).pow(2).mean()
    torch.testing.assert_close(got, want)


def test_gradient_penalty_through_the_encoder_needs_a_trained_encoder():
    cvae = ActionCVAE(5, 3, latent_dim=2, num_cells=(16,))
    with pytest.raises(ValueError, match="train_encoder=True"):
        DiscriminatorLoss(
            Discriminator(5, 2),
            action_encoder=cvae,
            gradient_penalty=1.0,
            gradient_penalty_through_encoder=True,
        )


def test_spectral_norm_bounds_layer_norms():
    disc = Discriminator(4, 2, num_cells=(32, 32), spectral_norm=True)
    disc(torch.randn(64, 4), torch.randn(64, 2))  # power iteration runs in train mode
    for layer in disc.net:
        if isinstance(layer, torch.nn.Linear):
            assert torch.linalg.matrix_norm(layer.weight, ord=2) < 1.1


def test_networks_compiled_match_eager_with_unfused_bias():
    """Under torch.compile the Linear layers run as matmul + bias add (modules.functional.linear)."""
    from torch._inductor.utils import run_and_get_code

    torch.manual_seed(0)
    obs, act = torch.randn(32, 6), torch.rand(32, 3) * 2 - 1
    disc = Discriminator(6, 3, num_cells=(16, 16))
    cvae = ActionCVAE(6, 3, latent_dim=2, num_cells=(16, 16))

    def both(o, a):
        return disc(o, a), cvae.encode(o, a), cvae.decode(o, cvae.encode(o, a))

    eager = both(obs, act)
    compiled, code = run_and_get_code(torch.compile(both), obs, act)
    for e, c in zip(eager, compiled, strict=True):
        torch.testing.assert_close(c, e, rtol=1e-5, atol=1e-5)
    # the bias adds were not folded back into addmm (the copy this path exists to avoid)
    assert "addmm" not in "\n".join(code)
    # gradients through the compiled discriminator match the eager ones
    grads = []
    for fn in (disc, torch.compile(disc)):
        disc.zero_grad()
        fn(obs, act).sum().backward()
        grads.append([p.grad.clone() for p in disc.parameters()])
    for e, c in zip(*grads, strict=True):
        torch.testing.assert_close(c, e, rtol=1e-4, atol=1e-5)


def test_sequential_is_net_call_for_what_it_does_not_unroll():
    """Compiled ``sequential`` equals ``net(x)`` where the net or a layer does more than its layers."""
    from torch import nn
    from torchrl.modules import MLP

    from torchrl_lapal.modules.functional import sequential

    class Doubled(nn.Linear):
        def forward(self, x):
            return 2 * super().forward(x)

    torch.manual_seed(0)
    x = torch.randn(5, 4)
    hooked = nn.Sequential(nn.Linear(4, 6), nn.Tanh(), nn.Linear(6, 3))
    hooked[2].register_forward_hook(lambda module, args, out: out + 1.0)
    nets = [
        MLP(in_features=4, out_features=(2, 3), num_cells=[8]),  # reshapes its output
        hooked,
        nn.Sequential(Doubled(4, 6), nn.ReLU(), nn.Linear(6, 3)),
        nn.Sequential(nn.Linear(4, 6), nn.ReLU(), nn.Linear(6, 3)),  # unrolled
    ]
    for net in nets:
        torch._dynamo.reset()
        out = torch.compile(sequential)(net, x)
        torch.testing.assert_close(out, net(x), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("compiled", [False, True])
def test_sequential_detach_params_passes_gradient_to_the_input_only(compiled):
    """``sequential(net, x, detach_params=True)``: net(x)'s value, a gradient for x, none for net."""
    from torchrl_lapal.modules.functional import sequential

    torch.manual_seed(0)
    net = nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Linear(8, 2))
    x = torch.randn(4, 3, requires_grad=True)
    fn = torch.compile(sequential) if compiled else sequential
    out = fn(net, x, detach_params=True)
    torch.testing.assert_close(out, net(x), rtol=1e-5, atol=1e-6)
    out.sum().backward()
    assert x.grad is not None and bool(x.grad.abs().sum() > 0)
    assert all(p.grad is None for p in net.parameters())
