# Ablation: the shipped default (muscle synergies since their 3 M runs; rsl-rl's Gaussian before), fixed lr 3e-4,
# unclipped value loss, on the fixed body.
design: {space: fixed}
sim: {threads: 1}
