# @package _global_
# LAPAL / GAIL on HalfCheetah-v5 (env=HalfCheetah-v5 of examples/lapal_sac.py).
# Measured (benchmarks/mujoco/halfcheetah_long): task-agnostic LAPAL 0.953 and 0.923
# normalized return at 1M frames (2 seeds). The authors' regime and CVAE budget (100k
# iterations, KL weight 1e-3); with 10k iterations it reached only 0.233 at 200k frames.
# Task-aware LAPAL (mode=task_aware) with these settings: 0.655 and 0.423 at 1M frames
# (2 seeds, benchmarks/mujoco/halfcheetah_1m).
defaults:
  - _authors_regime
  - _self_
collector:
  total_frames: 1000000
cvae:
  iterations: 100000
  beta: 0.001
