# coevo's soft actor-critic for the controller (coevo/rl/sac.py), with SB3's SAC settings, the learner of the
# published anchors on walk: 16 envs, one gradient step of 256 transitions per step of them, a replay buffer of 1e6,
# learning rate 3e-4, tau 0.005, the entropy coefficient tuned from 1; actor and critics of 256 x 256 ReLU units; the
# observations normalised. The policy is a state-dependent Gaussian through tanh and MyoSuite's muscle sigmoid, as
# SAC acted in the anchors' MyoSuite. The design (SDE's design policy, or --set design.space=fixed) as by default.
sim:
  num_envs: 16
train:
  algorithm: sac
  steps_per_env: 64
  network:
    distribution: squashed
    activation: relu
    init_noise_std: 1.0
