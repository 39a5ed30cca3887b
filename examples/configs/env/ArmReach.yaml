# @package _global_
# ArmReach, 10 joints (the default job).
env:
  name: ArmReach
  num_joints: 10
