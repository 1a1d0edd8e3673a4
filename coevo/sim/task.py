"""Walking tasks: observation, reward and termination of MyoSuite 3.0.0's MyoLeg walking envs, vectorised.

Every function works on a batch: arrays with a leading env axis, gathered from N simulations. The formulas
are those of ``myosuite/envs/myo/tasks/basic/leg/walk.py`` (``LegWalkEnvV0`` / ``LegTerrainEnvV0``) and
``myosuite/terms/base_reward.py`` (``walk_env_reward``), so coevo's numbers match MyoSuite's (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from coevo.config import option, section

#: Observation layout (name, size), in MyoSuite's order: 403 values for MyoLeg.
OBS_KEYS: tuple[str, ...] = (
    "qpos_without_xy",
    "qvel",
    "com_vel",
    "torso_angle",
    "feet_heights",
    "height",
    "feet_rel_positions",
    "phase_var",
    "muscle_length",
    "muscle_velocity",
    "muscle_force",
    "act",
)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the dense reward terms (MyoSuite's ``DEFAULT_RWD_KEYS_AND_WEIGHTS``; effort is logged only)."""

    vel_reward: float = option(5.0, "forward progress: exp(-(vy*-vy)^2) + exp(-(vx*-vx)^2) of the COM velocity")
    done: float = option(-100.0, "termination (fall, tilt, knee) penalty")
    cyclic_hip: float = option(-10.0, "distance of hip flexion from a periodic target gait")
    ref_rot: float = option(10.0, "balance: exp(-5 |root quat - upright quat|)")
    joint_angle_rew: float = option(5.0, "balance: exp(-5 mean |hip adduction, rotation|)")
    act_mag: float = option(0.0, "effort: |activation| / n_muscles (MyoSuite logs it with weight 0)")


@dataclass(frozen=True)
class TaskConfig:
    """Task parameters; the defaults are MyoSuite's registered values for all four walking envs."""

    frame_skip: int = option(10, "physics steps per control step (1 ms each)", ge=1)
    max_episode_steps: int = option(1000, "control steps before a time-out", ge=1)
    min_height: float = option(0.8, "terminate when the COM is below this height (m)")
    max_rot: float = option(0.8, "terminate when |R(root)[0,0]| exceeds this", ge=0.0, le=1.0)
    knee_height: float = option(0.61, "terrains: terminate when COM height above mean foot height is below this")
    hip_period: int = option(100, "control steps of one period of the target hip gait", ge=1)
    target_x_vel: float = option(0.0, "target COM velocity along x (m/s)")
    target_y_vel: float = option(1.2, "target COM velocity forward (m/s, the body walks towards world -y)")
    reset_keyframe: int = option(2, "keyframe every episode starts from (2 = MyoSuite's 'init' reset)", ge=0)
    random_start: bool = option(
        False,
        "MyoSuite's 'random' reset: each episode starts from keyframe reset_keyframe or the next (even odds), every "
        "qpos but the root's height and rotation jittered by N(0, 0.02); false: MyoSuite's 'init' (one start)",
    )
    random_terrain_scale: bool = option(
        False, "hilly/stair: draw the terrain scale per reset (MyoSuite 'fixed' = false)"
    )
    terrain_obs: bool | None = option(
        None, "the terrain observation group (kind one-hot, height scan ahead); null: on for a mix, off for one terrain"
    )
    scan_points: int = option(8, "height scan: points ahead of the pelvis along the walking direction", ge=1)
    scan_spacing: float = option(0.2, "height scan: metres between its points (the first this far ahead)", gt=0)
    reward: RewardWeights = section(RewardWeights)


class WalkTask:
    """Indices and constants of one model, and the batched observation/reward/termination functions."""

    def __init__(self, model: mujoco.MjModel, cfg: TaskConfig, terrain: str) -> None:
        self.cfg = cfg
        self.terrain = terrain
        self.dt = float(model.opt.timestep * cfg.frame_skip)
        self.mass = model.body_mass.copy()
        self.torso = model.body("torso").id
        self.pelvis = model.body("pelvis").id
        self.talus_l = model.body("talus_l").id
        self.talus_r = model.body("talus_r").id

        def qadr(name: str) -> int:
            return int(model.jnt_qposadr[model.joint(name).id])

        self.hip_flex = (qadr("hip_flexion_l"), qadr("hip_flexion_r"))
        self.hip_angles = [qadr(n) for n in ("hip_adduction_l", "hip_adduction_r", "hip_rotation_l", "hip_rotation_r")]
        # MyoSuite's target_rot=None: the upright orientation of keyframe 0.
        self.target_rot = model.key_qpos[0][3:7].copy()
        self.nu = model.nu
        sizes = dict(zip(OBS_KEYS, (model.nq - 2, model.nv, 2, 4, 2, 1, 6, 1, *[model.nu] * 4), strict=True))
        offsets = np.cumsum([0, *sizes.values()])
        #: Where each named part of the observation lies: ``obs[:, task.layout["act"]]``.
        self.layout: dict[str, slice] = {
            k: slice(int(a), int(b)) for k, a, b in zip(sizes, offsets[:-1], offsets[1:], strict=True)
        }
        self.obs_dim = int(offsets[-1])

    def observe(self, s: dict[str, np.ndarray], steps: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Observation (N, obs_dim) float32 from gathered state ``s``, and the float64 quantities rewards use."""
        m = self.mass[None, :, None]
        total = self.mass.sum()
        com = (m * s["xipos"]).sum(axis=1) / total
        com_vel = (m * -s["cvel"][:, :, 3:5]).sum(axis=1) / total
        xpos = s["xpos"]
        feet = xpos[:, [self.talus_l, self.talus_r], 2]
        phase = ((steps / self.cfg.hip_period) % 1).astype(np.float32)
        # Filled part by part (float64 parts rounded to float32 on assignment, as MyoSuite's final cast does).
        obs = np.empty((len(steps), self.obs_dim), dtype=np.float32)
        at = self.layout
        obs[:, at["qpos_without_xy"]] = s["qpos"][:, 2:]
        obs[:, at["qvel"]] = s["qvel"] * self.dt
        obs[:, at["com_vel"]] = com_vel
        obs[:, at["torso_angle"]] = s["xquat"][:, self.torso]
        obs[:, at["feet_heights"]] = feet
        obs[:, at["height"]] = com[:, 2:3]
        obs[:, at["feet_rel_positions"]] = (xpos[:, [self.talus_l, self.talus_r]] - xpos[:, [self.pelvis]]).reshape(
            -1, 6
        )
        obs[:, at["phase_var"]] = phase[:, None]
        obs[:, at["muscle_length"]] = s["actuator_length"]
        obs[:, at["muscle_velocity"]] = np.minimum(np.maximum(s["actuator_velocity"], -100.0), 100.0)
        obs[:, at["muscle_force"]] = np.minimum(np.maximum(s["actuator_force"] / 1000, -100.0), 100.0)
        obs[:, at["act"]] = s["act"]
        return obs, {"com_vel": com_vel, "height": com[:, 2], "feet": feet, "phase": phase}

    def terminated(
        self, s: dict[str, np.ndarray], q: dict[str, np.ndarray], knee: np.ndarray | None = None
    ) -> np.ndarray:
        """Falls (COM low), tilt (root x-axis turned), and on terrains the knee condition; (N,) bool.

        ``knee`` (N,) bool says which envs the knee condition applies to (a mix: those not on flat ground);
        by default all on a terrain, none on flat walking.
        """
        quat = s["qpos"][:, 3:7]
        r00 = 1.0 - 2.0 * (quat[:, 2] ** 2 + quat[:, 3] ** 2)  # MuJoCo keeps the quaternion normalised
        done = (q["height"] < self.cfg.min_height) | (np.abs(r00) > self.cfg.max_rot)
        if knee is None and self.terrain != "walk":
            done |= q["height"] - q["feet"].mean(axis=1) < self.cfg.knee_height
        elif knee is not None and knee.any():
            done |= knee & (q["height"] - q["feet"].mean(axis=1) < self.cfg.knee_height)
        return done

    def reward_terms(
        self, s: dict[str, np.ndarray], q: dict[str, np.ndarray], done: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Every reward term, (N,) each, before weighting."""
        cfg = self.cfg
        vx, vy = q["com_vel"][:, 0], q["com_vel"][:, 1]
        qpos = s["qpos"]
        # As MyoSuite: the target hip angles are computed in float32 from the float32 phase.
        phase = q["phase"]
        des_l = 0.8 * np.cos(phase * 2.0 * math.pi + math.pi)
        des_r = 0.8 * np.cos(phase * 2.0 * math.pi)
        cyclic = np.sqrt((des_l - qpos[:, self.hip_flex[0]]) ** 2 + (des_r - qpos[:, self.hip_flex[1]]) ** 2)
        return {
            "vel_reward": np.exp(-((cfg.target_y_vel - vy) ** 2)) + np.exp(-((cfg.target_x_vel - vx) ** 2)),
            "done": done.astype(float),
            "cyclic_hip": cyclic,
            "ref_rot": np.exp(-np.sqrt(((5.0 * (qpos[:, 3:7] - self.target_rot)) ** 2).sum(axis=1))),
            "joint_angle_rew": np.exp(-5.0 * np.abs(qpos[:, self.hip_angles]).mean(axis=1)),
            "act_mag": np.sqrt((s["act"] ** 2).sum(axis=1)) / self.nu,
        }

    def reward(self, terms: dict[str, np.ndarray]) -> np.ndarray:
        """The dense reward: weighted sum of the terms."""
        w = self.cfg.reward
        return sum(getattr(w, f.name) * terms[f.name] for f in fields(w))
