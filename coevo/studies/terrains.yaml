# Adaptive bodies against specialists at equal total env steps: one SDE run over the four-terrain mix (its design
# policy and controller see the terrain group) against four single-terrain SDE runs with a quarter of its budget
# each. 5 runs, 2 M env steps: about 30 minutes on 2 cores with PPO (base: ppo), ~3.3x that with the default's SAC
# (estimated from coevo bench learn). coevo study terrains
# Then: coevo eval <root>/mixed --design policy --terrain walk+rough+hilly+stair --episodes 32 (8 per terrain),
# coevo eval <root>/<terrain> --design policy --terrain <terrain> --episodes 8, and coevo report <root>.
name: terrains
base: default
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 25
kind: train
attempts: 2
grids:
  - name: specialists
    budget: 250000
    axes:
      terrain: [walk, rough, hilly, stair]
runs:
  - name: mixed
    budget: 1000000
    set:
      terrain: walk:1+rough:1+hilly:1+stair:1
