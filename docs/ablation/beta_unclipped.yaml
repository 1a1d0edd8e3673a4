# Ablation: the default (unclipped_value.yaml) with Beta excitations sampled inside [0, 1].
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
train:
  network: {distribution: beta, init_noise_std: 0.5}
  ppo: {learning_rate: 0.0003, schedule: fixed, clip_value_loss: false}
  symmetry: {augmentation: false, mirror_loss: 0.0}
