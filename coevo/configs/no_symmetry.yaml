# Ablation SDE-Asym: PCA over all 80 muscles, no left/right tying. Make its basis with: coevo basis --config no_symmetry
basis:
  symmetric: false
design:
  space: spectral
  basis: results/basis-asym/basis.npz
