# Baseline: direct search over all 240 per-muscle parameters (80 muscles x 3, no symmetry, no PCA).
# Its design policy starts exploring each muscle's multiplier with std 0.106 (train.design_policy.init_std: null),
# the same body-level step as SDE's 0.3 on 15 latents.
design:
  space: direct
  params: [sigma, nu, kappa]
