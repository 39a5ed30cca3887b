# @package _global_
# robosuite Door, IIWA arm, joint-velocity control, 500-step episodes (docs/robosuite.md).
env:
  name: Door-IIWA-v0
  expert_path: experts/door-iiwa/expert
  max_episode_steps: 500
