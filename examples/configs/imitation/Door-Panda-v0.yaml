# @package _global_
# LAPAL / GAIL on robosuite Door, Panda arm (env=Door-Panda-v0 of examples/lapal_sac.py;
# benchmarks/door). The authors' regime and their Door CVAE (100k iterations, KL weight
# 1e-3); 8 evaluation episodes every 25k frames. One SAC update per frame (the default
# job's) ran at 15-20 frames/s here and had opened no door by 100k frames
# (benchmarks/door_pilot_utd1).
defaults:
  - _authors_regime
  - _self_
collector:
  total_frames: 1000000
cvae:
  iterations: 100000
  beta: 0.001
eval:
  every_frames: 25000
  episodes: 8
