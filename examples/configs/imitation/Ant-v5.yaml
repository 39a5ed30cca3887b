# @package _global_
# LAPAL / GAIL on Ant-v5 (env=Ant-v5 of examples/lapal_sac.py).
# The authors' regime and CVAE budget (100k iterations, KL weight 1e-3): task-agnostic LAPAL
# 1.044 ± 0.004 at 1M frames (2 seeds, benchmarks/mujoco/ant_1m; GAIL 0.933 ± 0.083). With 10k iterations
# (benchmarks/mujoco/ant): 0.803 ± 0.109 at 400k frames (2 seeds). Fixed 1000-step
# episodes, as the demonstrations have.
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
  beta: 0.001
