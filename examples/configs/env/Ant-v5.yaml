# @package _global_
# gymnasium MuJoCo Ant-v5; the SAC expert committed in experts/ant/.
env:
  name: Ant-v5
  expert_path: experts/ant/expert
