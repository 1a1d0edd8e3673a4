# A smoke test of the study machinery: four tiny training runs and one tiny sweep, ~2 minutes on 2 cores.
#   coevo study debug --local
base: debug            # coevo/configs/debug.yaml: 8 envs, small networks, 100-step episodes
set:
  sim.threads: 1
  train.learn_threads: 1
  train.checkpoint_every: 5
kind: train
budget: 2560           # env steps per training run: 20 iterations of 8 envs x 16 steps
attempts: 2
grid:
  design: [sde, fixed]
  train.seed: [0, 1]
runs:
  - name: sweep-sde
    kind: sweep
    design: sde        # debug.yaml's sweep: 2 generations of 4 candidates on 2 workers
