# LAPAL (or GAIL) with SAC: examples/lapal_sac.py
# Values and types come from torchrl_lapal.trainers.configs.LapalSACConfig (the schema, with
# each option's help: --help); this file sets the same values, grouped, for reading and
# editing. Override on the command line: group.key=value; presets: env=<file of env/>, which
# also selects imitation/<env>.yaml where one exists.
defaults:
  - lapal_sac_schema
  - env: ArmReach
  - _self_
  # The imitation settings that work for the chosen env (imitation/<env preset>.yaml), after
  # this file's values, which are the default job's (ArmReach). `~imitation` drops them.
  - optional imitation: ${env}
  - override hydra/help: lapal_sac
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none

algo: lapal
mode: task_agnostic
seed: 0
device: cpu
demos:
  num: 64
  path: null
  noise: 0.03
collector:
  total_frames: 30000
  num_envs: 8
  frames_per_batch: 64
  init_random_frames: 2000
  max_wall_s: null
  backend: local
  ray_workers: 2
  ray_address: null
  ray_worker_cpus: 1.0
  ray_worker_memory_gb: 1.0
  ray_object_store_gb: 0.25
  ray_decoder_sync_every: 10
cvae:
  latent_dim: 4
  iterations: 4000
  beta: 0.001
  lr: 0.0003
  observation_noise: 0.0
  path: null
discriminator:
  lr: 0.0003
  every_frames: 16
  lr_decay: false
  reward_form: log_d
  gradient_penalty: 0.0
  gradient_penalty_space: input
  spectral_norm: false
sac:
  loss: fast
  lr: 0.0003
  actor_lr: null
  alpha_init: 0.05
  gamma: 0.99
  tau: 0.005
  actor_cells: [256, 256, 256]
  critic_cells: [256, 256]
  batch_size: 256
  buffer_size: 1000000
  utd: 1.0
  actor_delay_frames: 0
  latent_prior_weight: 0.0
  expert_bc_weight: 0.0
  env_reward: false
task_aware:
  consistency_weight: 1.0
  encoder_lr: null
  decoder_lr: null
eval:
  every_frames: 5000
  episodes: 32
  same_episodes: true
compute:
  compile: auto
  compile_mode: null
  threads: 2
  matmul_precision: ieee
logger:
  backend: csv
  wandb_mode: offline
  every_frames: null
run:
  dir: runs
  name: null
  resume: false
  overwrite: false
  save_replay: true
  progress: true

hydra:
  run:
    dir: .
  sweep:
    dir: ${run.dir}
    subdir: .
  output_subdir: null
