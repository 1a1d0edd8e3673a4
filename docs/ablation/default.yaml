# Ablation: the shipped default (Gaussian noise, fixed lr 3e-4, unclipped value loss) on the fixed body.
design: {space: fixed}
sim: {threads: 1}
