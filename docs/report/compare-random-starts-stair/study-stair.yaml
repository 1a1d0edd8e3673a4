# The comparison of `compare`, from MyoSuite's random starts: the same four entrants, budgets and seeds, on the
# `random_starts` config. Every episode (training, the sweeps' candidates, the final bodies) starts from keyframe 2
# or 3 with jittered joints (MyoSuite's reset_type "random"); a candidate's fitness is the return of the policy's
# expected excitation over 8 such episodes, from the same seeds in every generation, and a final body's over 64
# held-out ones (one episode's return spreads by ~600 over the starts; from `init` the 8 episodes are one).
# 24 runs, 7.2 M env steps (+ the finals, ~40 k env steps each): 7-8 hours on 2 cores (walk's 12 took 3 h 45 min).
# coevo study compare_random_starts
name: compare_random_starts_stair
base: ppo+random_starts  # PPO, the learner these runs were made with, from random starts
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde
attempts: 2
final:
  iterations: 30
  episodes: 64  # 8 leave a noise of ~200 in a final body's return (README: From random starts)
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
      train.init: sde  # the start controller's design policy was trained clipped: it continues as it was made
      train.design_policy.distribution: clipped
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct, fixed]
      terrain: [stair]
      sweep.seed: [0, 1, 2]
