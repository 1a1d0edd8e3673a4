# One body for every ground (issue "Beyond the paper"): CMA-ES over the spectral latent on the four-terrain mix
# (a candidate's fitness is its mean return over the mix) against each single terrain's own sweep, 3 seeds, all from
# the shipped sde-ppo controller (it reads no terrain group, so the group stays off). Then every sweep's best body gets
# the same 30 fine-tuning iterations on the mix from that controller and 16 evaluation episodes (4 per terrain),
# into the root's finals table (return_walk ... return_stair): the body x terrain matrix.
# 15 sweeps of 300 k env steps (+ the finals): about 2.5 hours on 2 cores. coevo study universal
# The references: coevo final sde-ppo (its own design) and coevo final unmodified with the same --set and budget.
name: universal
base: ppo              # PPO, the learner these runs were made with (the shipped sde-ppo controller, its fine-tuning)
set:
  sim.threads: 1
  train.learn_threads: 1
  sweep.controller: sde-ppo
  task.terrain_obs: false
kind: sweep
budget: 300000
attempts: 2
final:
  iterations: 30
  episodes: 16
  controller: sde-ppo
  terrain: walk:1+rough:1+hilly:1+stair:1
grids:
  - name: universal
    prefix: universal-
    axes:
      sweep.seed: [0, 1, 2]
    set:
      terrain: walk:1+rough:1+hilly:1+stair:1
  - name: single
    axes:
      terrain: [walk, rough, hilly, stair]
      sweep.seed: [0, 1, 2]
