# The sweep from a walking controller: the shipped sde-sac (SAC's walk distilled into coevo's actor, README "A walking
# coevo controller"), which these networks make the sweep pick, with the inner loop measured for it (README "The
# sweep's inner loop: from a walking controller"): no fine-tuning, since 5 PPO iterations of 16 envs cost a walking
# controller ~4,000 per body at the default rate and gain nothing at lower ones, and a fitness that is the policy
# sampled with its noise over 8 episodes, since its deterministic walk flips between walking and falling under
# weight changes of 1e-4. make sweep CONFIG=walking. Not a training config: PPO from these networks does not walk.
train:
  network:
    distribution: sigmoid
    activation: relu
    init_noise_std: 0.1
sweep:
  finetune_iterations: 0
  eval_policy: sampled
  eval_episodes: 8
