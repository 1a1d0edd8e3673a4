# The comparison of `compare`, from MyoSuite's random starts: the same entrants, budgets and seeds, on the
# `random_starts` config. Every episode (training, the sweeps' candidates, the final bodies) starts from keyframe 2
# or 3 with jittered joints (MyoSuite's reset_type "random"); a candidate's fitness is the return of the policy's
# expected excitation over 8 such episodes, from the same seeds in every generation, and a final body's over 64
# held-out ones (one episode's return spreads by ~600 over the starts; from `init` the 8 episodes are one).
# 24 runs, 7.2 M env steps (+ the finals: 4 fine-tunings, each scored on 64 episodes, ~140 k env steps each) and the
# 6 start runs: 8-9 hours on 2 cores (walk's 12 took 3 h 45 min with one fine-tuning per final body).
# coevo study compare_random_starts
name: compare_random_starts
base: ppo+random_starts  # PPO, the learner these runs were made with, from random starts
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde-ppo
attempts: 2
final:
  iterations: 30
  episodes: 64  # 8 leave a noise of ~200 in a final body's return (README: From random starts)
  controller: sde-ppo
  finetunes: 4  # one fine-tuning of a body is a draw with an sd of ~220-350 on walk (README: The comparison)
grids:
  - name: sde
    kind: train
    budget: 300000
    axes:
      design: [sde]
      terrain: [walk, stair]
      train.seed: [0, 1, 2]
    set:
      train.init: sde-ppo  # SDE continues the start controller and its design policy
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct, fixed]
      terrain: [walk, stair]
      sweep.seed: [0, 1, 2]
  - name: start  # the reference: no search, the start controller's own body through the same final step
    kind: start
    prefix: start-
    axes:
      terrain: [walk, stair]
      train.seed: [0, 1, 2]
