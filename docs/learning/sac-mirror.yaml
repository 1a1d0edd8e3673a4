# coevo/configs/sac.yaml with SAC's symmetry augmentation: every sampled batch followed by its left/right mirror.
# coevo bench learn --config sac --config docs/learning/sac-mirror.yaml (README: coevo's own SAC, Speed)
sim:
  num_envs: 16
train:
  algorithm: sac
  steps_per_env: 64
  network:
    distribution: squashed
    activation: relu
    init_noise_std: 1.0
  symmetry:
    augmentation: true
