# @package _global_
# Any gymnasium id: env=gym env.name=Hopper-v5 env.expert_path=<expert policy>.
env:
  name: ''
