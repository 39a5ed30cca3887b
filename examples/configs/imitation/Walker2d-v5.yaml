# @package _global_
# LAPAL / GAIL on Walker2d-v5 (env=Walker2d-v5 of examples/lapal_sac.py).
# Measured (benchmarks/mujoco/walker2d_utd1_gp): task-agnostic LAPAL 0.929 ± 0.066 at 440k
# frames (3 seeds), GAIL 1.160 (seed 0). Differs from the authors: one env with one SAC update per frame (the
# regime that trained the expert) and a discriminator gradient penalty of weight 10; without
# the penalty it stayed below 0.33 (benchmarks/mujoco/walker2d_utd1, walker2d_long), and with
# it in 8 envs at an eighth of the updates it reached 0.555 at 1M frames (GAIL 0.669, seed 0,
# benchmarks/mujoco/walker2d_gp_8env). The authors' Walker2d CVAE (60k iterations, KL weight
# 1e-4). Fixed 1000-step episodes (no termination when unhealthy), as the demonstrations have.
env:
  kwargs:
    terminate_when_unhealthy: false
collector:
  total_frames: 1000000
  num_envs: 1
  frames_per_batch: 64
  init_random_frames: 10000
sac:
  utd: 1.0
cvae:
  iterations: 60000
  beta: 0.0001
discriminator:
  lr: 0.0003
  every_frames: 32
  gradient_penalty: 10.0
eval:
  every_frames: 25000
  episodes: 5
