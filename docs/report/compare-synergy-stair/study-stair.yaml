# The shipped `compare` study (coevo/studies/compare.yaml) on stair only, run from the synergy controllers that
# `sde` names since synergies became the default (the README's comparison before was from `sde-gaussian`).
# 12 runs: coevo study docs/report/compare-synergy-stair/study-stair.yaml --local --out results/study-compare-syn-stair
name: compare
base: default
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde
attempts: 2
final:
  iterations: 30
  episodes: 8
  controller: sde
grids:
  - name: sde
    kind: train
    budget: 300000
    axes:
      design: [sde]
      terrain: [stair]
      train.seed: [0, 1, 2]
    set:
      train.init: sde  # SDE continues the start controller and its design policy
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct, fixed]
      terrain: [stair]
      sweep.seed: [0, 1, 2]
