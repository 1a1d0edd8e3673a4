# rsl-rl's PPO instead of SAC, coevo's learner before SAC became the default (a layer: --config ppo+fixed).
# 64 envs x 48 steps a rollout, one Gaussian excitation per synergy group of muscles (40, DynSyn-style), ELU
# networks, initial noise 0.5, train.ppo's settings; the sweep's inner loop fine-tunes each candidate for 5 PPO
# iterations, and scores it by the policy's mean (deterministic: one episode on walk). A config file may name it as
# its base (base: ppo).
sim:
  num_envs: 64
train:
  algorithm: ppo
  steps_per_env: 48
  network:
    activation: elu
    distribution: synergy
    init_noise_std: 0.5
sweep:
  finetune_iterations: 5
  eval_policy: mean
