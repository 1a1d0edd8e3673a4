# The comparison of `compare`, from MyoSuite's random starts: the same four entrants, budgets, seeds and final step,
# on the `random_starts` config. Every episode (training, the sweeps' candidates, the final bodies) starts from
# keyframe 2 or 3 with jittered joints (MyoSuite's reset_type "random"); a candidate's and a final body's fitness is
# the return of the policy's expected excitation over 8 such episodes, from the same seeds in every generation, so a
# body is scored on 8 different episodes instead of one replayed start.
# This is the file the README's walk study ran: the shipped one with terrain [walk] and the 8 final episodes it had
# then (the shipped file now says 64; the README's 64-episode finals are `coevo final` reruns of these runs).
# 12 runs, 3.6 M env steps (+ the finals): 3 h 45 min here, in two sittings.
name: compare_random_starts_walk
base: ppo+random_starts  # PPO, the learner these runs were made with, from random starts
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
      terrain: [walk]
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
      terrain: [walk]
      sweep.seed: [0, 1, 2]
