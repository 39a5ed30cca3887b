# @package _global_
# LAPAL / GAIL on Humanoid-v5 (env=Humanoid-v5 of examples/lapal_sac.py).
# The authors' regime and CVAE budget (100k iterations, KL weight 1e-4). Measured with 10k
# iterations (benchmarks/mujoco/humanoid): task-agnostic LAPAL 0.168 ± 0.061 at 200k frames
# (2 seeds), far from the expert; with these 100k iterations 0.373 ± 0.238 at 1M frames
# (2 seeds, benchmarks/mujoco/humanoid_1m; GAIL 0.096 ± 0.011), still short of it. Fixed
# 1000-step episodes, as the demonstrations have.
defaults:
  - _authors_regime
  - _self_
env:
  kwargs:
    terminate_when_unhealthy: false
collector:
  total_frames: 1000000
cvae:
  iterations: 100000
  beta: 0.0001
