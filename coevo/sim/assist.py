"""Balance assistance: virtual forces on the pelvis that hold the body up while a controller learns to.

A curriculum after Yu, Turk & Liu (2018, "Learning symmetric and low-energy locomotion"), who trained walking
with a mirror loss and a virtual assistant whose forces fade out during training. coevo's controllers learn to
step forward but fall *sideways* (README, "How it falls"), so the assistant here acts against lateral drift and the
trunk's tilt only: a spring-damper pulling the pelvis back towards the line it started on (world x, across the
walking direction) and a spring-damper turning the trunk upright (roll and pitch; yaw and forward motion are left
alone, so it neither propels nor steers). The wrench is computed from the state at the start of each control
step and held for its physics steps, like the excitations.

It changes the physics, never the task: reward, termination and observation stay MyoSuite's, so a return earned
while assisted is not comparable with one earned without. It is a named option of ``train`` (``train.assist``),
off by default, and only ``coevo train`` uses it; evaluation, sweeps and studies never assist.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coevo.config import option
from coevo.errors import InputError


@dataclass(frozen=True)
class AssistConfig:
    """The balance-assistance curriculum (off by default; see :mod:`coevo.sim.assist`)."""

    strength: float = option(0.0, "share of the gains below at the run's start (0: off, the default)", ge=0)
    until: float = option(0.5, "share of the run's iterations after which it is gone (it fades linearly)", gt=0, le=1)
    lateral_stiffness: float = option(1000.0, "N/m pulling the pelvis back to its starting line (world x)", ge=0)
    lateral_damping: float = option(200.0, "N s/m against the pelvis's lateral velocity", ge=0)
    upright_stiffness: float = option(500.0, "N m/rad turning the trunk upright (roll and pitch)", ge=0)
    upright_damping: float = option(50.0, "N m s/rad against the trunk's roll and pitch rates", ge=0)

    def strength_at(self, iteration: int, total: int) -> float:
        """The strength during ``iteration`` (0-based) of a run of ``total``: linear from ``strength`` to 0."""
        if self.strength == 0:
            return 0.0
        return self.strength * max(0.0, 1.0 - iteration / (self.until * total))


class BalanceAssist:
    """The assistant's wrench on MyoLeg's pelvis for one model (its free root joint and rest orientation)."""

    def __init__(self, model: mujoco.MjModel, cfg: AssistConfig, keyframe: int) -> None:
        root = model.joint("root")
        if int(root.type[0]) != mujoco.mjtJoint.mjJNT_FREE:
            raise InputError("balance assistance needs the model's root joint to be free")
        self.cfg = cfg
        self.pelvis = model.body("pelvis").id
        q0 = model.key_qpos[keyframe][3:7]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, q0)
        # The root frame's axis that points up at the keyframe: "upright" is that axis along world z again.
        self._up = tuple((rot.reshape(3, 3).T @ np.array([0.0, 0.0, 1.0])).tolist())
        self._rot = np.empty(9)

    def apply(self, data: mujoco.MjData, strength: float) -> None:
        """Set ``data.xfrc_applied`` on the pelvis for the coming control step (``strength`` 0 zeroes it)."""
        wrench = data.xfrc_applied[self.pelvis]
        if strength == 0:
            wrench[:] = 0.0
            return
        # Scalar arithmetic on Python floats: numpy's per-call overhead on 3-vectors cost 7 % of a control step.
        c = self.cfg
        mujoco.mju_quat2Mat(self._rot, data.qpos[3:7])
        r = self._rot.tolist()
        u0, u1, u2 = self._up
        x, _, _, _, _, _, _ = data.qpos[:7].tolist()
        vx, _, _, w0, w1, w2 = data.qvel[:6].tolist()  # a free joint's angular velocity is in its body frame
        up_x = r[0] * u0 + r[1] * u1 + r[2] * u2
        up_y = r[3] * u0 + r[4] * u1 + r[5] * u2
        omega_x = r[0] * w0 + r[1] * w1 + r[2] * w2  # world roll and pitch rates; yaw is the controller's
        omega_y = r[3] * w0 + r[4] * w1 + r[5] * w2
        # up × ẑ = (up_y, −up_x, 0) has the length sin(tilt) and turns up towards ẑ about a horizontal axis.
        wrench[:] = (
            -strength * (c.lateral_stiffness * x + c.lateral_damping * vx),
            0.0,
            0.0,
            strength * (c.upright_stiffness * up_y - c.upright_damping * omega_x),
            strength * (-c.upright_stiffness * up_x - c.upright_damping * omega_y),
            0.0,
        )
