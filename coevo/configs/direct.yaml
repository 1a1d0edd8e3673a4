# Baseline: direct search over all 240 per-muscle parameters (80 muscles x 3, no symmetry, no PCA).
design:
  space: direct
  params: [sigma, nu, kappa]
train:
  design_policy:
    # The same body-level exploration as SDE's 0.3 on 15 latents: here each latent is one muscle's multiplier,
    # and 0.1 per muscle gives the same mean |theta - 1| (8 %) as 0.3 on the spectral manifold.
    init_std: 0.1
