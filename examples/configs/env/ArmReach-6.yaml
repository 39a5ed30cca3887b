# @package _global_
# ArmReach with 6 joints.
env:
  name: ArmReach-6
