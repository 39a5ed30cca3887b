# @package _global_
# A variant of the Humanoid-v5 preset, not its default: env=Humanoid-v5 imitation=Humanoid-v5_survival.
# The survival bias alone (no behaviour cloning): episodes end at a fall and the reward is
# GAIL's -log(1 - D), positive at every step, so a fall costs the agent the rest of the
# episode whatever the discriminator says; task knowledge the authors' fixed-length setting
# does not use. Measured on one shared CVAE: benchmarks/mujoco/humanoid_survival.
defaults:
  - Humanoid-v5
  - _self_
env:
  kwargs:
    terminate_when_unhealthy: true
discriminator:
  reward_form: gail
