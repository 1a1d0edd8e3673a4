# The comparison of `compare`, from MyoSuite's random starts: the same four entrants, budgets, seeds and final step,
# on the `random_starts` config. Every episode (training, the sweeps' candidates, the final bodies) starts from
# keyframe 2 or 3 with jittered joints (MyoSuite's reset_type "random"); a candidate's and a final body's fitness is
# the return of the policy's expected excitation over 8 such episodes, from the same seeds in every generation, so a
# body is scored on 8 different episodes instead of one replayed start.
# 24 runs, 7.2 M env steps (+ the finals, ~41 k env steps each): about 4 hours on 2 cores. coevo study compare_random_starts
name: compare_random_starts
base: random_starts
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde
attempts: 2
final:
  iterations: 30
  episodes: 64  # from random starts one episode's return spreads by ~600 (sd): 8 leave a noise of ~200 in a final
  controller: sde
grids:
  - name: sde
    kind: train
    budget: 300000
    axes:
      design: [sde]
      terrain: [walk, stair]
      train.seed: [0, 1, 2]
    set:
      train.init: sde  # the start controller's design policy was trained clipped: it continues as it was made
      train.design_policy.distribution: clipped
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct, fixed]
      terrain: [walk, stair]
      sweep.seed: [0, 1, 2]
