"""Left/right mirror of MyoLeg: states, observations, excitations and bodies, for rsl-rl's symmetry extension.

The mirror is the reflection of the world through the sagittal plane (world x, the lateral axis, negated). On the
model it swaps every ``_r`` joint, muscle and foot with its ``_l`` partner; negates the lateral components of
positions and linear velocities; maps the free root's and the torso's orientations and the root's angular velocity
(a pseudo-vector, in the root's own frame) as reflections do; and shifts the gait phase by half a period, since
MyoSuite's target hip gait is the left leg's half a period after the right's. Each joint's sign comes from the
model's own joint axes in the standing keyframe (hinge axes are pseudo-vectors, slide axes true vectors), so
nothing about MyoLeg's axis conventions is assumed; for MyoLeg every partner maps with sign +1.

Everything the mirror does is a signed permutation except the phase, so it costs an index and a multiply. For a
symmetric body the mirrored state is a state of the same body; for an asymmetric one it is a state of the mirrored
body, which the mirrored ``design`` observation describes. :func:`augment` is the function rsl-rl's ``Symmetry``
calls (``train.symmetry``).
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import torch
from tensordict import TensorDict

from coevo.sim.task import WalkTask

_REFLECT = np.diag([-1.0, 1.0, 1.0])  # world x is MyoLeg's lateral axis


def _partner(name: str) -> str:
    if name.endswith("_r"):
        return name[:-2] + "_l"
    if name.endswith("_l"):
        return name[:-2] + "_r"
    return name


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _lateral_axis(rest: np.ndarray) -> np.ndarray:
    """The body axis that is the world's lateral axis when the body is at rest (orientation ``rest``)."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, rest)
    axis = mat.reshape(3, 3).T @ np.array([1.0, 0.0, 0.0])
    nearest = np.round(axis)
    if np.abs(nearest).sum() != 1 or np.abs(axis - nearest).max() > 0.01:
        raise ValueError(f"mirror: no body axis is lateral at rest (world x is {np.round(axis, 3)} in the body)")
    return nearest


def _quat_map(rest: np.ndarray) -> np.ndarray:
    """The 4×4 signed permutation taking an orientation to its mirror, for a body whose rest orientation is ``rest``.

    A reflection is minus a half turn about its normal, so the mirror of R (body to world) is
    M R M_b = Rx(π) R Rb(π), b the body's lateral axis: in quaternions q' = (0, e_x) ⊗ q ⊗ (0, e_b), linear in q.
    Of q' and −q' (the same rotation) the sign that keeps the rest orientation's quaternion is taken, as MyoSuite's
    balance reward compares quaternions, not rotations.
    """
    left, right = np.array([0.0, 1.0, 0.0, 0.0]), np.array([0.0, *_lateral_axis(rest)])
    matrix = np.array([_quat_mul(_quat_mul(left, e), right) for e in np.eye(4)]).T
    return matrix if (matrix @ rest) @ rest > 0 else -matrix


class Mirror:
    """The mirror of one MyoLeg model: signed permutations of states, observations, excitations and designs."""

    def __init__(self, model: mujoco.MjModel, task: WalkTask) -> None:
        """Derive every index and sign from ``model`` (its names, joint axes and keyframe 0) and ``task.layout``."""
        data = mujoco.MjData(model)
        data.qpos[:] = model.key_qpos[0]
        mujoco.mj_forward(model, data)
        root_axis = _lateral_axis(model.key_qpos[0][3:7])
        q_map = _quat_map(model.key_qpos[0][3:7])
        # The free joint's angular velocity is a pseudo-vector in the root's frame: a half turn about the lateral axis.
        omega_map = 2.0 * np.outer(root_axis, root_axis) - np.eye(3)

        pos = np.zeros((model.nq, model.nq))
        vel = np.zeros((model.nv, model.nv))
        for j in range(model.njnt):
            qa, va = model.jnt_qposadr[j], model.jnt_dofadr[j]
            kind = mujoco.mjtJoint(int(model.jnt_type[j]))
            if kind == mujoco.mjtJoint.mjJNT_FREE:
                pos[qa : qa + 3, qa : qa + 3] = _REFLECT
                pos[qa + 3 : qa + 7, qa + 3 : qa + 7] = q_map
                vel[va : va + 3, va : va + 3] = _REFLECT  # world-frame linear velocity
                vel[va + 3 : va + 6, va + 3 : va + 6] = omega_map
                continue
            if kind not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                raise ValueError(f"mirror: joint {model.joint(j).name!r} is neither hinge nor slide")
            other = model.joint(_partner(model.joint(j).name)).id
            axis = _REFLECT @ data.xaxis[j]
            if kind == mujoco.mjtJoint.mjJNT_HINGE:
                axis = -axis  # an axis of rotation is a pseudo-vector
            sign = float(np.sign(axis @ data.xaxis[other]))
            if abs(axis @ data.xaxis[other]) < 0.99:
                raise ValueError(f"mirror: joint {model.joint(j).name!r} has no mirrored partner axis")
            pos[model.jnt_qposadr[other], qa] = sign
            vel[model.jnt_dofadr[other], va] = sign
        self.qpos_matrix, self.qvel_matrix = pos, vel
        #: muscle i of the mirrored body is muscle ``muscles[i]`` of this one
        self.muscles = np.array([model.actuator(_partner(model.actuator(i).name)).id for i in range(model.nu)])
        self.design_index = (3 * self.muscles[:, None] + np.arange(3)).reshape(-1)

        at = task.layout
        n = task.obs_dim
        obs = np.zeros((n, n))
        block = {
            "qpos_without_xy": pos[2:, 2:],
            "qvel": vel,
            "com_vel": _REFLECT[:2, :2],
            "torso_angle": _quat_map(data.xquat[model.body("torso").id]),
            "height": np.eye(1),
            "phase_var": np.eye(1),  # then shifted, below
            "feet_heights": np.eye(2)[::-1],
            "feet_rel_positions": np.kron(np.eye(2)[::-1], _REFLECT),
        }
        swap = np.eye(model.nu)[self.muscles]
        for key, sl in at.items():
            obs[sl, sl] = block.get(key, swap)
        nonzero = np.abs(obs) > 1e-9
        if not (nonzero.sum(axis=1) == 1).all() or not np.allclose(np.abs(obs[nonzero]), 1.0):
            raise ValueError("mirror: the model's rest frame is not axis-aligned; the mirror is no signed permutation")
        self.obs_index = np.argmax(nonzero, axis=1)
        self.obs_sign = obs[np.arange(n), self.obs_index].astype(np.float32)
        self.phase = at["phase_var"].start
        self.hip_period = task.cfg.hip_period
        # The same indices as tensors, built once: augment runs on every mini-batch.
        self._torch = (torch.as_tensor(self.obs_index), torch.as_tensor(self.obs_sign))
        self._muscles = torch.as_tensor(self.muscles)
        self._design_index = torch.as_tensor(self.design_index)

    # -- states ----------------------------------------------------------------------------------------------
    def state(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The mirrored ``(qpos, qvel)`` (arrays of shape (..., nq) and (..., nv))."""
        return qpos @ self.qpos_matrix.T, qvel @ self.qvel_matrix.T

    def phase_steps(self, steps: np.ndarray | int) -> np.ndarray:
        """Episode steps whose gait phase is the mirror's: half a hip period later."""
        return np.asarray(steps) + self.hip_period // 2

    # -- what the learner sees -------------------------------------------------------------------------------
    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """Mirror ``policy`` observations (..., obs_dim)."""
        index, sign = self._torch
        out = obs.index_select(-1, index) * sign.to(obs.dtype)
        out[..., self.phase] = torch.remainder(out[..., self.phase] + 0.5, 1.0)
        return out

    def actions(self, actions: torch.Tensor) -> torch.Tensor:
        """Mirror excitations (..., n_muscles)."""
        return actions[..., self._muscles]

    def design(self, design: torch.Tensor) -> torch.Tensor:
        """Mirror ``design`` observations (..., n_muscles * 3): the body with its left and right swapped."""
        return design[..., self._design_index]

    def observations(self, obs: TensorDict) -> TensorDict:
        """Mirror every group of an observation batch (``policy``, ``design``, ``terrain``).

        The ``terrain`` group is its own mirror: the kind does not change, and the scan runs along the walking
        direction through the pelvis, which the reflection keeps (exact for walk, hilly and stair, whose ground is
        the same across the lateral axis; for rough, the mirrored scan would lie on the mirrored ground).
        """
        out = {"policy": self.policy(obs["policy"])}
        if "design" in obs.keys():
            out["design"] = self.design(obs["design"])
        if "terrain" in obs.keys():
            out["terrain"] = obs["terrain"]
        return TensorDict(out, batch_size=obs.batch_size, device=obs.device)


@functools.cache
def myoleg_mirror() -> Mirror:
    """The mirror of the walking envs' MyoLeg model (built once per process)."""
    from coevo.sim.myoleg import load_model
    from coevo.sim.task import TaskConfig

    model = load_model()
    return Mirror(model, WalkTask(model, TaskConfig(), "walk"))


def augment(
    env: object = None, obs: TensorDict | None = None, actions: torch.Tensor | None = None
) -> tuple[TensorDict | None, torch.Tensor | None]:
    """rsl-rl's ``data_augmentation_func``: each batch followed by its mirror (observations and/or actions)."""
    mirror = getattr(env, "mirror", None) or myoleg_mirror()
    out_obs = None if obs is None else torch.cat([obs, mirror.observations(obs)], dim=0)
    out_act = None if actions is None else torch.cat([actions, mirror.actions(actions)], dim=0)
    return out_obs, out_act
