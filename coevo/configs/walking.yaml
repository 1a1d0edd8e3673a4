# From the walking controller sde-sac (SAC's walk distilled into coevo's actor, README "A walking coevo controller"),
# whose networks these are. The sweep picks it as its shared controller, with the inner loop measured for it (README
# "The sweep's inner loop: From a walking controller"): no fine-tuning, since 5 PPO iterations of 16 envs cost a
# walking controller ~4,000 per body at the default rate and gain nothing at lower ones, and a fitness that is the
# policy sampled with its noise over 8 episodes, since its deterministic walk flips between walking and falling under
# weight changes of 1e-4. make sweep CONFIG=walking. coevo train --config walking continues sde-sac and its design
# policy (SDE co-design) at rsl-rl's KL-adaptive rate: at the fixed 3e-4 PPO's update diverges within 7 iterations,
# at the adaptive one (which sits at its floor, 1e-5) it still walks after 300 k env steps (README, the comparison).
base: ppo              # PPO's rollouts (64 envs x 48 steps), as the networks were distilled for
train:
  init: sde-sac
  network:
    distribution: sigmoid
    activation: relu
    init_noise_std: 0.1
  ppo:
    schedule: adaptive
sweep:
  finetune_iterations: 0
  eval_policy: sampled
  eval_episodes: 8
