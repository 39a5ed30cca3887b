# @package _global_
# robosuite Door, Sawyer arm, joint-velocity control with robosuite 1.5.2's gain (kp 3.0;
# the Sawyer did not learn with kp 0.03), 500-step episodes (docs/robosuite.md).
env:
  name: Door-Sawyer-v0
  expert_path: experts/door-sawyer/expert
  max_episode_steps: 500
  kwargs:
    arm_kp: 3.0
