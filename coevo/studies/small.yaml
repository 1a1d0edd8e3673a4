# A real small study for one 2-core machine: sde, fixed and direct on walk and stair, 2 seeds each, 200 k env steps
# per run (12 runs, 2.4 M env steps: about 40 minutes on 2 cores with PPO, base: ppo; the default's SAC takes ~3.3x
# PPO's wall time per env step, about 2 h 10 min, estimated from coevo bench learn). coevo study small
base: default
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
kind: train
budget: 200000
attempts: 2
grid:
  design: [sde, fixed, direct]
  terrain: [walk, stair]
  train.seed: [0, 1]
