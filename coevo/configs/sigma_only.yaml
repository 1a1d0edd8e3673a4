# Ablation SDE-sigma: only strength evolves on the spectral manifold (nu, kappa stay 1).
design:
  space: spectral
  params: [sigma]
