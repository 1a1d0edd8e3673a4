# Ablation: fixed_lr.yaml with the correlated action distribution.
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: correlated, init_noise_std: 0.5}
  ppo: {learning_rate: 0.0003, schedule: fixed, clip_value_loss: true}
  symmetry: {augmentation: false, mirror_loss: 0.0}
