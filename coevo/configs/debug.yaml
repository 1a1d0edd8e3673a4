# Sweep smoke test: a tiny CMA-ES sweep that writes every table in a few minutes on 2 cores (make sweep CONFIG=debug).
# The default's SAC with small networks and a small replay buffer that starts learning after 256 transitions; its
# candidates are scored as the controller is (--config ppo+debug fine-tunes each with PPO, 5 iterations).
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
  sac:
    buffer_size: 20000
    learning_starts: 256
sweep:
  generations: 2
  population: 4
  pretrain_iterations: 5
  eval_episodes: 2
  workers: 2
  worker_envs: 4
