# @package _global_
# robosuite Door, Sawyer arm, joint-velocity control, 500-step episodes (docs/robosuite.md).
env:
  name: Door-Sawyer-v0
  expert_path: experts/door-sawyer/expert
  max_episode_steps: 500
