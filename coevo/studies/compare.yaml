# Do the design searches find better bodies, at equal budgets? Four entrants, each given the same env steps from the
# same walking controller (the shipped sde-ppo one, 3 M env steps of SDE on walk), on walk and stair, 3 seeds:
#   sde-*        SDE's design policy: coevo train continues that controller and its design policy (train.init)
#   cma-sde-*    CMA-ES over the spectral latent (coevo sweep, starting at the design policy's mean body)
#   cma-direct-* CMA-ES over the 240 per-muscle parameters (starting at the same body, encoded exactly)
#   cma-fixed-*  the unmodified body, the sweep's inner loop with no search (the same controller training)
#   start-*      no search: the start controller's own body, the reference every search must beat
# Then every run's final body gets the same fresh fine-tuning from the same start controller and 8 evaluation
# episodes (final:), into the root's finals table; coevo report ROOT compares them.
# 24 runs of 300 k env steps, 7.2 M, then every run's final step (4 fine-tunings, ~105 k env steps) and the 6 start
# runs (their final step alone): about 3 h 10 min on 2 cores (walk's 12 searches took 63 min, stair's 15 final steps
# 35 min). coevo study compare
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
