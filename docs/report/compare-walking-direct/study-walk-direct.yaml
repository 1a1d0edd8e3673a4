# The direct entrant of ../compare-walking/study-walk.yaml again, at the per-space first step (sweep.sigma0: null,
# 0.106 latent units in the 240-D space: the step that moves each multiplier as 0.3 moves it in the spectral space).
# study-walk.yaml ran every CMA-ES at sigma0 0.3, before that default; its other entrants do not change with it. Same
# controller, starts, inner loop, budget and final step as there, so its seeds compare with that study's seed for
# seed (compare.py), and its start grid checks that the machine gives that study's reference figures back.
# coevo study docs/report/compare-walking-direct/study-walk-direct.yaml --local --out results/study-walking-direct
name: compare-walking-direct
base: walking
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde-sac
  sweep.workers: 1
attempts: 2
final:
  iterations: 0
  episodes: 32
  controller: sde-sac
grids:
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [direct]
      terrain: [walk]
      sweep.seed: [0, 1, 2]
  - name: start  # study-walk.yaml's reference again: does today's machine give that study's figures back?
    kind: start
    prefix: start-
    axes:
      terrain: [walk]
      train.seed: [0, 1, 2]
