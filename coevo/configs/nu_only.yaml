# Ablation SDE-nu: only velocity evolves on the spectral manifold (sigma, kappa stay 1).
design:
  space: spectral
  params: [nu]
