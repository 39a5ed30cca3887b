# expert demonstrations: examples/make_demos.py
# Values and types come from torchrl_lapal.trainers.configs.DemosScriptConfig (the schema, with
# each option's help: --help); this file sets the same values, grouped, for reading and
# editing. Override on the command line: group.key=value; presets: env=<file of env/>.
defaults:
  - make_demos_schema
  - env: HalfCheetah-v5
  - override hydra/help: make_demos
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

num: 64
seed: 0
num_envs: 8
out_dir: null
threads: 2

hydra:
  run:
    dir: .
  sweep:
    dir: .
    subdir: .
  output_subdir: null
