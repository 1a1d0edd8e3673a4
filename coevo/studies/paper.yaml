# The SDE paper's experiments in one study (coevo study paper, make paper): Figure 3 (three methods on four
# terrains), the triad ablation (Figures 4-5), the symmetry ablation (Figure 6) and the k ablation, 3 seeds each,
# 3 M env steps per run (the budget of the walking anchors in DESIGN.md). 60 runs, 180 M env steps.
base: default
set:
  sim.threads: 1       # one CPU per run: a cluster packs runs by CPUs (one sim thread is the most steps per CPU)
  train.learn_threads: 1
  train.checkpoint_every: 50
kind: train
budget: 3000000
attempts: 2
grids:
  - name: figure3
    axes:
      design: [sde, fixed, direct]
      terrain: [walk, rough, hilly, stair]
      train.seed: [0, 1, 2]
  - name: triad        # against figure3's sde on walk
    axes:
      design: [sigma_only, nu_only, kappa_only]
      terrain: [walk]
      train.seed: [0, 1, 2]
  - name: symmetry     # SDE-asym against figure3's sde on walk and rough
    axes:
      design: [no_symmetry]
      terrain: [walk, rough]
      train.seed: [0, 1, 2]
  - name: k            # k = 5 is figure3's sde on walk
    axes:
      design.k: [3, 7, 9]
      terrain: [walk]
      train.seed: [0, 1, 2]
