# @package _global_
# The authors' collection regime, shared by the per-env presets of this folder: 8 envs, one
# SAC update per vector step (sac.utd=0.125), 10k random frames. The discriminator differs from
# the authors' (learning rate 3e-5, an update every 256 steps): 3e-4 every 32 frames, the
# setting every MuJoCo benchmark here ran with (on ArmReach, rarer updates learned slower:
# docs/results.md, "Pilots behind the defaults"). Evaluations: 5 episodes every 50k frames.
collector:
  num_envs: 8
  frames_per_batch: 64
  init_random_frames: 10000
sac:
  utd: 0.125
discriminator:
  lr: 0.0003
  every_frames: 32
eval:
  every_frames: 50000
  episodes: 5
