# @package _global_
# robosuite Door, Panda arm, joint-velocity control, 500-step episodes (docs/robosuite.md).
env:
  name: Door-Panda-v0
  expert_path: experts/door-panda/expert
  max_episode_steps: 500
