# SAC expert on an env's true reward: examples/train_expert.py
# Values and types come from torchrl_lapal.trainers.configs.ExpertConfig (the schema, with
# each option's help: --help); this file sets the same values, grouped, for reading and
# editing. Override on the command line: group.key=value; presets: env=<file of env/>.
defaults:
  - train_expert_schema
  - env: HalfCheetah-v5
  - override hydra/help: train_expert
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

seed: 0
device: cpu
collector:
  total_frames: 3000000
  num_envs: 1
  frames_per_batch: 1000
  init_random_frames: 10000
  max_wall_s: null
  backend: local
  ray_workers: 2
  ray_address: null
  ray_worker_cpus: 1.0
  ray_worker_memory_gb: 1.0
  ray_object_store_gb: 0.25
  ray_decoder_sync_every: 10
sac:
  lr: 0.0003
  alpha_init: 1.0
  gamma: 0.99
  tau: 0.005
  cells: [256, 256]
  batch_size: 256
  buffer_size: 1000000
  utd: 1.0
  loss_function: l2
eval:
  every_frames: 20000
  episodes: 5
  final_episodes: 16
  target_return: null
  target_success: null
compute:
  compile: auto
  compile_mode: null
  threads: 2
  matmul_precision: ieee
run:
  out_dir: null
  resume: false
  overwrite: false
  save_replay: true
  progress: true

hydra:
  run:
    dir: .
  sweep:
    dir: .
    subdir: .
  output_subdir: null
