# @package _global_
# ArmReach with 10 joints.
env:
  name: ArmReach-10
