# @package _global_
# gymnasium MuJoCo Walker2d-v5; the SAC expert committed in experts/walker2d/.
env:
  name: Walker2d-v5
  expert_path: experts/walker2d/expert
