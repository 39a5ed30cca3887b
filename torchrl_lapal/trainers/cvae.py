"""CVAE pre-training on expert ``(observation, action)`` pairs (Algorithm 1, line 3)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from tqdm.auto import tqdm

from torchrl_lapal.modules.cvae import ActionCVAE
from torchrl_lapal.objectives.cvae import CVAELoss, gaussian_kl

__all__ = ["cvae_fit", "train_cvae"]


def train_cvae(
    cvae: ActionCVAE,
    demos: TensorDictBase,
    *,
    iterations: int,
    batch_size: int = 256,
    lr: float = 3e-4,
    beta: float = 1e-3,
    observation_key="observation",
    action_key="action",
    observation_noise: float = 0.0,
    progress: bool = True,
) -> dict[str, float]:
    """Pre-trains the CVAE on expert ``(observation, action)`` pairs (Algorithm 1, line 3).

    ``observation_noise`` adds Gaussian noise of that many standard deviations of each
    observation dimension (measured on ``demos``) to the states of every training batch,
    so the decoder also sees states near the demonstrated ones (0: the states as they are).

    Returns the final reconstruction MSE (per action dimension) and KL, measured
    on the whole demonstration set with the deterministic encoder.
    """
    if observation_noise < 0:
        raise ValueError(f"observation_noise must be >= 0, got {observation_noise}")
    demos = demos.select(observation_key, action_key).to(cvae.action_loc.device)
    obs_std = demos[observation_key].float().std(0) * observation_noise
    loss_fn = CVAELoss(cvae, beta=beta)
    loss_fn.set_keys(observation=observation_key, action=action_key)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(demos.shape[0], device=cvae.action_loc.device),
        batch_size=batch_size,
    )
    buffer.extend(demos.select(observation_key, action_key))
    optim = torch.optim.Adam(cvae.parameters(), lr=lr)
    cvae.train()
    bar = tqdm(range(iterations), desc="CVAE", disable=not progress, mininterval=1.0)
    for it in bar:
        batch = buffer.sample()
        if observation_noise:
            obs = batch[observation_key]
            batch[observation_key] = obs + obs_std.to(obs.dtype) * torch.randn_like(obs)
        out = loss_fn(batch)
        loss = out["loss_reconstruction"] + out["loss_kl"]
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        if it % 200 == 0:
            bar.set_postfix(
                mse=f"{float(out['reconstruction_mse']):.4f}", kl=f"{float(out['kl']):.2f}"
            )
    cvae.eval()
    return cvae_fit(cvae, demos, observation_key=observation_key, action_key=action_key)


def cvae_fit(
    cvae: ActionCVAE,
    demos: TensorDictBase,
    *,
    observation_key="observation",
    action_key="action",
) -> dict[str, float]:
    """Reconstruction MSE (per action dimension) and KL of ``cvae`` on ``demos``, deterministic encoder."""
    with torch.no_grad():
        obs = demos[observation_key].to(cvae.action_loc.device)
        act = demos[action_key].to(cvae.action_loc)
        recon = cvae.decode(obs, cvae.encode(obs, act))
        mse = float((recon - act).pow(2).mean())
        mean, std = cvae.posterior(obs, act)
        kl = float(gaussian_kl(mean, std).mean())
    return {"reconstruction_mse": mse, "kl": kl}
