# Ablation: the shipped default (correlated noise, fixed lr 3e-4, unclipped value loss) on the fixed body.
design: {space: fixed}
sim: {threads: 1}
