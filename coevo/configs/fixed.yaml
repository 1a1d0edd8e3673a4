# Baseline: fixed morphology, the unmodified MyoLeg (control only).
design:
  space: fixed
