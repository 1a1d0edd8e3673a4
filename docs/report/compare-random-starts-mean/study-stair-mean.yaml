# CMA-ES spectral of the stair study from random starts (study-stair.yaml's cma grid, design sde only) rerun with
# CMA-ES's mean after the last generation as each sweep's final body (final.body: mean; the default is the best
# body), scored on 64 held-out starts. Same base, settings, budgets and seeds.
# coevo study docs/report/compare-random-starts-mean/study-stair-mean.yaml --local --out results/study-compare-rs-stair-mean
name: compare_random_starts_stair_mean
base: ppo+random_starts  # PPO, the learner these runs were made with, from random starts
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde
attempts: 2
final:
  iterations: 30
  episodes: 64
  controller: sde
  body: mean
grids:
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde]
      terrain: [stair]
      sweep.seed: [0, 1, 2]
