# Paper-scale sweep, meant for a cluster: 32 workers of 2 CPUs, 200 generations of 32 candidates (RAY_ADDRESS=... make sweep CONFIG=paper OUT=/abs/path).
# The paper's learner: PPO, whose inner loop fine-tunes each candidate (20 iterations here).
base: ppo
train:
  iterations: 3000
sweep:
  generations: 200
  population: 32
  pretrain_iterations: 3000
  finetune_iterations: 20
  eval_episodes: 8
  workers: 32
  worker_cpus: 2
  worker_envs: 32
