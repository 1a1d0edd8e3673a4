# The fixed body's grid of study-stair.yaml, run alone (a later session; the first root's fixed sweeps were lost with
# their machine before they finished). The same base, settings, final step and seeds; 3 sweeps, ~1 M env steps, 21 min.
# coevo study docs/report/compare-random-starts-stair/study-stair-fixed.yaml --local --out results/study-compare-rs-stair-fixed
name: compare_random_starts_stair_fixed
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
grids:
- name: cma
  kind: sweep
  prefix: cma-
  budget: 300000
  axes:
    design:
    - fixed
    terrain:
    - stair
    sweep.seed:
    - 0
    - 1
    - 2
