# @package _global_
# LAPAL / GAIL on robosuite Door, IIWA arm: the settings of the Panda arm's preset.
defaults:
  - Door-Panda-v0
  - _self_
