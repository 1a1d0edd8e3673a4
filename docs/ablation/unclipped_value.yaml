# Ablation: fixed_lr.yaml with rsl-rl's value-loss clipping off (train.ppo.clip_value_loss: false).
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: gaussian, init_noise_std: 0.5}
  ppo: {learning_rate: 0.0003, schedule: fixed, clip_value_loss: false}
  symmetry: {augmentation: false, mirror_loss: 0.0}
