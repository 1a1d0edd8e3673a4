terrain: walk
basis:
  samples: 20000
  hold_time: 0.2
  sample_every: 10
  fall_height: 0.5
  keyframe: 0
  symmetric: true
  seed: 0
design:
  space: fixed
  params:
  - sigma
  - nu
  - kappa
  k: 5
  basis: results/basis/basis.npz
  strict: false
sim:
  num_envs: 8
  threads: 1
  seed: 0
task:
  frame_skip: 10
  max_episode_steps: 100
  min_height: 0.8
  max_rot: 0.8
  knee_height: 0.61
  hip_period: 100
  target_x_vel: 0.0
  target_y_vel: 1.2
  reset_keyframe: 2
  random_terrain_scale: false
  reward:
    vel_reward: 5.0
    done: -100.0
    cyclic_hip: -10.0
    ref_rot: 10.0
    joint_angle_rew: 5.0
    act_mag: 0.0
train:
  iterations: 1
  env_steps: null
  steps_per_env: 16
  checkpoint_every: 50
  keep_checkpoints: 3
  seed: 0
  learn_threads: 1
  experiment: null
  network:
    actor_hidden:
    - 32
    critic_hidden:
    - 32
    activation: elu
    init_noise_std: 0.5
    obs_normalization: true
  ppo:
    learning_rate: 0.001
    schedule: adaptive
    desired_kl: 0.01
    epochs: 5
    mini_batches: 4
    clip: 0.2
    gamma: 0.99
    lam: 0.95
    entropy_coef: 0.005
    value_loss_coef: 1.0
    max_grad_norm: 1.0
  design_policy:
    hidden:
    - 64
    - 64
    init_std: 0.3
    min_std: 0.02
    learning_rate: 0.0003
    epochs: 4
    clip: 0.2
    entropy_coef: 0.0
    buffer: 256
    max_age: 20
    min_episodes: 16
    baseline_decay: 0.95
sweep:
  generations: 2
  env_steps: null
  population: 4
  sigma0: 0.3
  seed: 0
  start: null
  controller: null
  pretrain_iterations: 5
  finetune_iterations: 2
  finetune_lr: 0.0003
  eval_episodes: 2
  update: best
  workers: 2
  worker_cpus: 1
  worker_envs: 4
  attempts: 2
  experiment: null
