# SAC's symmetry augmentation, laid over coevo/configs/sac.yaml: every sampled batch followed by its left/right
# mirror. coevo bench learn --config sac --config sac+docs/learning/sac-mirror.yaml (README: coevo's own SAC, Speed)
train:
  symmetry:
    augmentation: true
