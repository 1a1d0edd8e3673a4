# Sweep smoke test: a tiny CMA-ES sweep that writes every table in a few minutes on 2 cores (make sweep CONFIG=debug).
sim:
  num_envs: 8
  threads: 1
task:
  max_episode_steps: 100
train:
  steps_per_env: 16
  network:
    actor_hidden: [64, 64]
    critic_hidden: [64, 64]
sweep:
  generations: 2
  population: 4
  pretrain_iterations: 5
  finetune_iterations: 2
  eval_episodes: 2
  workers: 2
  worker_envs: 4
