"""
Composing ``LatentActionTransform`` in a custom TorchRL pipeline
================================================================

This tutorial builds task-agnostic LAPAL from TorchRL pieces by hand, without
``examples/lapal_sac.py``: a :class:`~torchrl.envs.TransformedEnv` with other
transforms around :class:`~torchrl_lapal.LatentActionTransform`, a
:class:`~torchrl.collectors.Collector`, a replay buffer whose transform relabels
every sample with :class:`~torchrl_lapal.DiscriminatorReward`, and the losses
(:class:`~torchrl_lapal.DiscriminatorLoss`, :class:`~torchrl_lapal.FastSACLoss`)
with plain Adam optimisers.

The task is ``ArmReach``: a planar arm with 6 joints reaches a random target; an
analytic inverse-kinematics expert provides the demonstrations. It runs in a
few minutes on a laptop CPU.
"""

# %%
# Expert demonstrations
# ---------------------
# :class:`~torchrl_lapal.ArmReachEnv` is batched in torch; the expert is a
# ``TensorDictModule`` reading ``"observation"`` and writing ``"action"``.

import torch
from tensordict.nn import TensorDictModule

from torchrl_lapal import ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import collect_demonstrations

torch.manual_seed(0)
torch.set_num_threads(2)
NUM_JOINTS = 6
demo_env = ArmReachEnv(NUM_JOINTS, batch_size=[32], seed=1)
expert = TensorDictModule(
    ArmReachExpert(demo_env.link_lengths, noise_std=0.03),
    in_keys=["observation"],
    out_keys=["action"],
)
demos = collect_demonstrations(demo_env, expert, num_episodes=32, max_steps=50)
demos

# %%
# The latent action space
# -----------------------
# An :class:`~torchrl_lapal.ActionCVAE` learns a 2-dimensional latent space for the
# 6 joint velocities, conditioned on the state, from the expert pairs alone
# (:func:`~torchrl_lapal.trainers.train_cvae` runs :class:`~torchrl_lapal.CVAELoss`
# with Adam). Then it is frozen: this is task-agnostic LAPAL.

from torchrl_lapal import ActionCVAE
from torchrl_lapal.trainers import train_cvae

obs_dim = demos["observation"].shape[-1]
cvae = ActionCVAE(obs_dim, NUM_JOINTS, latent_dim=2, num_cells=(64, 64))
print(train_cvae(cvae, demos, iterations=1500, progress=False))
cvae = cvae.eval().requires_grad_(False)

# %%
# The env: ``LatentActionTransform`` among other transforms
# ---------------------------------------------------------
# The transform's inverse path decodes the policy's latent ``"action"`` into the
# joint velocities the arm executes, and keeps them under ``("next", "env_action")``.
# It composes with any TorchRL transform; here a step counter and an episode-return
# tracker sit around it. The env's action spec is now the latent box.

from torchrl.envs import Compose, RewardSum, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_lapal import LatentActionTransform

env = TransformedEnv(
    ArmReachEnv(NUM_JOINTS, batch_size=[8], seed=2),
    Compose(StepCounter(), LatentActionTransform(cvae), RewardSum()),
)
check_env_specs(env)
print(env.action_spec)
rollout = env.rollout(3)
rollout

# %%
# ``rollout["action"]`` holds latent actions, ``rollout["next", "env_action"]`` the
# decoded ones:

print(rollout["action"].shape, rollout["next", "env_action"].shape)

# %%
# Policy, critic and discriminator
# --------------------------------
# The SAC actor acts in the latent box; the critic and the discriminator read
# ``(observation, latent action)``.

from torchrl_lapal import Discriminator, DiscriminatorLoss, FastSACLoss
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic

latent_spec = env.action_spec[0]
actor = make_sac_actor(obs_dim, latent_spec, num_cells=(64, 64))
critic = make_sac_critic(obs_dim, 2, num_cells=(64, 64))
disc = Discriminator(obs_dim, 2, num_cells=(64, 64))
sac_loss = FastSACLoss(actor, critic, action_spec=latent_spec, alpha_init=0.05)
sac_loss.make_value_estimator(gamma=0.99)
disc_loss = DiscriminatorLoss(disc)

# %%
# Replay buffers that relabel at sample time
# ------------------------------------------
# The agent buffer stores raw transitions (env actions and env rewards). Its
# transform encodes the env action with the frozen encoder (the forward path of a
# ``LatentActionTransform`` built with ``decode=False``) and writes the *current*
# discriminator's reward into ``("next", "reward")``, keeping the env's reward under
# ``("next", "env_reward")``. The expert buffer holds encoded expert pairs.

from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_lapal import DiscriminatorReward

agent_buffer = TensorDictReplayBuffer(
    storage=LazyTensorStorage(20_000),
    batch_size=256,
    transform=Compose(
        LatentActionTransform(cvae, decode=False),
        DiscriminatorReward(disc, action_key="latent_action"),
    ),
)
expert_buffer = TensorDictReplayBuffer(
    storage=LazyTensorStorage(demos.shape[0]),
    batch_size=256,
    transform=LatentActionTransform(cvae, decode=False, encode_action_key="action"),
)
expert_buffer.extend(demos.select("observation", "action"))

# %%
# Collector and training loop
# ---------------------------
# One SAC update per collected frame, one discriminator update every 4 frames, both
# with Adam; the target critics follow with TorchRL's :class:`~torchrl.objectives.SoftUpdate`.

from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.objectives import SoftUpdate

from torchrl_lapal.trainers import evaluate_policy

sac_optim = torch.optim.Adam(sac_loss.parameters(), lr=3e-4)
disc_optim = torch.optim.Adam(disc.parameters(), lr=3e-4)
target_update = SoftUpdate(sac_loss, tau=0.005)
eval_env = TransformedEnv(
    ArmReachEnv(NUM_JOINTS, batch_size=[16], seed=3), LatentActionTransform(cvae)
)
collector = Collector(env, actor, frames_per_batch=64, total_frames=6_000, init_random_frames=1_000)
curve = []
for i, data in enumerate(collector):
    agent_buffer.extend(data.reshape(-1))
    frames = (i + 1) * 64
    if frames < 1_000:
        continue
    for k in range(64):
        batch = agent_buffer.sample()  # relabelled by the current discriminator
        if k % 4 == 0:
            expert_batch = expert_buffer.sample()
            out = disc_loss(
                TensorDict(
                    expert_observation=expert_batch["observation"],
                    expert_action=expert_batch["latent_action"],
                    agent_observation=batch["observation"],
                    agent_action=batch["latent_action"],
                    batch_size=[256],
                )
            )
            disc_optim.zero_grad()
            out["loss_discriminator"].backward()
            disc_optim.step()
        losses = sac_loss(batch)
        sac_optim.zero_grad()
        (losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]).backward()
        sac_optim.step()
        target_update.step()
    collector.update_policy_weights_()
    if frames % 1_024 == 0:
        curve.append((frames, evaluate_policy(eval_env, actor, num_episodes=16, max_steps=50)[0]))
collector.shutdown()
print(curve)

# %%
# A sampled batch shows both rewards: the learned one the losses saw, and the env's.

batch = agent_buffer.sample()
print(batch["next", "reward"][:4].squeeze(-1), batch["next", "env_reward"][:4].squeeze(-1))
batch

# %%
# Learning curve
# --------------
# The expert's and a random policy's returns on the same evaluation envs frame the
# imitator's return (normalized return = (R - random) / (expert - random)).

import matplotlib.pyplot as plt

from torchrl_lapal.trainers import random_policy

expert_return = evaluate_policy(
    ArmReachEnv(NUM_JOINTS, batch_size=[16], seed=3), expert, num_episodes=16, max_steps=50
)[0]
random_return = evaluate_policy(eval_env, random_policy(eval_env), num_episodes=16, max_steps=50)[0]
xs, ys = zip(*curve, strict=True)
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(xs, ys, marker="o", label="task-agnostic LAPAL")
ax.axhline(expert_return, color="k", ls="--", label="noisy expert")
ax.axhline(random_return, color="gray", ls=":", label="random")
ax.set_xlabel("env frames")
ax.set_ylabel("return (16 episodes)")
ax.legend()
fig.tight_layout()
