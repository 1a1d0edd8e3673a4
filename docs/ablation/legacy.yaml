# Ablation: the training settings before the levers (coevo/configs/legacy.yaml), fixed body, one sim thread.
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: gaussian, init_noise_std: 0.5}
  ppo: {learning_rate: 0.001, schedule: adaptive, desired_kl: 0.01, clip_value_loss: true}
  symmetry: {augmentation: false, mirror_loss: 0.0}
