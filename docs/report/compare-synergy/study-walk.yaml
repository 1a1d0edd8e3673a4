# The shipped `compare` study (coevo/studies/compare.yaml) on walk only, run from the synergy controllers that
# `sde` names since synergies became the default (the README's comparison before was from `sde-gaussian`).
# 12 runs and 3 start runs: coevo study docs/report/compare-synergy/study-walk.yaml --local --out results/study-compare-syn
# It first ran with one fine-tuning per final body (finetunes: 1, no start grid); run again into the same root with
# this file, every run's final step was redone alone (the earlier finals kept in results/study-compare-syn/_finals-1/).
name: compare
base: ppo              # PPO, the learner these runs were made with (the shipped sde-ppo controller, its fine-tuning)
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde-ppo
attempts: 2
final:
  iterations: 30
  episodes: 8
  controller: sde-ppo
  finetunes: 4  # each final body fine-tuned 4 times (seeds S, S + 10,000, ...): the row is their mean
grids:
  - name: sde
    kind: train
    budget: 300000
    axes:
      design: [sde]
      terrain: [walk]
      train.seed: [0, 1, 2]
    set:
      train.init: sde-ppo  # SDE continues the start controller and its design policy
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct, fixed]
      terrain: [walk]
      sweep.seed: [0, 1, 2]
  - name: start  # the reference: no search, the start controller's own body through the same final step
    kind: start
    prefix: start-
    axes:
      terrain: [walk]
      train.seed: [0, 1, 2]
