# @package _global_
# gymnasium MuJoCo Humanoid-v5; the SAC expert committed in experts/humanoid/.
env:
  name: Humanoid-v5
  expert_path: experts/humanoid/expert
