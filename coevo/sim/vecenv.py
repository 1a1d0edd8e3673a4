"""MyoLeg walking as an rsl-rl 5.5.1 ``VecEnv``, one design (body) per env.

Observation groups (a ``TensorDict``):

- ``policy``: MyoSuite's 403-value walking observation (see :data:`coevo.sim.task.OBS_KEYS`);
- ``design``: the body the env carries, the per-muscle triads (σ, ν, κ) as (θ − 1) / max(hi − 1, 1 − lo) of
  each parameter's box (240 values in [-1, 1], 0 = the unmodified body);
- ``terrain`` (``task.terrain_obs``; on for a mix of terrains): the env's terrain kind as a one-hot over walk,
  rough, hilly, stair, then a height scan: the ground's height, relative to the pelvis, at ``task.scan_points``
  points ``task.scan_spacing`` apart straight ahead of the pelvis (along the walking direction, world −y), read
  from the env's own height field (flat walking: the floor at z = 0). 4 + 8 values by default.

``step`` returns rewards (N,), dones (N,) and ``extras`` with ``time_outs`` (N,) and ``log``: per finished
episode its return, length and summed reward terms (``Episode/...``), and the count of diverged simulations
(``Sim/diverged``). Finished envs are reset inside ``step`` and take the design set for them with
:meth:`MyoLegVecEnv.set_designs` (the SDE design policy sets a new body each episode; a sweep worker one body
for all envs). A simulation that diverges (NaN/inf state, MuJoCo instability warning) ends its episode with
reward 0 — never a NaN — is reset and is counted in ``extras["log"]["Sim/diverged"]`` and
:attr:`MyoLegVecEnv.diverged_total`.
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Sequence
from dataclasses import fields

import mujoco
import numpy as np
import torch

# rsl-rl imports GitPython, which fails on a machine without git unless told to stay quiet.
os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
from rsl_rl.env import VecEnv  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from coevo.errors import InputError
from coevo.morphology.triad import LOWER, UPPER, clip_triads
from coevo.sim.assist import AssistConfig, BalanceAssist
from coevo.sim.batch import SimBatch, SimConfig
from coevo.sim.designs import DesignSource
from coevo.sim.mirror import Mirror
from coevo.sim.myoleg import load_model
from coevo.sim.task import RewardWeights, TaskConfig, WalkTask
from coevo.sim.terrain import KINDS, ground_height, terrain_group

# Scales the design observation so that the unmodified body is 0 and the box fits in [-1, 1].
_DESIGN_SCALE = np.maximum(UPPER - 1.0, 1.0 - LOWER)


def design_observation(triads: np.ndarray) -> np.ndarray:
    """The ``design`` observation of bodies (..., n_muscles, 3): (θ − 1) / max(hi − 1, 1 − lo), flattened per body."""
    triads = np.asarray(triads, dtype=float)
    return ((triads - 1.0) / _DESIGN_SCALE).reshape(*triads.shape[:-2], -1)


class MyoLegVecEnv(VecEnv):
    """N MyoLeg walking simulations, each with its own muscle design, behind rsl-rl's VecEnv contract."""

    def __init__(
        self,
        terrain: str = "walk",
        sim: SimConfig | None = None,
        task: TaskConfig | None = None,
        model: mujoco.MjModel | None = None,
        device: str = "cpu",
        designs: np.ndarray | None = None,
    ) -> None:
        """Build the batch; ``designs`` (n_muscles, 3) or (N, n_muscles, 3) are the first episodes' bodies."""
        self.sim_cfg = sim or SimConfig()
        self.task_cfg = task or TaskConfig()
        model = model if model is not None else load_model()
        self.batch = SimBatch(
            model,
            self.sim_cfg.num_envs,
            terrain,
            self.sim_cfg.threads,
            self.sim_cfg.seed,
            self.task_cfg.random_terrain_scale,
        )
        if self.task_cfg.reset_keyframe + self.task_cfg.random_start >= model.nkey:
            raise InputError(
                f"task.reset_keyframe {self.task_cfg.reset_keyframe}"
                f"{' with task.random_start (it and the next)' if self.task_cfg.random_start else ''}: "
                f"the model has {model.nkey} keyframes"
            )
        self.task = WalkTask(model, self.task_cfg, self.batch.terrain)
        self.terrain = self.batch.terrain  # canonical: a terrain's name, or a mix as walk:0.5+stair:0.5
        #: Values of the ``terrain`` observation group (0 when it is off).
        self.terrain_dim = terrain_group(self.task_cfg.terrain_obs, self.terrain, self.task_cfg.scan_points)
        self.terrain_obs = self.terrain_dim > 0
        self._scan_ahead = self.task_cfg.scan_spacing * np.arange(1, self.task_cfg.scan_points + 1)
        self._pelvis = model.body("pelvis").id
        self._hf_extent = model.hfield_size[model.hfield("terrain").id].copy()
        self.muscle_names = self.batch.params.muscle_names
        self.num_envs = self.sim_cfg.num_envs
        self.num_actions = model.nu
        self.max_episode_length = self.task_cfg.max_episode_steps
        self.device = device
        self.cfg = {"terrain": self.terrain, "sim": self.sim_cfg, "task": self.task_cfg}
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=device)
        self._next_designs = np.ones((self.num_envs, model.nu, 3))
        self._return = np.zeros(self.num_envs)
        self._terms = {f.name: np.zeros(self.num_envs) for f in fields(RewardWeights)}
        self.diverged_total = 0
        self.step_seconds = 0.0  # wall time spent inside step(), for the training time split
        self.design_source: DesignSource | None = None
        self._assist: BalanceAssist | None = None
        if designs is not None:
            self.set_designs(designs)
        self.reset()

    # -- designs -------------------------------------------------------------------------------------------
    def set_designs(
        self, triads: np.ndarray, env_ids: Sequence[int] | np.ndarray | None = None, now: bool = False
    ) -> None:
        """Set the body of ``env_ids`` (all by default) from their next reset, or at once with ``now=True``.

        ``triads`` is (n_muscles, 3) for one body for all, or (len(env_ids), n_muscles, 3); it must lie in the
        box (designs come decoded and clipped from a design space). ``now`` also resets those envs.
        """
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=int)
        triads = np.asarray(triads, dtype=float)
        if triads.ndim == 2:
            triads = np.broadcast_to(triads, (len(ids), *triads.shape))
        if triads.shape != (len(ids), self.num_actions, 3):
            raise InputError(f"designs must have shape ({len(ids)}, {self.num_actions}, 3), got {triads.shape}")
        clip_triads(triads, self.muscle_names, strict=True)
        self._next_designs[ids] = triads
        if now:
            self._reset_envs(ids)
            self._obs = self._observe()

    def set_design_source(self, source: DesignSource | None) -> None:
        """From now on every episode's body comes from ``source`` (``None``: back to :meth:`set_designs`).

        Resets every env, so each starts an episode with a body the source chose; episodes in flight are dropped
        without being reported to it.
        """
        if source is not None and not isinstance(source, DesignSource):
            raise TypeError(f"{type(source).__name__} does not implement coevo.sim.designs.DesignSource")
        self.design_source = source
        self.reset()

    def reseed(self, seed: int) -> None:
        """Env i draws its terrains from ``seed + i`` again, as if built with that seed (from the next reset)."""
        self.batch.reseed(seed)

    # -- the terrain group ---------------------------------------------------------------------------------
    def terrain_observation(self, state: dict[str, np.ndarray], env_ids: np.ndarray | None = None) -> np.ndarray:
        """The ``terrain`` group (len, terrain_dim) of ``env_ids`` (default all) from their gathered ``state``."""
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        pelvis = state["xpos"][:, self._pelvis]
        xy = np.stack([np.broadcast_to(pelvis[:, :1], (len(ids), len(self._scan_ahead))),
                       pelvis[:, 1:2] - self._scan_ahead[None]], axis=-1)  # fmt: skip
        ground = ground_height(self.batch.ground_data(ids), self.batch.knee_rule[ids], xy, self._hf_extent, 0.0,
                               self.batch.hfield_shape)  # fmt: skip
        onehot = np.zeros((len(ids), len(KINDS)))
        onehot[np.arange(len(ids)), self.batch.kinds[ids]] = 1.0
        return np.concatenate([onehot, ground - pelvis[:, 2:3]], axis=1).astype(np.float32)

    def start_state(self, state: dict[str, np.ndarray], env_ids: np.ndarray) -> np.ndarray:
        """s0 as the design policy sees it: the policy observation at the reset, then the terrain group if on."""
        s0, _ = self.task.observe(state, np.zeros(len(env_ids)))
        if self.terrain_obs:
            s0 = np.concatenate([s0, self.terrain_observation(state, env_ids)], axis=1)
        return s0

    @property
    def start_state_dim(self) -> int:
        """Values of :meth:`start_state` per env."""
        return self.task.obs_dim + self.terrain_dim

    @property
    def designs(self) -> np.ndarray:
        """(N, n_muscles, 3) the body each env carries now."""
        return self.batch.triads.copy()

    # -- VecEnv --------------------------------------------------------------------------------------------
    def reset(self) -> TensorDict:
        """Reset every env (applying pending designs) and return the observations."""
        self._reset_envs(np.arange(self.num_envs))
        self._obs = self._observe()
        return self._obs

    def get_observations(self) -> TensorDict:
        """The current observations."""
        return self._obs

    def _reset_envs(self, ids: np.ndarray) -> None:
        if self.design_source is None:
            self.batch.set_designs(self._next_designs[ids], ids)
            self.batch.reset(ids, self.task_cfg.reset_keyframe, self.task_cfg.random_start)
        else:
            # s0 is the reset state seen with the unmodified body; the chosen body is then loaded at that same state
            # (a forward pass, no new terrain draw), exactly as if it had been set before the reset.
            self.batch.set_designs(np.ones((len(ids), self.num_actions, 3)), ids)
            self.batch.reset(ids, self.task_cfg.reset_keyframe, self.task_cfg.random_start)
            s0 = self.start_state(self.batch.gather(ids), ids)
            self.set_designs(self.design_source.next_designs(ids, s0), ids)  # checks shape and box
            self.batch.set_designs(self._next_designs[ids], ids)
            self.batch.refresh(ids)
        # The body changes only here, so its observation is computed only here.
        self._design_obs = torch.as_tensor(
            design_observation(self.batch.triads), dtype=torch.float32, device=self.device
        )
        self.episode_length_buf[torch.as_tensor(ids, dtype=torch.long)] = 0
        self._return[ids] = 0.0
        for v in self._terms.values():
            v[ids] = 0.0

    def _observe(self) -> TensorDict:
        state = self.batch.gather()
        obs, _ = self.task.observe(state, self.episode_length_buf.cpu().numpy())
        return self._group(obs, self.terrain_observation(state) if self.terrain_obs else None)

    def _group(self, obs: np.ndarray, terrain: np.ndarray | None) -> TensorDict:
        groups = {"policy": torch.as_tensor(obs, device=self.device), "design": self._design_obs}
        if terrain is not None:
            groups["terrain"] = torch.as_tensor(terrain, device=self.device)
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def _check_actions(self, actions: torch.Tensor | np.ndarray) -> np.ndarray:
        a = actions.detach().cpu().numpy() if isinstance(actions, torch.Tensor) else np.asarray(actions)
        if a.shape != (self.num_envs, self.num_actions):
            raise InputError(f"actions must have shape ({self.num_envs}, {self.num_actions}), got {tuple(a.shape)}")
        finite = np.isfinite(a)
        if not finite.all():
            env, muscle = np.argwhere(~finite)[0]
            raise InputError(
                f"action is not finite: env {env}, muscle {self.muscle_names[muscle]!r} is {a[env, muscle]}"
            )
        # As MyoSuite (normalize_act with muscles): excitations are the actions clipped to [0, 1].
        return np.minimum(np.maximum(a.astype(np.float64), 0.0), 1.0)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply excitations (N, nu) for one control step; reset finished envs inside."""
        start = time.perf_counter()
        ctrl = self._check_actions(actions)
        self.batch.step(ctrl, self.task_cfg.frame_skip)
        self.episode_length_buf += 1
        steps = self.episode_length_buf.cpu().numpy().copy()  # a copy: resets below zero the buffer
        state = self.batch.gather()
        diverged = self.batch.diverged(state)
        if diverged.any():
            # Never hand NaN/inf to the task functions or the learner: those rows are replaced before use.
            for k in state:
                state[k][diverged] = 0.0
        obs, quantities = self.task.observe(state, steps)
        terminated = self.task.terminated(state, quantities, self.batch.knee_rule) & ~diverged
        terms = self.task.reward_terms(state, quantities, terminated)
        reward = np.where(diverged, 0.0, self.task.reward(terms))
        time_outs = (steps >= self.max_episode_length) & ~terminated & ~diverged
        dones = terminated | time_outs | diverged

        self._return += reward
        for k, v in terms.items():
            self._terms[k] += np.where(diverged, 0.0, v) if diverged.any() else v
        log: dict[str, torch.Tensor] = {"Sim/diverged": torch.tensor(float(diverged.sum()))}
        terrain = self.terrain_observation(state) if self.terrain_obs else None
        done_ids = np.flatnonzero(dones)
        if len(done_ids):
            if self.design_source is not None:
                self.design_source.episodes_ended(
                    done_ids, self._return[done_ids].copy(), steps[done_ids].copy(), diverged[done_ids].copy()
                )
            log["Episode/return"] = torch.as_tensor(self._return[done_ids])
            log["Episode/length"] = torch.as_tensor(steps[done_ids].astype(float))
            log["Episode/fell"] = torch.as_tensor(terminated[done_ids].astype(float))
            log["Episode/terrain"] = torch.as_tensor(self.batch.kinds[done_ids].astype(float))  # an index of KINDS
            for k, v in self._terms.items():
                log[f"Episode/{k}"] = torch.as_tensor(v[done_ids])
            self._reset_envs(done_ids)
            fresh = self.batch.gather(done_ids)
            fresh_obs, _ = self.task.observe(fresh, np.zeros(len(done_ids)))
            obs[done_ids] = fresh_obs
            if terrain is not None:
                terrain[done_ids] = self.terrain_observation(fresh, done_ids)
        self.diverged_total += int(diverged.sum())
        self._obs = self._group(obs, terrain)
        extras = {
            "time_outs": torch.as_tensor(time_outs, device=self.device),
            "log": log,
            "diverged": torch.as_tensor(diverged, device=self.device),
        }
        self.step_seconds += time.perf_counter() - start
        return (
            self._obs,
            torch.as_tensor(reward, dtype=torch.float32, device=self.device),
            torch.as_tensor(dones, device=self.device),
            extras,
        )

    def set_assist(self, cfg: AssistConfig, strength: float) -> None:
        """Balance assistance (a training curriculum, :mod:`coevo.sim.assist`): ``cfg``'s gains times ``strength``."""
        if strength < 0:
            raise InputError(f"assist strength must be >= 0, got {strength}")
        if strength and (self._assist is None or self._assist.cfg != cfg):
            self._assist = BalanceAssist(self.batch.model(0), cfg, self.task_cfg.reset_keyframe)
        self.batch.set_assist(self._assist, strength)

    @property
    def assist_strength(self) -> float:
        """The balance assistance's strength now (0: none)."""
        return self.batch.assist_strength

    @functools.cached_property
    def mirror(self) -> Mirror:
        """The left/right mirror of this batch's model and observation layout (rsl-rl's symmetry extension)."""
        return Mirror(self.batch.model(0), self.task)

    def close(self) -> None:
        """Release the thread pool."""
        self.batch.close()
