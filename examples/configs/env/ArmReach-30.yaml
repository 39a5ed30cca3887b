# @package _global_
# ArmReach with 30 joints.
env:
  name: ArmReach-30
