# The comparison from the default's controller: the shipped sde (SAC, 3 M env steps of SDE on walk) is every
# entrant's start, with the default sweep's inner loop (no fine-tuning; a body's fitness is sde's policy sampled over
# 8 episodes). Rough, 3 seeds, 300 k env steps per run:
#   sde-*        SDE's design policy: coevo train continues sde and its design policy (SAC, an empty buffer)
#   cma-sde-*    CMA-ES over the spectral latent, from sde's design policy's mean body
#   cma-direct-* CMA-ES over the 240 per-muscle parameters, from the same body (encoded exactly)
#   start-*      no search: sde's own body through the same final step
# Every final body is then scored by sde as it is (final.iterations 0), its policy sampled over 32 episodes from
# starts no run used. coevo study docs/report/compare-sac-rough/study-rough.yaml --local --out results/study-compare-sac-rough
name: compare-sac-rough
base: default
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
  sweep.controller: sde
  sweep.workers: 1
attempts: 2
final:
  iterations: 0
  episodes: 32
  controller: sde
grids:
  - name: sde
    kind: train
    budget: 300000
    axes:
      design: [sde]
      terrain: [rough]
      train.seed: [0, 1, 2]
    set:
      train.init: sde  # SDE continues the start controller and its design policy
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct]
      terrain: [rough]
      sweep.seed: [0, 1, 2]
  - name: start  # the reference: no search, the start controller's own body through the same final step
    kind: start
    prefix: start-
    axes:
      terrain: [rough]
      train.seed: [0, 1, 2]
