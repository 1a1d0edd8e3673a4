# coevo's soft actor-critic (coevo/rl/sac.py), the default's learner, stated as a layer (--config ppo+sac is SAC).
# SB3's SAC settings, the learner of the published anchors on walk: 16 envs, one gradient step of 256 transitions
# per step of them, a replay buffer of 1e6, learning rate 3e-4, tau 0.005, the entropy coefficient tuned from 1;
# actor and critics of 256 x 256 ReLU units; the observations normalised. The policy is a state-dependent Gaussian
# through tanh and MyoSuite's muscle sigmoid, as SAC acted in the anchors' MyoSuite. A SAC controller is scored in a
# sweep as it is, its policy sampled over 8 episodes (README: Evaluation noise).
sim:
  num_envs: 16
train:
  algorithm: sac
  steps_per_env: 64
  network:
    distribution: squashed
    activation: relu
    init_noise_std: 1.0
sweep:
  finetune_iterations: 0
  eval_policy: sampled
