# SDE co-design learned by coevo's SAC, the default (also `--config sde`): every key with its default.
# Other configs only state what they change (and may name the config they lay it over: base: ppo).
# Override any key on the command line: coevo basis --set basis.samples=5000
terrain: walk          # walk | rough | hilly | stair

basis:                 # the offline phase (coevo basis)
  samples: 20000       # muscle-length samples recorded
  hold_time: 0.2       # seconds each random excitation a ~ U(0,1) is held
  sample_every: 10     # physics steps between samples (10 = the 100 Hz control rate)
  fall_height: 0.5     # pelvis height (m) below which the body is reset
  keyframe: 0          # start/reset keyframe (0 = standing)
  symmetric: true      # average left/right muscles into 40 groups before PCA
  seed: 0

design:                # the space designs are searched in
  space: spectral      # fixed | direct | spectral
  params: [sigma, nu, kappa]
  k: 5                 # spectral: basis vectors per parameter (latent dim = k * len(params))
  basis: results/basis/basis.npz
  strict: false        # true: a design outside the box is an error; false: clipped and reported

sim:                   # the batched simulation (coevo.sim.MyoLegVecEnv)
  num_envs: 16         # SAC's (SB3's anchors: one gradient step per step of 16 envs); ppo: 64, which amortise the
                       # batch's fixed cost and scale best over threads (coevo bench sim)
  threads: 2           # threads stepping the batch (MuJoCo releases the GIL)
  seed: 0              # env i draws its terrains from seed + i

task:                  # MyoSuite's registered values for the four walking envs
  frame_skip: 10
  max_episode_steps: 1000
  min_height: 0.8
  max_rot: 0.8
  knee_height: 0.61    # terrains only
  hip_period: 100
  target_x_vel: 0.0
  target_y_vel: 1.2
  reset_keyframe: 2
  random_start: false  # MyoSuite's random reset instead of its init (README: From random starts)
  random_terrain_scale: false
  terrain_obs: null    # the terrain observation group (null: on for a mix, off for one terrain)
  scan_points: 8       # height scan: points straight ahead of the pelvis
  scan_spacing: 0.2    # metres between them (the first that far ahead)
  reward:              # dense reward = sum of weight * term
    vel_reward: 5.0    # forward progress
    done: -100.0
    cyclic_hip: -10.0
    ref_rot: 10.0      # balance
    joint_angle_rew: 5.0
    act_mag: 0.0       # effort (logged; MyoSuite weight 0)

train:                 # coevo train: SDE co-design with coevo's SAC (README: Training; --config ppo: rsl-rl's PPO)
  iterations: 500      # iterations of rollout and update, unless env_steps is set
  env_steps: null      # budget in env steps: iterations = ceil(env_steps / (num_envs * steps_per_env))
  steps_per_env: 64    # rollout length per env and iteration (16 envs x 64, then 64 gradient steps; ppo: 64 x 48)
  checkpoint_every: 50
  keep_checkpoints: 3
  seed: 0
  learn_threads: 1     # torch threads in the update; rollout inference uses 1 (README: Training loop)
  experiment: null     # results/<experiment>/<run>/ (null: the method name, e.g. sde)
  algorithm: sac       # sac (coevo's soft actor-critic, train.sac; README: coevo's own SAC) | ppo (rsl-rl's, train.ppo)
  init: null           # start from this controller (a checkpoint, run folder or shipped name)
  network:
    actor_hidden: [256, 256]
    critic_hidden: [256, 256]
    activation: relu             # ppo: elu
    distribution: squashed       # SAC's (tanh, then the muscle sigmoid; train.algorithm sac only); PPO's: synergy
                                 # (ppo's) | gaussian | heteroscedastic | beta | correlated | lattice | sigmoid
    init_noise_std: 1.0          # ppo: 0.5
    noise_std_max: null          # cap on the learned std (gaussian, correlated, sigmoid, synergy; null: none)
    noise_time_correlation: 0.9  # correlated: AR(1) coefficient per control step (0.9: ~10 steps, 0.1 s)
    noise_muscle_correlation: 0.5  # correlated: share of each muscle's noise drawn through shared synergies
    noise_synergies: 8
    noise_latent_dim: 128        # lattice: size of the actor's latent the noise is drawn in
    muscle_groups: 40            # synergy: groups of muscles whose lengths move together (half per leg)
    muscle_residual: 0.0         # synergy: bound of each muscle's offset from its group, std of its own noise
    beta_init_mean: null         # beta: the mean excitation every muscle starts at (null: rsl-rl's, ~0.5)
    obs_normalization: true
  ppo:                 # train.algorithm ppo (coevo/configs/ppo.yaml)
    learning_rate: 0.0003
    schedule: fixed    # fixed | adaptive (fell to its 1e-5 floor within the first iterations here) | linear (to 0)
    desired_kl: 0.01
    epochs: 5
    mini_batches: 4
    clip: 0.2
    gamma: 0.99
    lam: 0.95
    entropy_coef: 0.005
    value_loss_coef: 1.0
    clip_value_loss: false # rsl-rl's clipped value loss moves a value by at most `clip` per update: too slow here
    max_grad_norm: 1.0
    reward_scale: 1.0  # PPO learns from rewards times this; reported returns stay the task's
  sac:                 # train.algorithm sac: SB3's SAC defaults (the anchors' learner)
    learning_rate: 0.0003  # Adam, for the actor, both critics and the entropy coefficient
    buffer_size: 1000000   # transitions
    batch_size: 256
    updates_per_step: 1.0  # gradient steps per step of all envs (16 envs: one per 16 transitions)
    gamma: 0.99
    tau: 0.005             # Polyak rate of the target critics
    init_entropy_coef: 1.0 # alpha at the start, then tuned to target_entropy
    target_entropy: null   # null: minus the number of actions (-80)
    learning_starts: 1000  # transitions in the buffer before the first gradient step
    keep_replay: true      # replay.pt beside each checkpoint (~2.9 GB at 1e6), so --resume goes on with it
  symmetry:            # rsl-rl's symmetry extension with the MyoLeg mirror (coevo.sim.mirror)
    augmentation: false  # mirrored copies of every mini-batch (doubles the update)
    mirror_loss: 0.0   # weight of the mirror loss (0 = off)
  design_policy:       # pi_theta(z | s0), one decision per episode
    distribution: tanh   # tanh | clipped: how a Gaussian sample reaches the latent box (README: Training)
    hidden: [64, 64]
    init_std: null     # latent units; null: each evolved multiplier moves 0.106 RMS (0.3 here; README)
    min_std: 0.02
    learning_rate: 0.0003
    epochs: 4
    clip: 0.2
    entropy_coef: 0.0
    buffer: 256        # finished episodes kept
    max_age: 20        # iterations before an episode is dropped
    min_episodes: 16
    baseline_decay: 0.95
  assist:              # a curriculum, off by default: balance forces on the pelvis that fade out (coevo.sim.assist)
    strength: 0.0      # share of the gains below at the start (0 = off)
    until: 0.5         # share of the run's iterations after which it is gone (linear fade)
    lateral_stiffness: 1000.0  # N/m towards the pelvis's starting line (world x)
    lateral_damping: 200.0     # N s/m
    upright_stiffness: 500.0   # N m/rad turning the trunk upright (roll, pitch)
    upright_damping: 50.0      # N m s/rad

sweep:                 # coevo sweep / make sweep: CMA-ES over z, candidates fine-tune a shared controller
  generations: 40      # unless env_steps is set (26 min on 2 cores from the shipped sde, measured: README)
  env_steps: null      # budget over all candidates (fine-tuning and evaluation)
  population: 8
  sigma0: null         # latent units (null: each evolved multiplier moves 0.106 RMS; 0.3 in the spectral default)
  seed: 0
  start: null          # initial mean: design JSON with z, or a train run/checkpoint (null: the controller's design)
  controller: null     # shared controller: a coevo train checkpoint or run folder (null: the shipped one if it fits)
  pretrain_iterations: 300  # without a controller: train this config first for this many iterations (0: random)
  finetune_iterations: 0  # PPO iterations per candidate (0: scored as it is, SAC's controller; ppo: 5)
  finetune_lr: 0.0001  # the same for every candidate of a generation (README: Sweep inner loop)
  finetune_optimizer: carried  # fresh | carried: Adam's moments travel with the shared controller's weights
  finetune_warmup: 0   # iterations of linear learning-rate warm-up
  finetune_critic_iterations: 2  # critic-only iterations first (the actor frozen)
  finetune_std: learned  # learned | frozen: the exploration noise while fine-tuning
  finetune_kl: null    # KL-bounded step: rsl-rl's adaptive schedule with this desired KL
  eval_episodes: null   # null: 8; 1 where every episode is the same (eval_policy mean on walk, hilly, stair)
  eval_seeds: generation  # generation | fixed: the evaluation's seeds drawn anew each generation, or the same
  eval_policy: sampled # sampled | mean | expected: what a candidate's evaluation runs (README: Evaluation noise)
  update: checked      # frozen | best | mean | weighted | checked (README: the sweep's inner loop)
  check_bodies: null   # checked: the generation's best bodies the incumbent and the best candidate are compared on (null: all)
  check_own_body: true # checked: the best candidate's own body (its fitness, the one it was picked for) counts in the check
  check_seeds: fitness # fitness | fresh: the starts the check compares the two controllers from
  audit_update: false  # also score the controller before each change on the next bodies (return_previous)
  workers: 2
  worker_cpus: 1
  worker_envs: 16
  attempts: 2
  experiment: null     # results/<experiment>/<run>/ (null: sweep-<method>)
