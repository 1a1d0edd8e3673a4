# The comparison from a walking controller, on rough terrain: the shipped sde-sac (SAC's flat walk distilled into
# coevo's actor; on rough it walks 274 steps on average before it falls) is every entrant's start, with the walking
# config's inner loop (no fine-tuning; a body's fitness is sde-sac's policy sampled over 8 episodes). Rough, 3 seeds,
# 300 k env steps per run:
#   kl-sde-*     SDE's design policy: coevo train continues sde-sac and its design policy (PPO, KL-adaptive rate)
#   cma-sde-*    CMA-ES over the spectral latent, from sde-sac's design policy's mean body
#   cma-direct-* CMA-ES over the 240 per-muscle parameters, from the same body (encoded exactly)
#   start-*      no search: sde-sac's own body through the same final step
# Every final body is then scored by sde-sac as it is (final.iterations 0), its policy sampled over 32 episodes from
# starts no sweep used. coevo study docs/report/compare-rough/study-rough.yaml --local --out results/study-rough
name: compare-rough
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
  - name: sde
    kind: train
    prefix: kl-
    budget: 300000
    axes:
      design: [sde]
      terrain: [rough]
      train.seed: [0, 1, 2]
    set:
      train.init: sde-sac  # SDE continues the start controller and its design policy
      # On walk, at the default fixed rate (3e-4), PPO's update diverged from sde-sac after 21,504 env steps
      # (LearnerDiverged, 2 attempts of each seed, study-walk.yaml's first version), and rsl-rl's KL-adaptive rate,
      # which starts at the rate stored with sde-sac (3e-4) and fell to its floor (1e-5), kept the walk. On rough that
      # start overflowed in the first update (LearnerDiverged after 3,072 env steps, seed 0, both attempts, this
      # file's first version): the floor, fixed, from the start.
      train.ppo.schedule: fixed
      train.ppo.learning_rate: 1.0e-5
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
