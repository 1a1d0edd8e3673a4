# Ablation: legacy settings (coevo/configs/legacy.yaml) with one lever, the fixed learning rate 3e-4.
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: gaussian, init_noise_std: 0.5}
  ppo: {learning_rate: 0.0003, schedule: fixed, clip_value_loss: true}
  symmetry: {augmentation: false, mirror_loss: 0.0}
