# @package _global_
# gymnasium MuJoCo HalfCheetah-v5; the SAC expert committed in experts/halfcheetah/.
env:
  name: HalfCheetah-v5
  expert_path: experts/halfcheetah/expert
