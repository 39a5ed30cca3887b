# @package _global_
# ArmReach with 3 joints.
env:
  name: ArmReach-3
