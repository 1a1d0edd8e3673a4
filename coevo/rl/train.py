"""``coevo train``: SDE co-design (or a baseline) on rsl-rl PPO, with checkpoints, exact resume and a training table.

:func:`train` builds the env of the config, rsl-rl's runner with :class:`~coevo.rl.algorithm.DesignPPO`, and runs
the stock learning loop; every iteration appends one row to ``<run>/training/`` (:mod:`coevo.results.store`) and
prints one progress line. ``--resume`` continues a run from its newest checkpoint: models, optimisers, the design
policy and its buffer, iteration, env steps, wall time and RNG states come back, rows after the checkpoint are
dropped (they are redone), and the episodes in flight at the checkpoint start afresh.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import platform
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch
import yaml

from coevo import __version__
from coevo.config import ConfigError, flatten, load_config, to_dict, write_config
from coevo.experiment import (
    ExperimentConfig,
    SymmetryConfig,
    make_env,
    method_name,
    terrain_dim,
    terrain_obs,
    upgrade_stored,
)
from coevo.location import Location, Staging
from coevo.morphology.spaces import DesignSpace, make_space
from coevo.morphology.triad import muscle_names
from coevo.results.store import REWARD_TERMS, TableWriter
from coevo.rl import checkpoint
from coevo.rl.basis import ensure_basis
from coevo.rl.exploration import distribution_cfg
from coevo.rl.runner import Iteration, Runner
from coevo.sim.myoleg import load_model

BASIS = "basis.npz"  #: the basis a spectral run or sweep was made with, kept in its folder

#: Keys a resumed run may change: its budget and checkpointing, nothing that shapes what is learned.
RESUMABLE_KEYS = (
    "train.iterations",
    "train.env_steps",
    "train.checkpoint_every",
    "train.keep_checkpoints",
    "sweep.generations",
    "sweep.env_steps",
)


def config_hash(cfg: ExperimentConfig) -> str:
    """Identity of what a run learns: the effective config without its budget and checkpoint keys."""
    flat = {k: v for k, v in flatten(to_dict(cfg)).items() if k not in RESUMABLE_KEYS}
    return hashlib.sha256(yaml.safe_dump(flat, sort_keys=True).encode()).hexdigest()[:16]


def code_version() -> str:
    """Coevo's version, with the git commit when running from a checkout."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
            timeout=5, check=True,
        ).stdout.strip()  # fmt: skip
        return f"{__version__}+g{sha}"
    except (OSError, subprocess.SubprocessError):
        return __version__


@functools.cache
def host_platform() -> str:
    """The CPU and numerical libraries this process computes with, as a results row records them (``platform``).

    A figure repeats to the last digit where code, config, seeds and platform are the same. Between CPUs it need not:
    numpy's OpenBLAS and torch's MKL pick their kernels for the CPU at run time, their roundings differ, and the
    fine-tuning and falls amplify a rounding into a different episode (README, "Where a sweep repeats").
    """
    import mujoco
    import threadpoolctl

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    blas = next((f"{i['internal_api']} {i.get('architecture') or '?'}"
                 for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"), "no blas")  # fmt: skip
    return (f"{cpu}, numpy {np.__version__} {blas}, torch {torch.__version__} "
            f"{torch.backends.cpu.get_cpu_capability()}, mujoco {mujoco.__version__}")  # fmt: skip


def with_run_basis(cfg: ExperimentConfig, run_dir: Location) -> ExperimentConfig:
    """The config with the basis to use: the run folder's own copy (``basis.npz``) where the configured file is not.

    A run resumed where the configured path means nothing (a new Ray job's working directory, another node) uses
    the basis its folder carries; a configured basis that differs from that copy is refused.
    """
    copy = run_dir / BASIS
    if cfg.design.space != "spectral" or not copy.is_file():
        return cfg
    configured = Location.of(cfg.design.basis)
    if configured.is_file():
        if configured.read_bytes() != copy.read_bytes():
            raise ConfigError(f"design.basis {configured} differs from the basis this run was made with ({copy})")
        return cfg
    local = copy.local
    if local is None:
        local = Path(tempfile.mkdtemp(prefix="coevo-basis-")) / BASIS
        local.write_bytes(copy.read_bytes())
    return dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, basis=str(local)))


def keep_basis(cfg: ExperimentConfig, run_dir: Location) -> None:
    """Copy a spectral config's basis into the run folder (``basis.npz``) unless it holds one: the run carries it."""
    copy = run_dir / BASIS
    if cfg.design.space == "spectral" and not copy.is_file():
        copy.write_bytes(Location.of(cfg.design.basis).read_bytes())


def design_space(cfg: ExperimentConfig) -> DesignSpace:
    """The config's design space for MyoLeg (loads and checks the basis: errors come before any work)."""
    model = load_model()
    return make_space(cfg.design, muscle_names(model))


def run_meta(cfg: ExperimentConfig, space: DesignSpace) -> dict[str, Any]:
    """What a checkpoint is made for: observation layout, design space, basis identity, and the config."""
    from coevo.sim.task import OBS_KEYS, TaskConfig, WalkTask

    task = WalkTask(load_model(), TaskConfig(), "walk")
    layout = ",".join(f"{k}:{task.layout[k].stop - task.layout[k].start}" for k in OBS_KEYS)
    ground = terrain_dim(cfg)
    return {
        "format": checkpoint.FORMAT,
        "coevo_version": __version__,
        "method": method_name(cfg),
        "terrain": cfg.terrain,
        "obs_layout": f"policy[{layout}] design[{len(space.muscle_names) * 3}]"
        + (f" terrain[{ground}]" if ground else ""),
        "policy_dim": task.obs_dim,
        "terrain_dim": ground,
        "design_space": {**space.describe(), "params": ",".join(space.params)},
        "basis_sha256": checkpoint.file_sha256(cfg.design.basis) if cfg.design.space == "spectral" else None,
        "config": to_dict(cfg),
    }


def obs_groups(cfg: ExperimentConfig) -> list[str]:
    """The observation groups the actor and the critic read."""
    return ["policy", "design", *(["terrain"] if terrain_obs(cfg) else [])]


def symmetry_cfg(sym: SymmetryConfig) -> dict[str, Any] | None:
    """rsl-rl's ``symmetry_cfg`` with coevo's MyoLeg mirror, or None when the extension is off."""
    if not sym.enabled:
        return None
    return {
        "data_augmentation_func": "coevo.sim.mirror:augment",
        "use_data_augmentation": sym.augmentation,
        "use_mirror_loss": sym.mirror_loss > 0,
        "mirror_loss_coeff": sym.mirror_loss,
    }


def runner_config(cfg: ExperimentConfig, meta: dict[str, Any]) -> dict[str, Any]:
    """rsl-rl's runner dict for a config (a fresh dict each call: the runner mutates it)."""
    t, net, ppo = cfg.train, cfg.train.network, cfg.train.ppo
    groups = obs_groups(cfg)
    # What DesignPPO and DesignSAC both take beyond their algorithm's own keys.
    common = {
        "design": {"space": to_dict(cfg.design), "policy": to_dict(t.design_policy)},
        "meta": meta,
        "learn_threads": t.learn_threads,
    }
    if t.algorithm == "sac":
        algorithm = {
            "class_name": "coevo.rl.sac:DesignSAC",
            "sac": to_dict(t.sac),
            "q_hidden": list(net.critic_hidden),
            "activation": net.activation,
            "mirror": t.symmetry.augmentation,
            **common,
        }
    else:
        algorithm = {
            "class_name": "coevo.rl.algorithm:DesignPPO",
            "num_learning_epochs": ppo.epochs,
            "num_mini_batches": ppo.mini_batches,
            "clip_param": ppo.clip,
            "gamma": ppo.gamma,
            "lam": ppo.lam,
            "value_loss_coef": ppo.value_loss_coef,
            "use_clipped_value_loss": ppo.clip_value_loss,
            "entropy_coef": ppo.entropy_coef,
            "learning_rate": ppo.learning_rate,
            "max_grad_norm": ppo.max_grad_norm,
            # rsl-rl knows fixed and adaptive; a linear rate is set each iteration (``_Recorder._schedule``).
            "schedule": "adaptive" if ppo.schedule == "adaptive" else "fixed",
            "desired_kl": ppo.desired_kl,
            "reward_scale": ppo.reward_scale,
            **common,
            "symmetry_cfg": symmetry_cfg(t.symmetry),
        }
    return {
        "num_steps_per_env": t.steps_per_env,
        "save_interval": t.checkpoint_every,
        "obs_groups": {"actor": groups, "critic": groups},
        "actor": {
            "class_name": "rsl_rl.models.MLPModel",
            "hidden_dims": list(net.actor_hidden),
            "activation": net.activation,
            "obs_normalization": net.obs_normalization,
            "distribution_cfg": distribution_cfg(net),
        },
        "critic": {
            "class_name": "rsl_rl.models.MLPModel",
            "hidden_dims": list(net.critic_hidden),
            "activation": net.activation,
            "obs_normalization": net.obs_normalization,
        },
        "algorithm": algorithm,
        "logger": "tensorboard",
        "check_for_nan": True,
    }


def stamped_run_dir(root: str | Path, experiment: str, terrain: str, seed: int) -> Path:
    """``<root>/<experiment>/<terrain>-seed<seed>-<UTC time>/``: where a new train run or sweep goes."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return Path(root) / experiment / f"{terrain}-seed{seed}-{stamp}"


def default_run_dir(cfg: ExperimentConfig, root: str | Path = "results") -> Path:
    """``results/<experiment>/<terrain>-seed<seed>-<UTC time>/`` (experiment: ``train.experiment`` or the method)."""
    return stamped_run_dir(root, cfg.train.experiment or method_name(cfg), cfg.terrain, cfg.train.seed)


def resume_config(run_dir: str | Path, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """A run's own config, with only its budget and checkpoint keys open to ``overrides``."""
    path = Location.of(run_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"--resume {run_dir}: no config.yaml there (not a coevo run folder)")
    stored = load_config(ExperimentConfig, path, migrate=upgrade_stored)
    cfg = load_config(ExperimentConfig, path, overrides, migrate=upgrade_stored)
    before = flatten(to_dict(stored))
    changed = [k for k, v in flatten(to_dict(cfg)).items() if before[k] != v]
    frozen = [k for k in changed if k not in RESUMABLE_KEYS]
    if frozen:
        raise ConfigError(
            f"--resume keeps the run's config; '{frozen[0]}' cannot change (only {', '.join(RESUMABLE_KEYS)} can)"
        )
    return cfg


class _Recorder:
    """Turns each iteration into a training-table row and a progress line; prunes old checkpoints."""

    def __init__(
        self, cfg: ExperimentConfig, run_id: str, cfg_hash: str, run_dir: Path, writer: TableWriter,
        stream: TextIO | None,
    ) -> None:  # fmt: skip
        self.cfg = cfg
        self.run_dir = run_dir
        self.writer = writer
        self.stream = stream
        self.runner: Runner | None = None
        self.fixed = {
            "run_id": run_id,
            "experiment": cfg.train.experiment or method_name(cfg),
            "method": method_name(cfg),
            "terrain": cfg.terrain,
            "seed": cfg.train.seed,
            "code_version": code_version(),
            "config_hash": cfg_hash,
            "platform": host_platform(),
        }
        self.session_start = time.perf_counter()
        self.session_its = 0
        self.last_return = math.nan

    def start(self, runner: Runner) -> None:
        self.runner = runner
        self.last = time.perf_counter()
        self.last_step_s = runner.env.step_seconds
        self._schedule(runner.current_learning_iteration)

    def _schedule(self, iteration: int) -> None:
        """What changes over the run, set for ``iteration``: the balance assistance and a linear learning rate."""
        t = self.cfg.train
        total = t.total_iterations(self.cfg.sim.num_envs)
        self.runner.env.set_assist(t.assist, t.assist.strength_at(iteration, total))
        rate = t.ppo.rate_at(iteration, total)
        if rate is not None:
            self.runner.alg.set_learning_rate(rate)

    def __call__(self, rec: Iteration) -> None:
        alg = self.runner.alg
        now = time.perf_counter()
        iteration_s, self.last = now - self.last, now
        alg.wall_s += iteration_s
        env = self.runner.env
        step_s, self.last_step_s = env.step_seconds - self.last_step_s, env.step_seconds
        ep = rec.episodes
        n_ep = len(ep["return"]) if "return" in ep else 0

        def mean(key: str) -> float:
            return float(ep[key].double().mean()) if n_ep else math.nan

        design = alg.design_summary()
        stats = alg.designer.take_stats() if alg.designer is not None else {"clip_l1": 0.0, "episodes": 0,
                                                                            "latent_clipped": 0.0}  # fmt: skip
        steps = self.cfg.train.steps_per_env * env.num_envs
        row = {
            **self.fixed,
            "iteration": rec.it,
            "env_steps": alg.env_steps,
            "wall_s": alg.wall_s,
            "iteration_s": iteration_s,
            "step_s": step_s,
            "inference_s": max(rec.collect_s - step_s, 0.0),
            "learn_s": rec.learn_s,
            "env_steps_per_s": steps / iteration_s,
            "episodes": n_ep,
            "return_mean": mean("return"),
            "return_std": float(ep["return"].double().std()) if n_ep > 1 else math.nan,
            "length_mean": mean("length"),
            "fell_fraction": mean("fell"),
            **{f"term_{t}": mean(t) for t in REWARD_TERMS},
            "diverged": rec.diverged,
            "design_mean": design["mean"].tolist(),
            "design_std": design["std"].tolist(),
            "design_clip_l1": float(stats["clip_l1"]),
            "design_latent_clipped": float(stats["latent_clipped"]),
            "design_episodes": int(stats["episodes"]),
            "loss_value": rec.losses.get("value", math.nan),
            "loss_surrogate": rec.losses.get("surrogate", math.nan),
            "loss_entropy": rec.losses.get("entropy", math.nan),
            "loss_design_surrogate": rec.losses.get("design_surrogate", math.nan),
            "loss_design_entropy": rec.losses.get("design_entropy", math.nan),
            "loss_symmetry": rec.losses.get("symmetry", math.nan),
            "learning_rate": rec.learning_rate,
            "action_std": rec.action_std,
            "action_clipped": alg.take_clipped_fraction(),
            **per_terrain_returns(ep),
            "assist": env.assist_strength,
        }
        self.writer.append([row])
        self._schedule(rec.it + 1)
        if n_ep:
            self.last_return = row["return_mean"]
        self.session_its += 1
        self._prune(saving=rec.it % self.cfg.train.checkpoint_every == 0)
        if self.stream is not None:
            self.stream.write(self._line(rec, row, design) + "\n")
            self.stream.flush()

    def _line(self, rec: Iteration, row: dict[str, Any], design: dict[str, np.ndarray]) -> str:
        per_it = (time.perf_counter() - self.session_start) / self.session_its
        eta = time.strftime("%H:%M:%S", time.gmtime(per_it * (rec.total_it - rec.it - 1)))
        text = (
            f"[{row['method']} {row['terrain']}] it {rec.it + 1}/{rec.total_it}  env steps {row['env_steps']:,}  "
            f"{row['env_steps_per_s']:,.0f}/s  return {self.last_return:8.2f}  length {row['length_mean']:6.1f}"
        )
        if len(design["mean"]):
            text += f"  design |z| {np.linalg.norm(design['mean']):.3f} std {design['std'].mean():.3f}"
        return text + f"  ETA {eta}"

    def _prune(self, saving: bool) -> None:
        found = checkpoint.checkpoints(self.run_dir)
        keep = self.cfg.train.keep_checkpoints - (1 if saving else 0)
        for path in found[: max(len(found) - keep, 0)]:
            path.unlink(missing_ok=True)


def per_terrain_returns(episodes: dict[str, torch.Tensor]) -> dict[str, float]:
    """``return_<kind>``: the mean return of the finished episodes on each terrain kind (NaN where none)."""
    from coevo.sim.terrain import KINDS

    out = {f"return_{k}": math.nan for k in KINDS}
    if "terrain" in episodes and len(episodes["terrain"]):
        kinds = episodes["terrain"].long()
        for j, k in enumerate(KINDS):
            mine = kinds == j
            if mine.any():
                out[f"return_{k}"] = float(episodes["return"][mine].double().mean())
    return out


def learned_design(alg: Any) -> dict[str, Any]:
    """The design policy's mean z and std, its triad per muscle group and how much was clipped.

    For a 0-D space (``fixed``) this is the unmodified body.
    """
    design = alg.design_summary()
    return {**alg.space.summary(design["mean"]), "std": design["std"].tolist()}


def _last_return(run_dir: Path) -> float:
    """The newest finite mean return of the run's training table (NaN when it has none)."""
    from coevo.results.store import StoreError, load

    try:
        t = load(run_dir, "training").sort_values("iteration")
    except StoreError:
        return math.nan
    kept = t["return_mean"].dropna()
    return float(kept.iloc[-1]) if len(kept) else math.nan


def train(
    cfg: ExperimentConfig, run_dir: str | Path | Location, resume: bool = False, stream: TextIO | None = None
) -> dict[str, Any]:
    """Train (or, with ``resume``, continue) the run in ``run_dir``; return its summary and learned design.

    One progress line per iteration goes to ``stream`` (none by default; the CLI passes stderr). ``run_dir`` is a
    local folder or a URI (``s3://bucket/prefix/run``). rsl-rl writes local files, so a run on object storage is
    staged on this machine's disk (what the folder holds is fetched first, so ``resume`` continues a run begun on
    another node) and every checkpoint is uploaded when complete, after the table rows up to it
    (:class:`~coevo.location.Staging`).
    """
    where = Location.of(run_dir)
    if where.local is not None:
        return _train(cfg, where, where.local, resume, stream, None)
    stage = Staging(where)
    try:
        stage.pull()
        result = _train(cfg, where, stage.local, resume, stream, stage.push)
    finally:
        stage.push()  # what the last checkpoint left: the newest rows, learned_design.json, TensorBoard's events
        stage.close()
    if result["checkpoint"] is not None:
        result["checkpoint"] = str(where / Path(result["checkpoint"]).name)
    return result


#: ``train.network`` keys a run started from a checkpoint (``train.init``) may set otherwise: they hold no weights
#: and only act when the policy is read (the cap clamps the learned std, which itself comes over unchanged).
RUNTIME_NETWORK_KEYS = ("noise_std_max",)


def start_from(runner: Runner, source: str, meta: dict[str, Any]) -> str:
    """Load ``source``'s controller (``train.init``) into a new run's ``runner``; returns the checkpoint's path.

    Everything learned comes over: actor, critic, normalisers, optimiser, the design policy with its baseline and
    buffer, and the learning rate where the schedule is adaptive (a fixed one is this run's). What counts the run
    does not: iteration, env steps and wall time start at 0, and the RNG states stay the new run's own, so its seed
    still decides its noise. The checkpoint must be made for this run's observation layout, design space and
    basis, with the same networks (but for :data:`RUNTIME_NETWORK_KEYS`) and design policy.
    """
    from coevo.rl.algorithm import _rng_state, _set_rng_state
    from coevo.rl.shipped import resolve_controller

    data = checkpoint.read(resolve_controller(source))
    found = data["coevo"]["meta"]
    checkpoint.check_compatible(found, meta, data["path"])
    plain = json.loads(json.dumps([checkpoint.stored_train(found), meta["config"]["train"]]))
    theirs, ours = plain  # tuples and lists alike
    for key, fields in (("network", None), ("design_policy", ("distribution", "hidden"))):
        a, b = theirs.get(key, {}), ours[key]
        if fields is None:  # every network key but the ones that only act at run time
            fields = [f for f in b if f not in RUNTIME_NETWORK_KEYS]
        a, b = {f: a.get(f) for f in fields}, {f: b[f] for f in fields}
        if a != b:
            diff = next(f for f in b if a.get(f) != b[f])
            raise ConfigError(
                f"train.init {source}: the checkpoint's train.{key}.{diff} is {a.get(diff)!r}, this run's "
                f"{b[diff]!r} (set --set train.{key}.{diff}=... to the checkpoint's)"
            )
    own = _rng_state(runner.env)
    runner.alg.load(data, None, True)
    runner.alg.env_steps, runner.alg.wall_s = 0, 0.0
    ppo = ours["ppo"]
    if ppo["schedule"] != "adaptive":  # this run's rate; an adaptive one goes on from where the controller's was
        runner.alg.set_learning_rate(float(ppo["learning_rate"]))
    if runner.alg.designer is not None:  # Adam's state comes with the design policy; its rate is this run's
        for group in runner.alg.designer.optimizer.param_groups:
            group["lr"] = float(ours["design_policy"]["learning_rate"])
    _set_rng_state(runner.env, own)
    return str(data["path"])


def _train(
    cfg: ExperimentConfig,
    where: Location,
    run_dir: Path,
    resume: bool,
    stream: TextIO | None,
    on_save: Callable[[], None] | None,
) -> dict[str, Any]:
    """:func:`train` in the local folder ``run_dir`` (``where`` itself, or its working copy)."""
    stored_cfg, cfg = cfg, with_run_basis(cfg, Location.of(run_dir))
    ensure_basis(cfg, stream)
    space = design_space(cfg)  # basis and space errors before any work
    meta = run_meta(cfg, space)
    if resume:
        saved = checkpoint.read(run_dir)
        checkpoint.check_compatible(saved["coevo"]["meta"], meta, saved["path"])
    elif checkpoint.checkpoints(run_dir) or any((run_dir / "training").glob("*.parquet")):
        # Rows or checkpoints are a run; an empty table folder is what an attempt killed in its first iteration
        # leaves once a study dropped its rows, and that run starts again.
        raise ConfigError(f"{where} already holds a run; continue it with --resume {where} or choose another --out")
    run_dir.mkdir(parents=True, exist_ok=True)
    write_config(stored_cfg, run_dir / "config.yaml")
    keep_basis(cfg, Location.of(run_dir))

    torch.manual_seed(cfg.train.seed)
    torch.set_num_threads(1)  # rollout inference on one thread; the update sets learn_threads
    env = make_env(cfg)
    writer = TableWriter(run_dir, "training")
    recorder = _Recorder(cfg, where.name, config_hash(stored_cfg), run_dir, writer, stream)
    runner = Runner(env, runner_config(cfg, meta), run_dir, recorder, on_save=on_save)
    start_it = 0
    if not resume and cfg.train.init is not None:
        start_from(runner, cfg.train.init, meta)
    if resume:
        replay = runner.restore(saved)
        if replay is not None and stream is not None:
            stream.write(f"{where}: {replay}\n")
        start_it = runner.current_learning_iteration
        writer.truncate("iteration", start_it - 1)
        recorder.last_return = _last_return(run_dir)  # what a resumed run that has nothing left to do reports
        env.reset()  # the episodes in flight at the checkpoint start afresh (their designs drawn again)
    total = cfg.train.total_iterations(cfg.sim.num_envs)
    remaining = total - start_it
    try:
        if remaining > 0:
            recorder.start(runner)
            runner.learn(remaining)
        elif stream is not None:
            stream.write(f"{where}: already at iteration {start_it} of {total}; nothing to do\n")
    finally:
        env.close()
    recorder._prune(saving=False)
    design = learned_design(runner.alg)
    (run_dir / "learned_design.json").write_text(json.dumps(design, indent=1) + "\n")
    return {
        "run_dir": str(where),
        "method": method_name(cfg),
        "terrain": cfg.terrain,
        "iterations": total,
        "env_steps": runner.alg.env_steps,
        "wall_s": runner.alg.wall_s,
        "final_return": recorder.last_return,
        "checkpoint": str(checkpoint.checkpoints(run_dir)[-1]) if checkpoint.checkpoints(run_dir) else None,
        "design": design,
    }
