# SDE by PPO with the settings before the learning levers (coevo 0.x, issue 13's baseline): `coevo bench learn`'s
# second row. rsl-rl's PPO with Gaussian noise of std 0.5 whose samples the env clips at 0 and 1, and the
# KL-adaptive learning rate.
base: ppo              # coevo/configs/ppo.yaml: 64 envs, ELU, the sweep's 5 fine-tuning iterations; then these
train:
  experiment: legacy   # results/legacy/<run>/, apart from the default's sde runs
  steps_per_env: 48
  network:
    actor_hidden: [256, 256]
    critic_hidden: [256, 256]
    distribution: gaussian
    init_noise_std: 0.5
  ppo:
    learning_rate: 0.001
    schedule: adaptive
    desired_kl: 0.01
    epochs: 5
    mini_batches: 4
    entropy_coef: 0.005
    clip_value_loss: true
  symmetry:
    augmentation: false
    mirror_loss: 0.0
  design_policy:
    distribution: clipped  # the design policy before its tanh squash
