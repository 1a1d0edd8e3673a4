"""Deterministic evaluation of a trained controller on a given body: ``coevo eval``, and the sweep's workers.

The controller acts with its mean (no exploration noise). E episodes run side by side, episode i in env i seeded
``seed + i`` (its terrain draws), each stopped at its first end, so two evaluations with the same seeds meet the
same ground. :func:`evaluate_in_myosuite` runs the same episodes in MyoSuite's own ``gym.make`` env with the body's
rows written into its model: from the same seed it gives the same return, a cross-check a user can run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from coevo.errors import InputError
from coevo.experiment import DETERMINISTIC_POLICIES, POLICIES, EvalPolicy, ExperimentConfig, stored_config
from coevo.location import Location
from coevo.morphology.spaces import DesignSpace
from coevo.results.store import write_part
from coevo.rl import checkpoint
from coevo.rl.design import DesignPolicy
from coevo.rl.exploration import expected_excitation
from coevo.sim.gait import METRICS as GAIT_METRICS
from coevo.sim.gait import GaitProbe, GaitTrace, gait_metrics, mean_metrics
from coevo.sim.myoleg import load_model
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import KINDS
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig, design_observation


@dataclass
class Controller:
    """A trained control policy with what it was trained for (loaded from a checkpoint)."""

    actor: MLPModel
    cfg: ExperimentConfig
    space: DesignSpace
    design_policy: DesignPolicy | None
    path: str
    iteration: int

    @torch.inference_mode()
    def act(self, obs: TensorDict, policy: EvalPolicy = "mean") -> torch.Tensor:
        """Excitations for observations ``obs`` as ``policy`` acts (:data:`coevo.experiment.POLICIES`)."""
        if policy == "expected":
            return expected_excitation(self.actor.distribution, self.actor.mlp(self.actor.get_latent(obs)))
        return self.actor(obs, stochastic_output=policy == "sampled")

    def with_random_start(self) -> Controller:
        """The same controller, evaluated from MyoSuite's 'random' reset (``task.random_start``)."""
        task = dataclasses.replace(self.cfg.task, random_start=True)
        return dataclasses.replace(self, cfg=dataclasses.replace(self.cfg, task=task))

    def default_z(self) -> np.ndarray:
        """The design policy's mean latent (zeros, the unmodified body, for a 0-D space)."""
        if self.design_policy is None:
            return np.zeros(self.space.dim)
        return self.design_policy.mode().numpy().astype(float)


class PolicyBodies:
    """A design source giving each episode the design policy's mean body at that episode's start state.

    With the ``terrain`` group in s0 (a run over a mix), that is the body the policy picks for the ground it sees.
    """

    def __init__(self, controller: Controller) -> None:
        if controller.design_policy is None:
            raise InputError(f"{controller.path}: no design policy to choose bodies (give --design or --z)")
        self.controller = controller
        self.chosen: dict[int, np.ndarray] = {}  # each env's latest latent, by env

    @torch.no_grad()
    def latents(self, s0: np.ndarray) -> np.ndarray:
        """(B, dim) the latent of the policy's mean at each start state."""
        policy = self.controller.design_policy
        return policy.to_latent(policy.mean(torch.as_tensor(s0, dtype=torch.float32))).numpy().astype(float)

    def next_designs(self, env_ids: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """The policy's mean body per start state."""
        z = self.latents(s0)
        for i, zi in zip(env_ids, z, strict=True):
            self.chosen[int(i)] = zi
        return self.controller.space.decode(z).triads

    def episodes_ended(self, *args: Any) -> None:
        """Nothing to learn."""


def design_per_terrain(controller: Controller, kinds: list[str], envs: int = 4, seed: int = 0) -> dict[str, Any]:
    """The design policy's mean body on each terrain kind: its latent and per-muscle triads, over ``envs`` starts.

    Each kind's start states come from ``envs`` resets on that ground (seeded ``seed + i``), with the terrain group
    the controller reads; the latent is the mean over them of the policy's mean at each s0.
    """
    from coevo.experiment import terrain_obs

    out = {}
    task = dataclasses.replace(controller.cfg.task, terrain_obs=terrain_obs(controller.cfg))
    for kind in kinds:
        env = MyoLegVecEnv(kind, SimConfig(num_envs=envs, threads=1, seed=seed), task)
        try:
            ids = np.arange(envs)
            z = PolicyBodies(controller).latents(env.start_state(env.batch.gather(ids), ids)).mean(axis=0)
        finally:
            env.close()
        out[kind] = {"z": z, "triads": controller.space.decode(z).triads}
    return out


def build_models(cfg: ExperimentConfig) -> tuple[MLPModel, MLPModel]:
    """A fresh actor and critic of the config's networks over MyoLeg's ``policy`` and ``design`` groups."""
    from coevo.experiment import terrain_dim
    from coevo.rl.train import obs_groups, runner_config
    from coevo.sim.task import WalkTask

    model = load_model()
    policy_dim = WalkTask(model, TaskConfig(), "walk").obs_dim
    groups = {"policy": torch.zeros(1, policy_dim), "design": torch.zeros(1, model.nu * 3)}
    if terrain_dim(cfg):
        groups["terrain"] = torch.zeros(1, terrain_dim(cfg))
    obs = TensorDict(groups, batch_size=[1])
    rcfg = runner_config(cfg, {})
    groups = {"actor": obs_groups(cfg), "critic": obs_groups(cfg)}
    models = []
    for name, out in (("actor", model.nu), ("critic", 1)):
        kwargs = {k: v for k, v in rcfg[name].items() if k != "class_name"}
        models.append(MLPModel(obs, groups, name, out, **kwargs))
    return models[0], models[1]


def load_controller(path: str | Path) -> Controller:
    """The controller and design policy of a checkpoint (file, run folder: its newest, or a shipped controller's name).

    A folder carrying its own ``basis.npz`` (a shipped controller) is read with that basis.
    """
    from coevo.rl.shipped import own_basis, resolve_controller
    from coevo.rl.train import design_space, run_meta

    path = resolve_controller(path)
    data = checkpoint.read(path)
    meta = data["coevo"]["meta"]
    cfg = stored_config(meta["config"])
    basis = own_basis(path)
    if basis is not None and cfg.design.space == "spectral":
        cfg = dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, basis=str(basis)))
    space = design_space(cfg)  # a spectral space re-reads design.basis: it must be the basis trained with
    checkpoint.check_compatible(meta, run_meta(cfg, space), data["path"])
    actor, _ = build_models(cfg)
    actor.load_state_dict(data["actor_state_dict"])
    actor.eval()
    policy = None
    if space.dim and data["coevo"].get("design") is not None:  # a sweep's shared controller has none
        s0_dim = int(meta["policy_dim"]) + int(meta.get("terrain_dim", 0))  # s0: policy (+ terrain) group
        policy = DesignPolicy(s0_dim, space, cfg.train.design_policy)
        policy.load_state_dict(data["coevo"]["design"]["policy"])
        policy.eval()
    return Controller(actor, cfg, space, policy, data["path"], int(data["iter"]))


def _summary(episodes: list[dict[str, Any]], diverged: int) -> dict[str, Any]:
    ret = np.array([e["return"] for e in episodes])
    gaits = [e["gait"] for e in episodes if "gait" in e]
    per_terrain = {}
    for kind in dict.fromkeys(e["terrain"] for e in episodes):
        mine = [e for e in episodes if e["terrain"] == kind]
        per_terrain[kind] = {"episodes": len(mine), "return_mean": float(np.mean([e["return"] for e in mine])),
                             "length_mean": float(np.mean([e["length"] for e in mine])),
                             "fell_fraction": float(np.mean([e["fell"] for e in mine]))}  # fmt: skip
    return {
        "per_terrain": per_terrain,
        "episodes": len(episodes),
        "return_mean": float(ret.mean()),
        "return_std": float(ret.std()),
        "length_mean": float(np.mean([e["length"] for e in episodes])),
        "env_steps": int(sum(e["length"] for e in episodes)),
        "fell_fraction": float(np.mean([e["fell"] for e in episodes])),
        "diverged": diverged,
        "gait": mean_metrics(gaits) if gaits else None,
        "per_episode": episodes,
    }


def evaluate(
    controller: Controller,
    triads: np.ndarray | None,
    terrain: str,
    episodes: int = 8,
    seed: int = 0,
    task: TaskConfig | None = None,
    threads: int = 1,
    env: MyoLegVecEnv | None = None,
    policy: EvalPolicy = "mean",
    noise_seed: int | None = None,
) -> dict[str, Any]:
    """E episodes of ``controller`` on the body ``triads``: return, length, falls, gait metrics and env steps taken.

    The controller acts as ``policy`` says: its mean, the excitation its noise applies on average (``expected``;
    both deterministic), or as PPO's rollouts act (``sampled``): its exploration noise drawn from torch's generator
    seeded ``noise_seed`` (default ``seed``; the global generator is left as it was).

    Per episode and as means over them (``gait``: :func:`coevo.sim.gait.gait_metrics`), and per terrain
    (``per_terrain``). ``triads`` None: each episode's body is the design policy's mean at its start state
    (:class:`PolicyBodies`; its latent is in the episode's ``z``). On a mix of terrains the episodes are split over
    its terrains in proportion to their weights (:func:`coevo.sim.terrain.even_split`), not drawn, so every
    evaluation meets the same grounds. ``env`` (E envs on ``terrain``) is reused instead of building one, e.g. by a
    sweep worker for every candidate: it is reseeded and given the body, so the episodes are those a fresh env
    would run.
    """
    from coevo.experiment import terrain_obs
    from coevo.sim.terrain import even_split, parse_terrain

    if episodes < 1:
        raise InputError(f"episodes must be >= 1, got {episodes}")
    if policy not in POLICIES:
        raise InputError(f"policy must be one of {', '.join(POLICIES)}, got {policy!r}")
    # The env gives the groups the controller reads, whatever the terrain it is evaluated on.
    task = dataclasses.replace(task or controller.cfg.task, terrain_obs=terrain_obs(controller.cfg))
    mix = parse_terrain(terrain)
    kinds = even_split(mix, episodes) if len(mix) > 1 else None
    own = env is None
    source = PolicyBodies(controller) if triads is None else None
    if own:
        env = MyoLegVecEnv(terrain, SimConfig(num_envs=episodes, threads=threads, seed=seed), task, designs=triads)
    elif env.num_envs != episodes:
        raise ValueError(f"an evaluation env of {env.num_envs} envs cannot run {episodes} episodes")
    env.batch.pin_kinds(kinds)
    env.reseed(seed)
    if source is not None:
        env.set_design_source(source)  # resets every env: each takes its body from its own start state
    else:
        env.set_designs(triads, now=True)
    finished: dict[int, dict[str, Any]] = {}
    diverged = 0
    obs = env.get_observations()
    probe = GaitProbe(env.batch.model(0))
    traces = [GaitTrace(dt=task.frame_skip * probe.timestep) for _ in range(episodes)]
    for i, trace in enumerate(traces):
        probe.sample(env.batch.datas[i], trace)
    sampled = policy == "sampled"
    try:
        with torch.random.fork_rng(devices=[], enabled=sampled):
            if sampled:
                torch.manual_seed(seed if noise_seed is None else noise_seed)
            for _ in range(task.max_episode_steps):
                obs, _, dones, extras = env.step(controller.act(obs, policy))
                diverged += int(extras["diverged"].sum())
                log = extras["log"]
                done = dones.numpy()
                # A finished env was reset inside step: its state is the next episode's.
                for i in np.flatnonzero(~done):
                    if i not in finished:
                        probe.sample(env.batch.datas[i], traces[i])
                for j, i in enumerate(np.flatnonzero(done)):
                    if i not in finished:
                        finished[int(i)] = {
                            "seed": seed + int(i),
                            "terrain": KINDS[int(log["Episode/terrain"][j])],
                            "return": float(log["Episode/return"][j]),
                            "length": float(log["Episode/length"][j]),
                            "fell": float(log["Episode/fell"][j]),
                            "gait": gait_metrics(traces[i]),
                            **({"z": source.chosen[int(i)].tolist()} if source is not None else {}),
                        }
                if len(finished) == episodes:
                    break
    finally:
        if own:
            env.close()
        elif source is not None:
            env.set_design_source(None)
    return _summary([finished[i] for i in sorted(finished)], diverged)


def evaluate_in_myosuite(
    controller: Controller,
    triads: np.ndarray,
    terrain: str,
    episodes: int = 8,
    seed: int = 0,
    policy: EvalPolicy = "mean",
) -> dict[str, Any]:
    """The same episodes in MyoSuite's ``gym.make`` env with the body's rows written into its model.

    ``policy`` is ``mean`` or ``expected``: a sampled policy's noise is drawn in coevo's batched env only.
    """
    import gymnasium as gym
    import myosuite  # noqa: F401  (registers the envs)

    from coevo.experiment import terrain_obs
    from coevo.morphology.triad import MuscleParams
    from coevo.sim.terrain import TERRAINS, even_split, parse_terrain

    task = controller.cfg.task
    if policy not in DETERMINISTIC_POLICIES:
        raise InputError(f"MyoSuite's env runs the mean or expected policy (sampled: coevo's only), got {policy!r}")
    if terrain_obs(controller.cfg):
        raise InputError("--in-myosuite: this controller reads the terrain group, which MyoSuite's envs do not give")
    registered = {"max_episode_steps": TaskConfig().max_episode_steps, "terrain_obs": None, "random_start": False}
    if dataclasses.replace(task, **registered) != TaskConfig():
        raise InputError(
            "--in-myosuite needs the task section at MyoSuite's registered values (the checkpoint's differ)"
        )
    design = torch.as_tensor(design_observation(triads)[None], dtype=torch.float32)
    rows: list[dict[str, float]] = []
    mix = parse_terrain(terrain)
    kinds = even_split(mix, episodes) if len(mix) > 1 else [terrain] * episodes
    for i in range(episodes):
        env = gym.make(TERRAINS[kinds[i]], reset_type="random" if task.random_start else "init")
        gain, bias = MuscleParams(env.unwrapped.model).rows(triads)
        env.unwrapped.model.actuator_gainprm[:] = gain
        env.unwrapped.model.actuator_biasprm[:] = bias
        o, _ = env.reset(seed=seed + i)
        total, length, fell = 0.0, 0, False
        while True:
            obs = TensorDict(
                {"policy": torch.as_tensor(o, dtype=torch.float32)[None], "design": design}, batch_size=[1]
            )
            o, r, term, trunc, _ = env.step(controller.act(obs, policy)[0].numpy())
            total, length = total + float(r), length + 1
            if term or trunc or length >= task.max_episode_steps:
                fell = bool(term)
                break
        env.close()
        rows.append({"seed": seed + i, "terrain": kinds[i], "return": total, "length": float(length),
                     "fell": float(fell)})  # fmt: skip
    return _summary(rows, 0)


def record_evaluation(
    controller: Controller, result: dict[str, Any], triads: np.ndarray | None, z: np.ndarray | None
) -> Location:
    """Write ``result``'s episodes as rows of the ``evaluations`` table in the checkpoint's run folder.

    A shipped controller's go to ``results/shipped/<name>/`` (:func:`coevo.rl.shipped.run_folder`).

    ``result`` is ``coevo eval``'s, with its ``terrain``, ``design`` and ``simulator`` keys. One file per evaluation,
    named for its time, checkpoint iteration, terrain, seed and body, so repeating the same evaluation replaces its
    file instead of adding rows. Returns the file written.
    """
    from coevo.experiment import method_name
    from coevo.rl.shipped import run_folder
    from coevo.rl.train import code_version, config_hash, host_platform

    cfg = controller.cfg
    run = run_folder(controller.path)
    nan = float("nan")
    # What every row of this evaluation shares, computed once (code_version asks git).
    shared = {
        "experiment": cfg.train.experiment or method_name(cfg), "run_id": run.name, "method": method_name(cfg),
        "terrain": result["terrain"], "seed": cfg.train.seed, "checkpoint": Path(controller.path).name,
        "iteration": controller.iteration, "design": result["design"], "simulator": result["simulator"],
        "start": "random" if cfg.task.random_start else "init", "policy": result.get("policy", "mean"),
        "z": [] if z is None else np.asarray(z, float).tolist(), "code_version": code_version(),
        "config_hash": config_hash(cfg), "platform": host_platform(),
    }  # fmt: skip
    rows = []
    for k, e in enumerate(result["per_episode"]):
        gait = e.get("gait") or {}
        rows.append({
            **shared, "episode": k, "episode_seed": int(e["seed"]), "terrain_kind": e["terrain"],
            **({"z": e["z"]} if "z" in e else {}),
            "return": e["return"], "length": e["length"],
            "fell": e["fell"], "diverged": int(result["diverged"]) if k == 0 else 0,
            **{f"gait_{m}": float(gait.get(m, nan)) for m in GAIT_METRICS},
        })  # fmt: skip
    body = (
        "adaptive"
        if triads is None
        else hashlib.sha1(np.ascontiguousarray(triads, dtype=float).tobytes()).hexdigest()[:8]
    )
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    name = f"{stamp}-it{controller.iteration}-{result['terrain']}-seed{result['per_episode'][0]['seed']}-{body}"
    return write_part(run, "evaluations", name, rows)
