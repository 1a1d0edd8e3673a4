# The comparison from a walking controller: the shipped sde-sac (SAC's walk distilled into coevo's actor) is every
# entrant's start, with the walking config's inner loop (no fine-tuning; a body's fitness is sde-sac's policy sampled
# over 8 episodes). Walk, 3 seeds, 300 k env steps per run:
#   kl-sde-*     SDE's design policy: coevo train continues sde-sac and its design policy (PPO, KL-adaptive rate)
#   cma-sde-*    CMA-ES over the spectral latent, from sde-sac's design policy's mean body
#   cma-direct-* CMA-ES over the 240 per-muscle parameters, from the same body (encoded exactly)
#   start-*      no search: sde-sac's own body through the same final step
# Every final body is then scored by sde-sac as it is (final.iterations 0), its policy sampled over 32 episodes from
# starts no sweep used. coevo study docs/report/compare-walking/study-walk.yaml --local --out results/study-walking
name: compare-walking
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
      terrain: [walk]
      train.seed: [0, 1, 2]
    set:
      train.init: sde-sac  # SDE continues the start controller and its design policy
      # At the default fixed rate (3e-4) PPO's update diverged from sde-sac after 21,504 env steps (LearnerDiverged,
      # 2 attempts of each seed; seeds 0 and 1 tried, this study's first version): rsl-rl's KL-adaptive rate instead.
      train.ppo.schedule: adaptive
  - name: cma
    kind: sweep
    prefix: cma-
    budget: 300000
    axes:
      design: [sde, direct]
      terrain: [walk]
      sweep.seed: [0, 1, 2]
  - name: start  # the reference: no search, the start controller's own body through the same final step
    kind: start
    prefix: start-
    axes:
      terrain: [walk]
      train.seed: [0, 1, 2]
