# @package _global_
# robosuite Door, IIWA arm, joint-velocity control with robosuite 1.5.2's gain (kp 3.0, as
# for the Sawyer), 500-step episodes (docs/robosuite.md).
env:
  name: Door-IIWA-v0
  expert_path: experts/door-iiwa/expert
  max_episode_steps: 500
  kwargs:
    arm_kp: 3.0
