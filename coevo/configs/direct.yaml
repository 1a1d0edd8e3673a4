# Baseline: direct search over all 240 per-muscle parameters (80 muscles x 3, no symmetry, no PCA).
design:
  space: direct
  params: [sigma, nu, kappa]
