"""
LAPAL inside TorchRL's ``SACTrainer``
=====================================

TorchRL ships a ready-made off-policy trainer,
:class:`torchrl.trainers.algorithms.SACTrainer`: collector, replay buffer, SAC loss,
optimiser, target-network updates and logging, extended through hooks. LAPAL plugs
into it with two of this package's pieces:

* :class:`~torchrl_lapal.LatentActionTransform` on the env (the policy acts in the
  latent space, the decoder drives the robot) and, with ``decode=False``, as the
  replay buffer's transform (each sampled transition gets the frozen encoder's
  latent of the action the robot executed);
* :class:`~torchrl_lapal.trainers.DiscriminatorHook`, registered on the trainer's
  ``process_optim_batch`` stage: it updates the discriminator on its frame schedule
  and relabels every sampled batch with the current discriminator's reward
  (:class:`~torchrl_lapal.DiscriminatorReward`) before the SAC loss sees it.

Logging goes through TorchRL's own :class:`~torchrl.record.loggers.CSVLogger`. The task
is ``ArmReach`` with 6 joints (an analytic expert gives the demonstrations). At the
end the same budget runs through this package's compiled loop, to compare.
"""

# %%
# Demonstrations and the frozen latent space
# ------------------------------------------

import time

import torch
from tensordict.nn import TensorDictModule

from torchrl_lapal import ActionCVAE, ArmReachEnv, ArmReachExpert
from torchrl_lapal.data import collect_demonstrations
from torchrl_lapal.trainers import train_cvae

torch.manual_seed(0)
torch.set_num_threads(2)
NUM_JOINTS, LATENT, FRAMES = 6, 2, 6_016
demo_env = ArmReachEnv(NUM_JOINTS, batch_size=[32], seed=1)
expert = TensorDictModule(
    ArmReachExpert(demo_env.link_lengths, noise_std=0.03),
    in_keys=["observation"],
    out_keys=["action"],
)
demos = collect_demonstrations(demo_env, expert, num_episodes=32, max_steps=50)
obs_dim = demos["observation"].shape[-1]
cvae = ActionCVAE(obs_dim, NUM_JOINTS, latent_dim=LATENT, num_cells=(64, 64))
print(train_cvae(cvae, demos, iterations=1500, progress=False))
cvae = cvae.eval().requires_grad_(False)

# %%
# The pieces: env, SAC loss, discriminator and its hook
# -----------------------------------------------------
# The CVAE is frozen (task-agnostic LAPAL), so the demonstrations' latents are computed
# once, and the discriminator classifies ``(observation, latent_action)`` pairs on both
# sides: the agent's latents come from the agent buffer's transform at sample time.

from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, RewardSum, TransformedEnv
from torchrl.objectives import SoftUpdate

from torchrl_lapal import (
    Discriminator,
    DiscriminatorLoss,
    DiscriminatorReward,
    FastSACLoss,
    LatentActionTransform,
)
from torchrl_lapal.modules.sac import make_sac_actor, make_sac_critic
from torchrl_lapal.trainers import AdversarialRewardUpdater, DiscriminatorHook

# RewardSum tracks each episode's return under "reward_sum", which SACTrainer logs.
env = TransformedEnv(
    ArmReachEnv(NUM_JOINTS, batch_size=[8], seed=2),
    Compose(LatentActionTransform(cvae), RewardSum(in_keys=["reward"], out_keys=["reward_sum"])),
)
latent_spec = env.action_spec[0]
actor = make_sac_actor(obs_dim, latent_spec, num_cells=(64, 64))
critic = make_sac_critic(obs_dim, LATENT, num_cells=(64, 64))
sac_loss = FastSACLoss(actor, critic, action_spec=latent_spec, alpha_init=0.05)
sac_loss.make_value_estimator(gamma=0.99)

expert_buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(demos.shape[0]), batch_size=256)
expert_buffer.extend(
    demos.select("observation").set(
        "latent_action", cvae.encode(demos["observation"], demos["action"])
    )
)
disc = Discriminator(obs_dim, LATENT, num_cells=(64, 64))
updater = AdversarialRewardUpdater(
    DiscriminatorLoss(disc),
    torch.optim.Adam(disc.parameters(), 3e-4),
    expert_buffer,
    DiscriminatorReward(disc, action_key="latent_action"),
    update_every_frames=4,
    agent_action_key="latent_action",
    expert_action_key="latent_action",
    max_updates_per_call=4,
)
agent_buffer = TensorDictReplayBuffer(
    storage=LazyTensorStorage(FRAMES),
    batch_size=256,
    transform=LatentActionTransform(cvae, decode=False),  # latent of ("next", "env_action")
)

# %%
# ``SACTrainer``
# --------------
# 64 frames per batch (8 envs x 8 steps), 16 SAC steps per batch (one per 4 frames),
# 1,024 random latent actions first. The hook is registered like any TorchRL hook.

import tempfile
import warnings

from torchrl.record.loggers import CSVLogger
from torchrl.trainers.algorithms import SACTrainer

log_dir = tempfile.mkdtemp()
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # SACTrainer's notes on defaults it picks
    trainer = SACTrainer(
        collector=Collector(
            env, actor, frames_per_batch=64, total_frames=FRAMES, init_random_frames=1_024
        ),
        total_frames=FRAMES,
        frame_skip=1,
        optim_steps_per_batch=16,
        loss_module=sac_loss,
        optimizer=torch.optim.Adam(sac_loss.parameters(), 3e-4),
        replay_buffer=agent_buffer,
        target_net_updater=SoftUpdate(sac_loss, tau=0.005),
        logger=CSVLogger(exp_name="sac_trainer", log_dir=log_dir),
        log_interval=1_024,
        progress_bar=False,
        save_trainer_file=None,
    )
DiscriminatorHook(updater).register(trainer)
t0 = time.perf_counter()
trainer.train()
trainer_s = time.perf_counter() - t0
print(
    f"SACTrainer: {FRAMES} frames, {updater.num_updates} discriminator updates, {trainer_s:.1f} s"
)

# %%
# Evaluation
# ----------
# 32 deterministic episodes; normalized return is 0 for uniform random latent actions
# and 1 for the expert, on the same initial states.

from torchrl_lapal.trainers import evaluate_policy, random_policy


def eval_env(decoded: bool):
    base = ArmReachEnv(NUM_JOINTS, batch_size=[32], seed=3)  # the same 32 initial states
    return TransformedEnv(base, LatentActionTransform(cvae)) if decoded else base


def score(policy, decoded: bool = True) -> float:
    return evaluate_policy(eval_env(decoded), policy, num_episodes=32, max_steps=50)[0]


expert_return = score(expert, decoded=False)
random_return = score(random_policy(eval_env(True)))


def normalized(ret: float) -> float:
    return (ret - random_return) / (expert_return - random_return)


trainer_norm = normalized(score(actor))
print(f"expert {expert_return:.2f}, random {random_return:.2f}")
print(f"SACTrainer LAPAL: normalized return {trainer_norm:.3f}")

# %%
# The same budget through the compiled loop
# -----------------------------------------
# :func:`~torchrl_lapal.trainers.build_imitation` builds the same task-agnostic run
# (same sizes, latent space, schedule and update ratio) with the compiled SAC step,
# which computes the discriminator's reward inside the step, and
# :class:`~torchrl_lapal.trainers.OffPolicyLoop` runs it, as ``examples/lapal_sac.py``
# does. Its time includes compiling.

from torchrl_lapal.trainers import OffPolicyLoop, build_imitation, get_algorithm, make_collector

torch.manual_seed(0)
base = ArmReachEnv(NUM_JOINTS, batch_size=[8], seed=2)
run = build_imitation(
    get_algorithm("lapal", "task_agnostic"),
    demos,
    base.action_spec,  # the robot's actions: the run builds its own latent space around them
    latent_dim=LATENT,
    cvae_cells=(64, 64),
    cvae_state=cvae.state_dict(),
    actor_cells=(64, 64),
    critic_cells=(64, 64),
    discriminator_cells=(64, 64),
    buffer_size=FRAMES,
    utd=0.25,
    disc_every_frames=4,
    compile="auto",
    progress=False,
)
collector = make_collector(
    run.wrap_env(base),
    run.actor,
    frames=0,
    total_frames=FRAMES,
    frames_per_batch=64,
    init_random_frames=1_024,
    resumed=False,
)
t0 = time.perf_counter()
OffPolicyLoop(
    collector,
    run.store,
    run.step,
    lambda loop: None,
    frames=0,
    total_frames=FRAMES,
    init_random_frames=1_024,
    utd=0.25,
    eval_every_frames=FRAMES,
    progress=False,
).run()
loop_s = time.perf_counter() - t0
loop_norm = normalized(score(run.actor))
print(f"compiled loop LAPAL: normalized return {loop_norm:.3f}, {loop_s:.1f} s")
print(f"wall-clock ratio SACTrainer / compiled loop: {trainer_s / loop_s:.2f}")

# %%
# Which to use
# ------------
# ``SACTrainer`` with :class:`~torchrl_lapal.trainers.DiscriminatorHook` is the path to
# take when the run should live inside TorchRL's trainer: its hooks, checkpointing,
# logging and recorder, a custom loss or optimiser, or other trainer extensions. The
# compiled loop (``examples/lapal_sac.py``) fuses the reward relabelling, both losses and
# Adam into one ``torch.compile``-d step and is the faster one at longer budgets (the
# ratio printed above is from this build's machine, and it includes the compiled
# loop's compilation time, which a short budget like this one does not pay back;
# ``benchmarks/throughput/`` times the steps alone). Both train the same algorithm.
assert trainer_norm > 0.3, f"SACTrainer LAPAL did not learn (normalized {trainer_norm:.3f})"
