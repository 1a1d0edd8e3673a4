# Ablation: the PPO default (muscle synergies since their 3 M runs; rsl-rl's Gaussian before), fixed lr 3e-4,
# unclipped value loss, on the fixed body.
base: ppo  # PPO's ablation (coevo/configs/ppo.yaml), measured when PPO was the default learner
design: {space: fixed}
sim: {threads: 1}
