# Ablation SDE-kappa: only stiffness evolves on the spectral manifold (sigma, nu stay 1).
design:
  space: spectral
  params: [kappa]
