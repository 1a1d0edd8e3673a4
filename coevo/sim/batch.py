"""A batch of N MyoLeg simulations, each with its own muscle parameter rows and its own terrain.

Each env carries its own muscle parameter rows and height field as arrays; each thread owns one copy of the
compiled model and loads an env's rows (and, on terrains drawn per reset, its height field) before stepping
that env — per-world parameters as arrays, as mujoco_playground randomises models. Memory is therefore one
28 MB model per thread plus ~5 MB per env (its MjData; rows are 13 kB, rough heights 40 kB), not a 28 MB model
per env: 0.3 GB instead of 2.1 GB for 64 envs.

A control step is split at its ends so that no physics work is repeated: the previous control
step ended with ``mj_step1`` (positions, velocities, collisions: what observations read) and
``mj_fwdActuation`` (muscle forces); the next one sets the new excitation, finishes that physics step with
``mj_step2``, runs the remaining ``frame_skip - 1`` steps in one ``mj_step`` call, and ends with ``mj_step1``
again. That is exactly ``frame_skip`` physics steps per control step — no Python loop per physics step, and
no extra forward pass for the observation (MyoSuite runs a full ``mj_forward`` after ``mj_step``) — and is
bit-identical to ``mj_step`` plus ``mj_forward`` (tested). Envs are stepped on a pool of threads: MuJoCo
releases the GIL.

Why not ``mujoco.batch.Batch`` (measured by ``coevo bench sim``) or ``mujoco.rollout`` (measured once by hand:
16.5k / 27.9k physics steps/s for 16 sims on 1 / 2 threads): ``rollout`` is open-loop over a fixed control
sequence, so a closed-loop policy would pay a state copy per env and step. ``Batch`` steps per-sim parameter
rows as fast as raw ``mj_step``, but a height field is asset data it cannot expand, so per-env rough terrains
would need a model per sim. The thread pool keeps the simulation MuJoCo's own, bit-identical to a plain loop,
and lets every env carry its own height field.
"""

from __future__ import annotations

import copy
import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import ClassVar

import mujoco
import numpy as np

from coevo.config import option
from coevo.errors import InputError
from coevo.morphology.triad import MuscleParams
from coevo.sim.assist import BalanceAssist
from coevo.sim.terrain import (
    KINDS,
    heights,
    hfield_slice,
    parse_terrain,
    place_terrain_geom,
    terrain_spec,
    varies_per_reset,
)

log = logging.getLogger("coevo.sim")


def _log_mujoco_warning(message: str) -> None:
    log.warning("MuJoCo: %s", message.strip())


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to the ``coevo.sim`` logger instead of a MUJOCO_LOG.TXT in the working directory.

    Only where nobody installed a handler before: a diverging sim is counted by the batch, not written to a file.
    """
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_log_mujoco_warning)


_DIVERGED = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


def _finish_step(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """End a control step: what observations read at the current state; the next mj_step2 continues from it."""
    mujoco.mj_step1(model, data)
    mujoco.mj_fwdActuation(model, data)


@dataclass(frozen=True)
class SimConfig:
    """The simulation batch."""

    num_envs: int = option(16, "simulations in the batch", ge=1)
    threads: int = option(2, "threads stepping them (MuJoCo releases the GIL)", ge=1)
    seed: int = option(0, "env i draws its terrains from seed + i", ge=0)


#: The stream of an env's generator that draws its terrain kind in a mix (its heights keep MyoSuite's stream).
_KIND_STREAM = 1


class SimBatch:
    """N simulations with per-env designs and terrains, stepped on ``threads`` threads.

    ``terrain`` is one terrain or a mix (:func:`coevo.sim.terrain.parse_terrain`). In a mix each env draws its
    kind at every reset from the mix's weights, with a generator of its own (seeded from ``seed + i``, a stream
    apart from the one its heights come from), and gets that kind's height field (MyoSuite's generation for it),
    terrain geom placement and termination rule (:attr:`knee_rule`). :meth:`pin_kinds` fixes each env's kind
    instead (evaluation splits its episodes evenly over a mix). One terrain behaves exactly as before mixes.
    """

    #: Fields gathered into (N, ...) arrays after every step.
    FIELDS: ClassVar[tuple[str, ...]] = (
        "qpos", "qvel", "act", "xpos", "xipos", "xquat", "cvel",
        "actuator_length", "actuator_velocity", "actuator_force",
    )  # fmt: skip

    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        terrain: str = "walk",
        threads: int = 1,
        seed: int = 0,
        random_terrain_scale: bool = False,
    ) -> None:
        if num_envs < 1:
            raise InputError(f"num_envs must be >= 1, got {num_envs}")
        if threads < 1:
            raise InputError(f"threads must be >= 1, got {threads}")
        self.mix = parse_terrain(terrain)
        self.terrain = terrain_spec(self.mix)
        self.mixed = len(self.mix) > 1
        route_mujoco_warnings()
        self.num_envs = num_envs
        self.params = MuscleParams(model)
        self.fixed_terrain = not random_terrain_scale
        self.threads = min(threads, num_envs)
        self._chunks = [c for c in np.array_split(np.arange(num_envs), self.threads) if len(c)]
        self._chunk_of = np.empty(num_envs, dtype=int)
        for c, ids in enumerate(self._chunks):
            self._chunk_of[ids] = c
        self._models = [copy.copy(model) for _ in self._chunks]
        self._loaded = [-1] * len(self._chunks)  # which env's rows each thread model holds
        self.datas = [mujoco.MjData(model) for _ in range(num_envs)]
        # One generator per env, seeded seed + i: env i draws the same terrains as MyoSuite's env reset(seed + i).
        self.rngs = [np.random.default_rng(seed + i) for i in range(num_envs)]
        self.kind_rngs = [np.random.default_rng([seed + i, _KIND_STREAM]) for i in range(num_envs)]
        first = KINDS.index(next(iter(self.mix)))
        self.kinds = np.full(num_envs, first)  # each env's terrain kind now, an index into KINDS
        self._pinned: np.ndarray | None = None
        self._kind_p = np.array([self.mix.get(k, 0.0) for k in KINDS])
        self.triads = np.ones((num_envs, self.params.n_muscles, 3))
        self.gain = np.broadcast_to(self.params.base_gain, (num_envs, *self.params.base_gain.shape)).copy()
        self.bias = np.broadcast_to(self.params.base_bias, (num_envs, *self.params.base_bias.shape)).copy()
        self._hf, nrow, ncol = hfield_slice(model)
        self._hfield_shape = (nrow, ncol)
        self.hfields: np.ndarray | None = None  # (N, nrow*ncol) where terrains are drawn per env and reset
        if self.mixed or varies_per_reset(self.terrain, self.fixed_terrain):
            self.hfields = np.zeros((num_envs, nrow * ncol), dtype=model.hfield_data.dtype)
        # Ground that never changes (flat, fixed hilly and stairs) is drawn once per kind.
        self._fixed_ground = {
            k: heights(k, None, nrow, ncol) for k in self.mix if not varies_per_reset(k, self.fixed_terrain)
        }
        # Each kind's terrain geom placement (shown or hidden below the floor), loaded with an env in a mix.
        self._geom = model.geom("terrain").id
        self._placement = {}
        for k in self.mix:
            probe = copy.copy(model)
            place_terrain_geom(probe, k)
            g = self._geom
            self._placement[k] = (probe.geom_pos[g].copy(), probe.geom_rgba[g].copy(), int(probe.geom_contype[g]),
                                  int(probe.geom_conaffinity[g]))  # fmt: skip
        for m in self._models:
            if self.hfields is None:
                m.hfield_data[self._hf] = self._fixed_ground[self.terrain]
            place_terrain_geom(m, next(iter(self.mix)))
        self._placed = [first] * len(self._models)  # the kind whose placement each thread model holds
        self._pool = ThreadPoolExecutor(self.threads) if self.threads > 1 else None
        self.assist: BalanceAssist | None = None
        self.assist_strength = 0.0

    def set_assist(self, assist: BalanceAssist | None, strength: float) -> None:
        """Balance assistance (:mod:`coevo.sim.assist`) at ``strength`` from the next control step; 0 or None: none."""
        if assist is None or strength == 0:
            if self.assist is not None and self.assist_strength:
                for d in self.datas:
                    self.assist.apply(d, 0.0)
            strength = 0.0
        self.assist, self.assist_strength = assist, float(strength)

    def close(self) -> None:
        """Stop the thread pool."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def model(self, i: int) -> mujoco.MjModel:
        """The model env ``i`` is stepped with, holding its rows and height field (its thread's model)."""
        c = self._chunk_of[i]
        m = self._models[c]
        if self._loaded[c] != i:
            m.actuator_gainprm[:] = self.gain[i]
            m.actuator_biasprm[:] = self.bias[i]
            if self.hfields is not None:
                m.hfield_data[self._hf] = self.hfields[i]
            if self.mixed and self._placed[c] != self.kinds[i]:
                g = self._geom
                pos, rgba, contype, conaffinity = self._placement[KINDS[self.kinds[i]]]
                m.geom_pos[g], m.geom_rgba[g] = pos, rgba
                m.geom_contype[g], m.geom_conaffinity[g] = contype, conaffinity
                self._placed[c] = int(self.kinds[i])
            self._loaded[c] = i
        return m

    @property
    def hfield_shape(self) -> tuple[int, int]:
        """Rows and columns of the height field."""
        return self._hfield_shape

    def ground_data(self, env_ids: np.ndarray) -> np.ndarray:
        """(len, nrow*ncol) the height-field data each of ``env_ids`` stands on."""
        if self.hfields is not None:
            return self.hfields[env_ids]
        ground = self._fixed_ground[self.terrain]
        return np.broadcast_to(ground, (len(env_ids), ground.size))

    @property
    def knee_rule(self) -> np.ndarray:
        """(N,) bool: the envs on a terrain (not flat walking), where the terrains' knee-height rule ends episodes."""
        return self.kinds != KINDS.index("walk")

    def kind_names(self, env_ids: np.ndarray | None = None) -> list[str]:
        """The terrain kind of each env (of ``env_ids``) now."""
        kinds = self.kinds if env_ids is None else self.kinds[env_ids]
        return [KINDS[k] for k in kinds]

    def pin_kinds(self, kinds: list[str] | None) -> None:
        """From the next reset env i stands on ``kinds[i]`` (each a kind of the mix); ``None``: drawn again."""
        if kinds is None:
            self._pinned = None
            return
        if len(kinds) != self.num_envs or any(k not in self.mix for k in kinds):
            raise InputError(f"pin_kinds: {self.num_envs} kinds of the mix {self.terrain} needed, got {kinds!r}")
        self._pinned = np.array([KINDS.index(k) for k in kinds])

    def reseed(self, seed: int) -> None:
        """Env i draws its terrains (and in a mix its kinds) from ``seed + i`` again, as if built with that seed."""
        self.rngs = [np.random.default_rng(seed + i) for i in range(self.num_envs)]
        self.kind_rngs = [np.random.default_rng([seed + i, _KIND_STREAM]) for i in range(self.num_envs)]

    def hfield(self, i: int) -> np.ndarray:
        """Env ``i``'s height field (nrow*ncol,)."""
        if self.hfields is not None:
            return self.hfields[i]
        return self._models[self._chunk_of[i]].hfield_data[self._hf]

    def set_designs(self, triads: np.ndarray, env_ids: np.ndarray) -> None:
        """Designs (len(env_ids), n_muscles, 3) for those envs (they take effect at the envs' next physics step)."""
        gain, bias = self.params.rows(triads)
        self.gain[env_ids] = gain
        self.bias[env_ids] = bias
        self.triads[env_ids] = triads
        for c, i in enumerate(self._loaded):
            if i in env_ids:
                self._loaded[c] = -1  # reload on next use

    def reset(self, env_ids: np.ndarray, keyframe: int, random_start: bool = False) -> None:
        """New terrain draw and the keyframe state, as MyoSuite's reset (then a forward pass and mj_step1).

        ``random_start`` is MyoSuite's ``reset_type="random"``, drawn from env i's generator after its terrain as
        MyoSuite draws from its ``np_random``: keyframe ``keyframe`` or ``keyframe + 1`` (even odds), then every qpos
        but the root's height and rotation plus N(0, 0.02); the velocities are the keyframe's.
        """
        for i in env_ids:
            if self.mixed:
                if self._pinned is not None:
                    self.kinds[i] = self._pinned[i]
                else:
                    self.kinds[i] = self.kind_rngs[i].choice(len(KINDS), p=self._kind_p)
            if self.hfields is not None:
                kind = KINDS[self.kinds[i]]
                fixed = self._fixed_ground.get(kind)
                self.hfields[i] = fixed if fixed is not None else heights(kind, self.rngs[i], *self._hfield_shape,
                                                                         self.fixed_terrain)  # fmt: skip
                self._loaded[self._chunk_of[i]] = -1
            if random_start:
                rng = self.rngs[i]
                key = keyframe if rng.uniform() < 0.5 else keyframe + 1
                mujoco.mj_resetDataKeyframe(self.model(i), self.datas[i], key)
                qpos = self.datas[i].qpos
                jitter = rng.normal(0.0, 0.02, size=qpos.shape)
                jitter[2:7] = 0.0  # the root's height and rotation stay the keyframe's
                qpos += jitter
            else:
                mujoco.mj_resetDataKeyframe(self.model(i), self.datas[i], keyframe)
        self.refresh(env_ids)  # the first physics step's first half, at the reset state

    def refresh(self, env_ids: np.ndarray) -> None:
        """Recompute the current state of ``env_ids`` after their rows changed (a forward pass and mj_step1).

        After :meth:`reset`, this gives exactly the state a reset with the new rows would have given.
        """
        for i in env_ids:
            m, d = self.model(i), self.datas[i]
            mujoco.mj_forward(m, d)
            mujoco.mj_step1(m, d)

    def _step_chunk(self, ids: np.ndarray, ctrl: np.ndarray, nstep: int) -> None:
        for i in ids:
            m, d = self.model(i), self.datas[i]
            d.ctrl[:] = ctrl[i]  # between mj_step1 and mj_step2, as MuJoCo allows
            if self.assist_strength:
                self.assist.apply(d, self.assist_strength)
            mujoco.mj_step2(m, d)
            if nstep > 1:
                mujoco.mj_step(m, d, nstep - 1)
            _finish_step(m, d)

    def step(self, ctrl: np.ndarray, nstep: int) -> None:
        """Hold ``ctrl`` (N, nu) for ``nstep`` physics steps in every env."""
        if self._pool is None:
            self._step_chunk(self._chunks[0], ctrl, nstep)
            return
        for f in [self._pool.submit(self._step_chunk, c, ctrl, nstep) for c in self._chunks]:
            f.result()

    def gather(self, env_ids: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Current state and derived quantities of ``env_ids`` (default all), as (len, ...) arrays."""
        datas = self.datas if env_ids is None else [self.datas[i] for i in env_ids]
        out = {}
        for name in self.FIELDS:
            first = getattr(datas[0], name)
            arr = np.empty((len(datas), *first.shape))
            for j, d in enumerate(datas):  # row assignment: several times cheaper than np.stack for small N
                arr[j] = getattr(d, name)
            out[name] = arr
        return out

    def diverged(self, state: dict[str, np.ndarray]) -> np.ndarray:
        """(N,) envs whose simulation went unstable: MuJoCo's bad-state warnings or non-finite state/activation.

        MuJoCo resets a sim whose accelerations blow up and raises a warning, so the warning counters
        (zeroed by our reset) are checked as well as finiteness.
        """
        finite = np.isfinite(state["qpos"].sum(1) + state["qvel"].sum(1) + state["act"].sum(1))
        warned = [
            d.warning[_DIVERGED[0]].number + d.warning[_DIVERGED[1]].number + d.warning[_DIVERGED[2]].number > 0
            for d in self.datas
        ]
        return ~finite | np.array(warned)
