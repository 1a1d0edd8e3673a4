"""The experiment config: one typed schema for every command, loaded from YAML and validated up front."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, get_args

from coevo.config import ConfigError, flatten, from_dict, load_config, option, read_tree, section, to_dict
from coevo.errors import InputError
from coevo.morphology.spaces import DesignConfig
from coevo.morphology.spectral import BasisConfig
from coevo.sim.assist import AssistConfig
from coevo.sim.batch import SimConfig
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import parse_terrain, terrain_group, terrain_spec, varies_per_reset

if TYPE_CHECKING:  # the VecEnv pulls in torch and rsl-rl: only make_env needs it
    from coevo.sim.vecenv import MyoLegVecEnv


# -- the train section (coevo train): plain data here, so the RL layer above reads it and nothing points up --


@dataclass(frozen=True)
class NetworkConfig:
    """The control policy π_φ(a | s, Θ) and its critic: rsl-rl MLPs over the ``policy`` and ``design`` groups."""

    actor_hidden: tuple[int, ...] = option((256, 256), "actor hidden layer sizes", ge=1)
    critic_hidden: tuple[int, ...] = option((256, 256), "critic hidden layer sizes", ge=1)
    activation: str = option("relu", "hidden activation", choices=("elu", "relu", "tanh", "selu", "lrelu"))
    distribution: Literal[
        "gaussian", "heteroscedastic", "beta", "correlated", "lattice", "sigmoid", "synergy", "squashed"
    ] = option(
        "squashed",
        "action distribution: gaussian (state-independent std), heteroscedastic (state-dependent std), beta "
        "(samples inside [0, 1], never clipped), correlated (Gaussian noise correlated across muscles and in time "
        "through random synergies), lattice (noise in the actor's latent, mapped to the muscles by its last "
        "layer), sigmoid (a Gaussian pre-activation through MyoSuite's legacy muscle sigmoid, never clipped), "
        "synergy (one Gaussian excitation per group of muscles whose lengths move together, as DynSyn), squashed "
        "(SAC's policy: a state-dependent Gaussian through tanh, then the muscle sigmoid; train.algorithm sac)",
    )
    init_noise_std: float = option(1.0, "initial std of the excitation noise (every distribution but beta)", gt=0)
    noise_std_max: float | None = option(
        None,
        "cap on the learned excitation noise std (gaussian, correlated, synergy, sigmoid: of the pre-activation; "
        "rsl-rl's std_range): the entropy bonus otherwise grows it past 1 on excitations that live in [0, 1] "
        "(null: no cap)",
        gt=0,
    )
    noise_time_correlation: float = option(
        0.9,
        "correlated, lattice: AR(1) coefficient of the noise from one control step to the next (0 = white)",
        ge=0,
        lt=1,
    )
    noise_muscle_correlation: float = option(
        0.5,
        "correlated, lattice: share of each muscle's (initial) noise variance drawn through the shared synergies "
        "(correlated) or the actor's latent (lattice, below 1)",
        ge=0,
        le=1,
    )
    noise_synergies: int = option(8, "correlated: number of random synergies the shared noise is drawn in", ge=1)
    muscle_groups: int = option(
        40,
        "synergy: number of muscle groups the policy acts in (even: half per leg, mirrored; 80 = one per muscle)",
        ge=2,
        le=80,
    )
    muscle_residual: float = option(
        0.0,
        "synergy: how far each muscle may leave its group's excitation, the bound of its own mean offset and the std "
        "of its own noise (0: every muscle gets its group's excitation)",
        ge=0,
        le=0.5,
    )
    noise_latent_dim: int = option(128, "lattice: size of the actor's latent the noise is drawn in", ge=1)
    beta_init_mean: float | None = option(
        None,
        "beta: the mean excitation every muscle starts at (its alpha near 1, the widest unimodal Beta of that "
        "mean; null: rsl-rl's start, about 0.5 for every muscle)",
        gt=0,
        lt=1,
    )
    obs_normalization: bool = option(True, "running mean/std normalisation of the observations (actor and critic)")

    def validate(self, prefix: str = "") -> None:
        """Cross-field checks."""
        if self.noise_std_max is not None and self.distribution not in ("gaussian", "correlated", "sigmoid", "synergy"):
            raise ConfigError(
                f"config key '{prefix}.noise_std_max': a cap on the std of gaussian, correlated, sigmoid or synergy "
                f"noise, not of {self.distribution}"
            )
        if self.beta_init_mean is not None and self.distribution != "beta":
            raise ConfigError(
                f"config key '{prefix}.beta_init_mean': the start of a beta distribution, not of {self.distribution}"
            )
        if self.muscle_groups % 2:
            raise ConfigError(
                f"config key '{prefix}.muscle_groups': half the groups are on each leg (mirrored), so an even number, "
                f"got {self.muscle_groups}"
            )
        if self.muscle_residual > 0 and self.distribution != "synergy":
            raise ConfigError(
                f"config key '{prefix}.muscle_residual': a muscle's departure from its synergy group, not a lever of "
                f"{self.distribution}"
            )
        if self.distribution == "lattice" and self.noise_muscle_correlation >= 1:
            raise ConfigError(
                f"config key '{prefix}.noise_muscle_correlation': lattice keeps some per-muscle noise, so below 1, "
                f"got {self.noise_muscle_correlation}"
            )
        if self.noise_std_max is not None and self.init_noise_std > self.noise_std_max:
            raise ConfigError(
                f"config key '{prefix}.noise_std_max': {self.noise_std_max} is below "
                f"init_noise_std {self.init_noise_std}"
            )


@dataclass(frozen=True)
class PPOConfig:
    """rsl-rl PPO for the control actions (GAE, clipped surrogate), unchanged."""

    learning_rate: float = option(3e-4, "Adam learning rate (start value for the adaptive and linear schedules)", gt=0)
    schedule: Literal["adaptive", "fixed", "linear"] = option(
        "fixed", "fixed, adaptive (KL-driven) or linear (learning_rate falling to 0 over the run's iterations)"
    )
    desired_kl: float = option(0.01, "target KL of the adaptive schedule", gt=0)
    epochs: int = option(5, "learning epochs per iteration", ge=1)
    mini_batches: int = option(4, "mini-batches per epoch", ge=1)
    clip: float = option(0.2, "surrogate clip range", gt=0)
    gamma: float = option(0.99, "discount factor", gt=0, le=1)
    lam: float = option(0.95, "GAE lambda", ge=0, le=1)
    entropy_coef: float = option(0.005, "entropy bonus", ge=0)
    value_loss_coef: float = option(1.0, "value loss weight", ge=0)
    clip_value_loss: bool = option(
        False, "rsl-rl's clipped value loss: each update moves a state's value by at most `clip` (returns are ~100s)"
    )
    max_grad_norm: float = option(1.0, "gradient norm clip", gt=0)
    reward_scale: float = option(
        1.0, "the learner's rewards are the task's times this (critic targets near 1; reported returns unscaled)", gt=0
    )

    def rate_at(self, iteration: int, total: int) -> float | None:
        """The learning rate of ``iteration`` (0-based) of a run of ``total`` when the schedule sets it, else None.

        Linear: ``learning_rate`` × (1 − iteration / total), so the last iteration still learns (at 1/total).
        """
        if self.schedule != "linear":
            return None
        return self.learning_rate * (1.0 - iteration / total)


@dataclass(frozen=True)
class SACConfig:
    """coevo's soft actor-critic for the control actions (``train.algorithm: sac``, :mod:`coevo.rl.sac`).

    The defaults are Stable-Baselines3's SAC, the learner of the published anchors on walk (README, "coevo's own SAC").
    """

    learning_rate: float = option(3e-4, "Adam learning rate of the actor, the two critics and the entropy coefficient",
                                  gt=0)  # fmt: skip
    buffer_size: int = option(1_000_000, "replay buffer capacity in transitions (the oldest are overwritten)", ge=1)
    batch_size: int = option(256, "transitions per gradient step", ge=1)
    updates_per_step: float = option(
        1.0, "gradient steps per step of all envs (SB3's train_freq 1, gradient_steps 1: one per 16 transitions)", gt=0
    )
    gamma: float = option(0.99, "discount factor", gt=0, le=1)
    tau: float = option(0.005, "Polyak rate of the target critics", gt=0, le=1)
    init_entropy_coef: float = option(1.0, "entropy coefficient α at the start (then tuned to target_entropy)", gt=0)
    target_entropy: float | None = option(None, "entropy α is tuned to (null: minus the number of actions)")
    learning_starts: int = option(1000, "transitions in the buffer before the first gradient step", ge=1)
    keep_replay: bool = option(
        True, "write the replay buffer beside each checkpoint (replay.pt, up to ~2.9 GB at 1e6), so --resume keeps it"
    )


@dataclass(frozen=True)
class SymmetryConfig:
    """rsl-rl's symmetry extension with coevo's MyoLeg mirror (:mod:`coevo.sim.mirror`): left and right swapped."""

    augmentation: bool = option(False, "append every mini-batch's mirrored samples to it (doubles the update's work)")
    mirror_loss: float = option(0.0, "weight of the loss between π(mirror(s)) and mirror(π(s)) (0 = off)", ge=0)

    @property
    def enabled(self) -> bool:
        """Whether the extension takes part in learning."""
        return self.augmentation or self.mirror_loss > 0


@dataclass(frozen=True)
class DesignPolicyConfig:
    """The design policy π_θ(z | s0): a Gaussian over the latent, one decision per episode (see README)."""

    distribution: Literal["tanh", "clipped"] = option(
        "tanh", "how a Gaussian sample reaches the latent box: tanh-squashed onto it, or clipped at its walls"
    )
    hidden: tuple[int, ...] = option((64, 64), "hidden layer sizes of the mean MLP", ge=1)
    init_std: float | None = option(
        None,
        "initial std of every latent coordinate, in latent units at the start design (null: the step that changes "
        "each evolved multiplier by 0.106 RMS, as sweep.sigma0's null; 0.3 in the spectral default)",
        gt=0,
    )
    min_std: float = option(0.02, "floor of the std (keeps exploring)", gt=0)
    learning_rate: float = option(3e-4, "Adam learning rate", gt=0)
    epochs: int = option(4, "gradient steps per iteration over the episode buffer", ge=1)
    clip: float = option(0.2, "PPO clip range of the design ratio", gt=0)
    entropy_coef: float = option(0.0, "entropy bonus", ge=0)
    buffer: int = option(256, "finished episodes kept for the update (newest first)", ge=1)
    max_age: int = option(20, "episodes older than this many iterations are dropped", ge=1)
    min_episodes: int = option(16, "no design update until the buffer holds this many episodes", ge=1)
    baseline_decay: float = option(
        0.95, "running-mean baseline: weight of the old mean per finished episode", ge=0, lt=1
    )


@dataclass(frozen=True)
class TrainConfig:
    """How ``coevo train`` runs: budget, rollout, checkpoints, seed, networks, learner (SAC or PPO), design policy."""

    iterations: int = option(500, "iterations of rollout and update (ignored when env_steps is set)", ge=1)
    env_steps: int | None = option(
        None, "budget in env steps; sets iterations = ceil(env_steps / (envs * steps))", ge=1
    )
    steps_per_env: int = option(64, "control steps each env collects per iteration", ge=1)
    checkpoint_every: int = option(50, "iterations between checkpoints (one is also written at the end)", ge=1)
    keep_checkpoints: int = option(3, "newest checkpoints kept in the run folder", ge=1)
    seed: int = option(0, "torch seed (policy noise, design samples, mini-batches)", ge=0)
    learn_threads: int = option(
        1, "torch threads in the update (2 pays only with OMP_WAIT_POLICY=ACTIVE on a machine of its own)", ge=1
    )
    experiment: str | None = option(None, "results/<experiment>/<run>/ (default: the method name)")
    algorithm: Literal["ppo", "sac"] = option(
        "sac",
        "the control learner: rsl-rl's PPO, or coevo's soft actor-critic (train.sac; network.distribution squashed)",
    )
    init: str | None = option(
        None,
        "a new run starts from this controller (a checkpoint, run folder or shipped name): actor, critic, their "
        "normalisers and optimiser, and the design policy; its iteration and env-step counters start at 0",
    )
    network: NetworkConfig = section(NetworkConfig)
    ppo: PPOConfig = section(PPOConfig)
    sac: SACConfig = section(SACConfig)
    symmetry: SymmetryConfig = section(SymmetryConfig)
    design_policy: DesignPolicyConfig = section(DesignPolicyConfig)
    assist: AssistConfig = section(AssistConfig)

    def validate(self, prefix: str = "") -> None:
        """Cross-field checks."""
        if self.experiment is not None and (not self.experiment or "/" in self.experiment):
            raise ConfigError(f"config key '{prefix}.experiment': a folder name without '/', got {self.experiment!r}")
        sac, squashed = self.algorithm == "sac", self.network.distribution == "squashed"
        if sac != squashed:
            raise ConfigError(
                f"config key '{prefix}.network.distribution': SAC acts through the squashed distribution and only SAC "
                f"does (train.algorithm {self.algorithm}, network.distribution {self.network.distribution})"
            )
        if sac and self.symmetry.mirror_loss > 0:
            raise ConfigError(
                f"config key '{prefix}.symmetry.mirror_loss': the mirror loss is rsl-rl's, PPO's; SAC takes "
                f"symmetry.augmentation (each batch followed by its mirror)"
            )

    def total_iterations(self, num_envs: int) -> int:
        """Iterations the budget allows: ``iterations``, or ``env_steps`` worth of rollouts."""
        if self.env_steps is None:
            return self.iterations
        per = num_envs * self.steps_per_env
        return max(1, -(-self.env_steps // per))


#: How an evaluation's controller acts: its mean (the MLP's output, which the env clips), a draw with its noise as
#: PPO's rollouts act, or the excitation the noisy policy applies on average (deterministic;
#: :func:`coevo.rl.exploration.expected_excitation`).
EvalPolicy = Literal["mean", "sampled", "expected"]
POLICIES: tuple[str, ...] = get_args(EvalPolicy)
#: The policies that act without noise: what MyoSuite's own env and a rendered rollout run.
DETERMINISTIC_POLICIES: tuple[str, ...] = ("mean", "expected")
#: A sweep's final body (``coevo final --body``, a study's ``final.body``): the highest fitness it saw
#: (``best_design.json``) or CMA-ES's distribution mean after its last generation (``mean_design.json``).
SWEEP_BODIES: tuple[str, ...] = ("best", "mean")
#: The default of the two: on walk from random starts the mean was +3 % on CMA-ES spectral's bodies (within the
#: fine-tuning's noise) and -37 % on CMA-ES direct's, whose mean drifts in 240 dimensions (README).
DEFAULT_BODY = "best"


def body_tag(body: object) -> str | None:
    """The name a final body other than the default goes by in labels (``mean``); None for the default or none."""
    return None if body in ("", None, DEFAULT_BODY) or body != body else str(body)  # body != body: a NaN cell


@dataclass(frozen=True)
class SweepConfig:
    """``coevo sweep``: CMA-ES over the design space's latent, candidates fine-tuning a shared controller."""

    generations: int = option(40, "CMA-ES generations (ignored when env_steps is set)", ge=1)
    env_steps: int | None = option(None, "budget in env steps over all candidates; sets generations", ge=1)
    population: int = option(8, "candidates per generation", ge=2)
    sigma0: float | None = option(
        None,
        "initial CMA-ES step size in latent units (null: the step that changes each evolved multiplier by 0.106 RMS, "
        "as 0.3 does in the spectral default; 0.106 in the direct space)",
        gt=0,
    )
    seed: int = option(0, "CMA-ES seed; evaluation seeds are derived per generation", ge=0)
    start: str | None = option(
        None,
        "initial mean: a design JSON with 'z' or a train run/checkpoint (null: the shared controller's design policy "
        "mean when it has one over this space, else z = 0)",
    )
    controller: str | None = option(
        None,
        "shared controller: a coevo train checkpoint or run folder (null: the shipped controller of the method when "
        "it fits the sweep's space, observation layout, basis and networks, else pretrain_iterations of this config)",
    )
    pretrain_iterations: int = option(
        300, "without a controller: coevo train iterations of this config first (0: random weights)", ge=0
    )
    finetune_iterations: int = option(
        0, "PPO iterations each candidate fine-tunes the shared controller (0: scored as it is; SAC's: 0 only)", ge=0
    )
    finetune_lr: float = option(1e-4, "learning rate of the fine-tuning (the same for every candidate)", gt=0)
    finetune_optimizer: Literal["fresh", "carried"] = option(
        "carried", "Adam's moments: fresh per candidate, or carried with the shared controller's weights"
    )
    finetune_warmup: int = option(0, "iterations over which the learning rate rises linearly to finetune_lr", ge=0)
    finetune_critic_iterations: int = option(
        2, "critic-only PPO iterations before the fine-tuning (the actor frozen; extra env steps)", ge=0
    )
    finetune_std: Literal["learned", "frozen"] = option(
        "learned", "the exploration noise while fine-tuning: learned on, or frozen at the controller's own values"
    )
    finetune_kl: float | None = option(
        None, "KL-bounded step: rsl-rl's adaptive schedule with this desired KL (null: a fixed rate)", gt=0
    )
    eval_episodes: int | None = option(
        None,
        "evaluation episodes per candidate, seeds fixed per generation (null: 1 where every episode is the same — "
        "the policy's mean on a fixed ground and start: walk, hilly, stair — else 8)",
        ge=1,
    )
    eval_seeds: Literal["generation", "fixed"] = option(
        "generation",
        "the evaluation episodes' seeds (their starts and grounds): drawn anew each generation, or the same in every "
        "generation (common random numbers: generation means differ by their controller and bodies only)",
    )
    eval_policy: EvalPolicy = option(
        "sampled",
        "what a candidate's evaluation runs: sampled, the policy as it was trained, its exploration noise drawn from "
        "the generation's seed; mean, the policy's mean (deterministic); or expected, the excitation the noisy "
        "policy applies on average (deterministic)",
    )
    update: Literal["frozen", "best", "mean", "weighted", "checked"] = option(
        "checked",
        "how the shared controller follows the fine-tuned ones after each generation (checked: the best candidate's "
        "weights only if they beat the incumbent over the generation's check_bodies best bodies)",
    )
    check_bodies: int | None = option(
        None, "update checked: the generation's best bodies both controllers are compared on (null: all of them)", ge=1
    )
    check_seeds: Literal["fitness", "fresh"] = option(
        "fitness",
        "update checked: the starts both controllers are compared from: the fitness's own (the candidates' figures, "
        "no extra evaluation of the incumbent), or fresh ones each generation that no fitness uses (both controllers "
        "evaluated anew on every check body, so the incumbent is never selected on the starts that score it)",
    )
    check_own_body: bool = option(
        True,
        "update checked: whether the best candidate's own body counts in the check; its figure there is the fitness "
        "it was picked for, the generation's highest, so it leans the check towards adopting (false: the other "
        "check bodies only)",
    )
    audit_update: bool = option(
        False,
        "after a generation that changed the shared controller, also evaluate the controller before the change on "
        "each of the next generation's bodies from the same seeds (candidates' return_previous): the update's own "
        "effect on the bodies the search now samples, without their draw; its env steps are recorded apart "
        "(audit_env_steps) and count in no budget",
    )
    workers: int = option(2, "Ray actors living for the whole sweep", ge=1)
    worker_cpus: int = option(1, "CPUs each worker takes (its sim threads and torch threads)", ge=1)
    worker_envs: int = option(16, "envs of each worker's VecEnv during fine-tuning", ge=1)
    attempts: int = option(2, "tries per candidate when its worker dies, before it is recorded failed", ge=1)
    experiment: str | None = option(None, "results/<experiment>/<run>/ (default: sweep-<method>)")

    def validate(self, prefix: str = "") -> None:
        """Cross-field checks."""
        if not self.check_own_body and self.check_bodies == 1:
            raise ConfigError(
                f"config key '{prefix}.check_bodies': 1 leaves no body to check on with check_own_body false "
                "(the one body is the candidate's own); use 2 or more, or null"
            )


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything a coevo run reads. Each section is documented where its dataclass is declared."""

    terrain: str | dict[str, float] = option(
        "walk",
        "task terrain: walk | rough | hilly | stair, or a mix of them with weights ({walk: 0.5, stair: 0.5}, also "
        "written walk:0.5+stair:0.5): each env draws its terrain at every reset",
    )
    basis: BasisConfig = section(BasisConfig)
    design: DesignConfig = section(DesignConfig)
    sim: SimConfig = section(SimConfig)
    task: TaskConfig = section(TaskConfig)
    train: TrainConfig = section(TrainConfig)
    sweep: SweepConfig = section(SweepConfig)

    def __post_init__(self) -> None:
        # One form everywhere after loading: a terrain's name, or the mix's canonical text (walk:0.5+stair:0.5).
        try:
            object.__setattr__(self, "terrain", terrain_spec(self.terrain))
        except InputError as err:
            raise ConfigError(f"config key 'terrain': {err}") from None


def terrain_dim(cfg: ExperimentConfig) -> int:
    """Values of the ``terrain`` observation group the config's envs give (0: the group is off)."""
    return terrain_group(cfg.task.terrain_obs, cfg.terrain, cfg.task.scan_points)


def terrain_obs(cfg: ExperimentConfig) -> bool:
    """Whether the ``terrain`` observation group is on: ``task.terrain_obs``, else on for a mix of terrains."""
    return terrain_dim(cfg) > 0


def eval_episodes(cfg: ExperimentConfig) -> int:
    """A sweep candidate's evaluation episodes: ``sweep.eval_episodes``, else as many as the terrain needs.

    With a fixed ground and a fixed start (walk; hilly and stair unless ``task.random_terrain_scale``; no
    ``task.random_start``) a deterministic policy (``mean``, ``expected``) runs the same episode whatever the
    seed: one is exact. Else 8: the default's sampled policy on walk, random starts, rough's ground drawn per reset.
    For the shipped SAC ``sde`` on walk, 8 sampled episodes bring the noise that can reorder a generation's bodies
    to ~210, against their spread of ~1,000; 4 leave ~610 (README: Evaluation noise).
    """
    if cfg.sweep.eval_episodes is not None:
        return cfg.sweep.eval_episodes
    mix = parse_terrain(cfg.terrain)
    if len(mix) > 1:
        return 2 * len(mix)  # split evenly over the mix's terrains (coevo.sim.terrain.even_split)
    varies = cfg.task.random_start or cfg.sweep.eval_policy == "sampled"
    return 8 if varies or varies_per_reset(cfg.terrain, not cfg.task.random_terrain_scale) else 1


def method_name(cfg: ExperimentConfig) -> str:
    """The method a config runs, named as the paper's baselines and ablations (``sde``, ``fixed``, ``sigma_only``…).

    Derived from the design section, so the name always says what ran: ``direct``, ``fixed``, ``sde``,
    ``no_symmetry``, ``sigma_only``/``nu_only``/``kappa_only`` (or ``sigma_nu``-style for other subsets), and a
    ``-k3`` suffix where k is not the default 5.
    """
    d = cfg.design
    if d.space == "fixed":
        return "fixed"
    if d.space == "direct":
        return "direct" if set(d.params) == {"sigma", "nu", "kappa"} else "direct_" + "_".join(d.params)
    if set(d.params) == {"sigma", "nu", "kappa"}:
        name = "sde" if cfg.basis.symmetric else "no_symmetry"
    else:
        name = "_".join(d.params) + ("_only" if len(d.params) == 1 else "")
        name += "" if cfg.basis.symmetric else "_asym"
    return name if d.k == 5 else f"{name}-k{d.k}"


def shipped_configs() -> dict[str, Path]:
    """Configs shipped in ``coevo/configs/``, by name (``default``, the baselines and the ablations)."""
    folder = Path(str(resources.files("coevo") / "configs"))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def default_config_path() -> Path:
    """The shipped default config (``coevo/configs/default.yaml``)."""
    return shipped_configs()["default"]


def resolve_config(name_or_path: str | Path | None) -> Path:
    """A config file path, or the name of a shipped config (``--config sigma_only``)."""
    if name_or_path is None:
        return default_config_path()
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_configs()
    name = "default" if str(name_or_path) == "sde" else str(name_or_path)  # the paper's name for the default
    if name in shipped:
        return shipped[name]
    raise ConfigError(f"config file not found: {name_or_path} (shipped configs: {', '.join(shipped)})")


#: The key a config file names the config it lays its own keys over with (``base: ppo``).
BASE_KEY = "base"


def named_layers(name_or_path: str | Path | None) -> list[Path]:
    """The config files a ``--config`` names, bottom first: one, or ``A+B`` for B laid over A (``fixed+sac``).

    A file whose own name holds a ``+`` is that file; otherwise each part is a file or a shipped config's name.
    """
    if name_or_path is None or Path(name_or_path).is_file() or "+" not in str(name_or_path):
        return [resolve_config(name_or_path)]
    parts = str(name_or_path).split("+")
    if not all(parts):
        raise ConfigError(f"config {name_or_path!r}: an empty part (layers are written A+B, e.g. fixed+sac)")
    return [resolve_config(part) for part in parts]


def resolve_layers(name_or_path: str | Path | None) -> list[Path]:
    """Every file a config is read from, bottom first: :func:`named_layers`, each below the files its ``base`` names.

    A file's ``base`` is a config file (relative to the file's folder) or a shipped name, itself perhaps with a
    ``base`` (``legacy.yaml`` says ``base: ppo``: PPO's keys, then its own).
    """
    out: list[Path] = []
    for path in named_layers(name_or_path):
        out += _with_bases(path, ())
    return out


def _with_bases(path: Path, below: tuple[Path, ...]) -> list[Path]:
    if path.resolve() in below:
        chain = " -> ".join(p.name for p in (*below, path))
        raise ConfigError(f"config {path}: its {BASE_KEY} chain comes back to it ({chain})")
    base = read_tree(path).get(BASE_KEY)
    if base is None:
        return [path]
    if not isinstance(base, str) or not base:
        raise ConfigError(f"config {path}: {BASE_KEY} must name a config file or shipped config, got {base!r}")
    beside = path.parent / base
    layers: list[Path] = []
    for part in [beside] if beside.is_file() else named_layers(base):
        layers += _with_bases(part, (*below, path.resolve()))
    return [*layers, path]


def _without_base(tree: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in tree.items() if k != BASE_KEY}


def config_label(name_or_path: str | Path | None) -> str:
    """A short name for what ``--config`` named: each layer's file stem, joined by ``+`` (``fixed+sac-mirror``)."""
    return "+".join(path.stem for path in named_layers(name_or_path))


def load(
    path: str | Path | None = None, overrides: Iterable[str] = (), values: Mapping[str, Any] | None = None
) -> ExperimentConfig:
    """Load a config file or shipped config name (default: ``default``) with ``key=value`` overrides, validated.

    Keys the file leaves out keep their defaults, so a config only needs what it changes; ``A+B`` lays B's changes
    over A's (see :func:`resolve_layers`). ``values``: overrides already parsed (``{"train.seed": 1}``), applied
    last.
    """
    return load_config(ExperimentConfig, resolve_layers(path), overrides, migrate=_without_base, values=values)


def changes(name_or_path: str | Path) -> dict[str, Any]:
    """What a config changes from the defaults, as dotted keys (a study lays a method's changes over its base)."""
    ours, default = flatten(to_dict(load(name_or_path))), flatten(to_dict(ExperimentConfig()))
    return {k: v for k, v in ours.items() if default.get(k) != v}


#: What a key meant in a config stored before the key existed, whatever its default is now: a stored section
#: without it reads as this, so an old run keeps its meaning when a default moves.
BEFORE_IT_EXISTED: dict[str, Any] = {
    "train.network.distribution": "gaussian",  # before the learning levers: always the Gaussian
    "train.design_policy.distribution": "clipped",  # before it was chosen: the clipped Gaussian
    "train.algorithm": "ppo",  # before coevo's SAC: always rsl-rl's PPO
}


def _fill(tree: dict[str, Any], dotted: str, value: Any) -> dict[str, Any]:
    """``tree`` with ``dotted`` set to ``value`` where its section is stored and the key is not (a copy)."""
    head, _, rest = dotted.partition(".")
    if not rest:
        return tree if head in tree else {**tree, head: value}
    child = tree.get(head)
    return {**tree, head: _fill(child, rest, value)} if isinstance(child, dict) else tree


def upgrade_stored(tree: dict[str, Any]) -> dict[str, Any]:
    """A config as an earlier coevo stored it (a checkpoint's, a run's ``config.yaml``), in today's keys and types.

    Only meanings that moved are carried over, so an old run still loads: ``train.learn_threads: null`` meant
    "as many as ``sim.threads``" before it became an integer, and a key the config was stored without reads as
    :data:`BEFORE_IT_EXISTED` says (a network without ``distribution`` was the Gaussian, a run without
    ``train.algorithm`` PPO).
    """
    train, sim = tree.get("train") or {}, tree.get("sim") or {}
    if "learn_threads" in train and train["learn_threads"] is None:
        tree = {**tree, "train": {**train, "learn_threads": sim.get("threads", SimConfig().threads)}}
    for dotted, value in BEFORE_IT_EXISTED.items():
        tree = _fill(tree, dotted, value)
    return tree


def stored_config(tree: dict[str, Any]) -> ExperimentConfig:
    """An :class:`ExperimentConfig` from a stored config tree (see :func:`upgrade_stored`), validated."""
    return from_dict(ExperimentConfig, upgrade_stored(tree))


def make_env(cfg: ExperimentConfig, device: str = "cpu") -> MyoLegVecEnv:
    """The VecEnv a config describes: its terrain, ``sim`` and ``task`` sections."""
    from coevo.sim.vecenv import MyoLegVecEnv

    return MyoLegVecEnv(cfg.terrain, cfg.sim, cfg.task, device=device)
