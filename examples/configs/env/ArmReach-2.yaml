# @package _global_
# ArmReach with 2 joints.
env:
  name: ArmReach-2
