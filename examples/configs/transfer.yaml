# latent-policy transfer: examples/transfer.py
# Values and types come from torchrl_lapal.trainers.configs.TransferConfig (the schema, with
# each option's help: --help); this file sets the same values, grouped, for reading and
# editing. Override on the command line: group.key=value; presets: env=<file of env/>.
defaults:
  - transfer_schema
  - env: Door-Sawyer-v0
  - override hydra/help: transfer
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

source_run: ''
source_policy: final
demos_path: null
num_demos: 64
target_init: scratch
episodes: 16
seed: 0
threads: 2
out_dir: null
render: false
progress: true
cvae:
  iterations: null
  beta: null
  lr: 0.0003
  batch_size: 256

hydra:
  run:
    dir: .
  sweep:
    dir: .
    subdir: .
  output_subdir: null
