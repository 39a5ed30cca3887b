# @package _global_
# ArmReach with 4 joints.
env:
  name: ArmReach-4
