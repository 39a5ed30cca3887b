# @package _global_
# A variant of the Humanoid-v5 preset, not its default: env=Humanoid-v5 imitation=Humanoid-v5_bc_survival.
# Two kinds of task knowledge the authors' setting does not use: behaviour cloning of the
# expert's latent actions (sac.expert_bc_weight=0.5, task-agnostic LAPAL and GAIL only) and a
# survival bias (episodes end at a fall and the reward is GAIL's -log(1 - D), positive at every
# step, so a fall costs the agent the rest of the episode whatever the discriminator says).
# Measured on one shared CVAE (benchmarks/mujoco/humanoid_bc0.5_survival): final policies at
# 0.882, 0.908 and 0.930 of the expert over 30 fresh episodes at 1M frames (3 seeds), with falls
# of up to 0.73 on the way.
defaults:
  - Humanoid-v5
  - _self_
env:
  kwargs:
    terminate_when_unhealthy: true
discriminator:
  reward_form: gail
sac:
  expert_bc_weight: 0.5
