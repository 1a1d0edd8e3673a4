# Ablation: no entropy bonus and a longer horizon together (no_entropy.yaml + gamma995.yaml).
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: gaussian, init_noise_std: 0.5}
  ppo: {learning_rate: 0.0003, schedule: fixed, clip_value_loss: false, entropy_coef: 0.0, gamma: 0.995}
  symmetry: {augmentation: false, mirror_loss: 0.0}
