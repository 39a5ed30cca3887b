"""
Transfer a latent policy to a new robot by training only a new decoder
======================================================================

The paper transfers a latent policy trained on a Panda arm to a Sawyer arm
(robosuite Door): a new action encoder-decoder is trained on 64 Sawyer
demonstrations, with no environment interaction, and the Sawyer policy is the
source latent policy followed by the new decoder, :math:`h_t \\circ \\bar\\pi_s`.

This tutorial does the same on ``ArmReach``: the source arm has 6 equal links;
the target arm has the same joint count, very different link lengths and joints
2.5 times faster, so the source arm's joint-velocity commands overshoot on it. Two
ways to get a target decoder from 64 target demonstrations are compared: the
paper's (a new encoder-decoder trained from scratch) and training *only* a new
decoder behind the source encoder, which keeps the source latent coordinates. The pieces are the
library's higher-level helpers (:func:`~torchrl_lapal.trainers.make_adversarial_updater`,
:class:`~torchrl_lapal.trainers.SACUpdater`, :class:`~torchrl_lapal.trainers.ImitationStep`)
instead of the hand-written loop of the first tutorial. It takes a few minutes
on a laptop CPU; with these small budgets the numbers vary with the seed.
"""

# %%
# Two arms, two experts, two demonstration sets
# ---------------------------------------------

import torch

from torchrl_lapal import ActionCVAE
from torchrl_lapal.data import collect_demonstrations
from torchrl_lapal.envs import make_base_env
from torchrl_lapal.trainers import evaluate_policy, make_expert_policy, random_policy, train_cvae

torch.manual_seed(0)
torch.set_num_threads(2)
N = 6
ARMS = {
    "source": {"link_lengths": [1 / N] * N},
    "target": {"link_lengths": [0.35, 0.25, 0.18, 0.12, 0.06, 0.04], "max_joint_speed": 2.5},
}


def arm_env(arm: str, batch: int, seed: int):
    return make_base_env(f"ArmReach-{N}", num_envs=batch, seed=seed, env_kwargs=ARMS[arm])


def arm_expert(arm: str):
    return make_expert_policy(f"ArmReach-{N}", arm_env(arm, 1, 0), noise_std=0.03)


demos = {
    arm: collect_demonstrations(arm_env(arm, 64, 1), arm_expert(arm), 64, max_steps=50)
    for arm in ARMS
}
obs_dim = demos["source"]["observation"].shape[-1]


def new_cvae(arm: str) -> ActionCVAE:
    """An encoder-decoder trained on one arm's demonstrations only."""
    cvae = ActionCVAE(obs_dim, N, latent_dim=2, num_cells=(64, 64))
    metrics = train_cvae(cvae, demos[arm], iterations=1_500, progress=False)
    print(f"{arm} CVAE: reconstruction MSE {metrics['reconstruction_mse']:.4f}")
    return cvae.eval().requires_grad_(False)


cvaes = {arm: new_cvae(arm) for arm in ARMS}

# %%
# The second target decoder: a copy of the source CVAE whose encoder stays frozen
# and whose decoder is re-initialised and trained on the target demonstrations.
# :func:`~torchrl_lapal.trainers.train_cvae` optimises only parameters that require
# a gradient.

import copy

decoder_only = copy.deepcopy(cvaes["source"]).requires_grad_(False)
for layer in decoder_only.decoder.modules():
    if isinstance(layer, torch.nn.Linear):
        layer.reset_parameters()
decoder_only.decoder.requires_grad_(True)
metrics = train_cvae(decoder_only, demos["target"], iterations=1_500, progress=False)
print(
    f"new decoder behind the source encoder: reconstruction MSE {metrics['reconstruction_mse']:.4f}"
)
decoder_only = decoder_only.eval().requires_grad_(False)

# %%
# Task-agnostic LAPAL on the source arm
# -------------------------------------
# :func:`~torchrl_lapal.trainers.build_imitation` assembles the whole run around the
# source CVAE trained above (``cvae_state``): latent actor, critic,
# :class:`~torchrl_lapal.FastSACLoss`, discriminator with its schedule and relabelling,
# the SAC updater that computes the current discriminator's reward inside its step,
# the replay buffer and :class:`~torchrl_lapal.trainers.ImitationStep`.
# :class:`~torchrl_lapal.trainers.OffPolicyLoop` runs collection and updates, as in
# ``examples/lapal_sac.py``.

from torchrl.envs import TransformedEnv

from torchrl_lapal import LatentActionTransform
from torchrl_lapal.trainers import OffPolicyLoop, build_imitation, get_algorithm, make_collector

run = build_imitation(
    get_algorithm("lapal", "task_agnostic"),
    demos["source"],
    arm_env("source", 8, 2).action_spec,
    latent_dim=2,
    cvae_cells=(64, 64),
    cvae_state=cvaes["source"].state_dict(),
    actor_cells=(64, 64),
    critic_cells=(64, 64),
    discriminator_cells=(64, 64),
    # A 6k-frame run: a discriminator update every 4 frames learns faster at the start
    # (the default, 16, is the 30k-frame default job's steadier choice).
    disc_every_frames=4,
    buffer_size=20_000,
    compile=False,
    progress=False,
)
actor = run.actor
collector = make_collector(
    run.wrap_env(arm_env("source", 8, 2)),
    actor,
    frames=0,
    total_frames=6_016,
    frames_per_batch=64,
    init_random_frames=1_024,
    resumed=False,
)
loop = OffPolicyLoop(
    collector,
    run.store,  # the frozen encoder's latent of each transition, once
    run.step,
    lambda loop: None,  # no evaluation during training here
    frames=0,
    total_frames=6_016,
    learning_starts=1_024,
    utd=1.0,
    eval_every_frames=6_016,
    progress=False,
).run()
print(
    f"{loop.frames} frames, {run.sac_step.num_updates} SAC updates, "
    f"{run.adversarial.num_updates} D updates"
)

# %%
# Transfer: the same latent policy, a new decoder
# -----------------------------------------------
# On each arm we score, over the same 32 evaluation episodes, its own expert, a
# random policy and the latent policy behind three decoders: the source decoder
# (on the target arm: the source robot's policy run unchanged), the new CVAE's
# decoder (the paper's transfer) and the new decoder behind the source encoder.
# None of them has seen a target-arm transition.


def score(arm: str, policy, decoder: ActionCVAE | None = None) -> float:
    env = arm_env(arm, 32, 3)
    if decoder is not None:
        env = TransformedEnv(env, LatentActionTransform(decoder))
    return evaluate_policy(env, policy, num_episodes=32, max_steps=50)[0]


results = {}
for arm in ARMS:
    expert_ret = score(arm, arm_expert(arm))
    random_env = arm_env(arm, 32, 3)
    random_ret = evaluate_policy(
        random_env, random_policy(random_env), num_episodes=32, max_steps=50
    )[0]

    def normalized(ret, e=expert_ret, r=random_ret):
        return (ret - r) / (e - r)

    results[arm] = {
        "expert": expert_ret,
        "random": random_ret,
        "latent policy + source decoder": normalized(score(arm, actor, cvaes["source"])),
        "latent policy + new CVAE": normalized(score(arm, actor, cvaes["target"])),
        "latent policy + new decoder only": normalized(score(arm, actor, decoder_only)),
    }
for arm, row in results.items():
    print(arm, {k: round(v, 3) for k, v in row.items()})

# %%
# The bars show normalized returns (expert 1, random 0) on each arm. On the source
# arm, the source decoder is the policy that was trained. On the target arm, the
# question is whether the new decoder recovers what the unchanged source policy
# loses.

import matplotlib.pyplot as plt

labels = [
    "latent policy + source decoder",
    "latent policy + new CVAE",
    "latent policy + new decoder only",
]
fig, ax = plt.subplots(figsize=(7, 3.5))
for i, arm in enumerate(ARMS):
    ax.bar(
        [x + 0.38 * i for x in range(3)],
        [results[arm][k] for k in labels],
        width=0.36,
        label=f"{arm} arm",
    )
ax.set_xticks([0.19, 1.19, 2.19], ["source decoder", "new CVAE (paper)", "new decoder only"])
ax.axhline(1.0, color="k", ls="--", lw=1)
ax.set_ylabel("normalized return")
ax.legend()
fig.tight_layout()

# %%
# What to read from it: the decoders trained on the target arm have never seen
# the latent policy's outputs, only target demonstrations. A new CVAE trained from
# scratch is free to lay out its latent space differently from the source CVAE,
# while the decoder-only variant inherits the source encoder's coordinates. The
# printed numbers are this build's single seed with small budgets; rerun with other
# seeds before drawing conclusions.
#
# For a finished run, ``examples/transfer.py`` does the paper's version of this in one
# command (:func:`~torchrl_lapal.trainers.transfer_latent_policy`), with the controls that
# tell a real transfer from a decoder that clones the target demonstrations: the target
# decoder with a zero or a prior latent, and behaviour cloning on the same demos
# (:doc:`/robosuite`).
