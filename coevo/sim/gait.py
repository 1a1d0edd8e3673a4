"""Gait metrics of a MyoLeg motion, from the states a rollout passes through (README: Gait metrics).

A :class:`GaitTrace` holds, per control step, the pelvis position, both feet (the calcaneus bodies) and whether
each foot touches the ground (a contact between the world's geoms — floor or terrain — and the foot's calcaneus
or toes). :func:`gait_metrics` turns it into numbers: forward speed and distance, step and stride frequency,
stride length, duty factor, left/right phase symmetry and how often the legs cross. Forward is the task's
direction, world −y (the walking reward's target COM velocity); left is +x (MyoLeg's left foot sits there).

Steps are counted where the leading foot changes (the sign of the left foot's forward offset from the right),
so they are defined on any terrain and for kinematic motions alike; a stride is two steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

#: Metric names, in the order of the tables' columns (``gait_<name>``).
METRICS = (
    "speed",
    "distance",
    "step_frequency",
    "stride_frequency",
    "stride_length",
    "duty_factor",
    "symmetry",
    "crossed_fraction",
)

FORWARD = np.array([0.0, -1.0, 0.0])
LEFT = np.array([1.0, 0.0, 0.0])
_MIN_OFFSET = 0.02  # m: the feet must be this far apart along the path for one to lead (no chattering at 0)


@dataclass
class GaitTrace:
    """Per-step positions (T, 3) and ground contacts (T,) of one episode, ``dt`` seconds apart."""

    dt: float
    pelvis: list[np.ndarray] = field(default_factory=list)
    foot_l: list[np.ndarray] = field(default_factory=list)
    foot_r: list[np.ndarray] = field(default_factory=list)
    contact_l: list[bool] = field(default_factory=list)
    contact_r: list[bool] = field(default_factory=list)


class GaitProbe:
    """Reads a trace sample from an ``MjData`` of MyoLeg (body ids and foot geoms looked up once)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.pelvis = model.body("pelvis").id
        self.calcn = (model.body("calcn_l").id, model.body("calcn_r").id)
        feet = [{model.body(f"calcn_{s}").id, model.body(f"toes_{s}").id} for s in "lr"]
        self.geom_side = np.full(model.ngeom, -1)  # 0: a left-foot geom, 1: right, -1: neither
        for g in range(model.ngeom):
            for side, bodies in enumerate(feet):
                if model.geom_bodyid[g] in bodies:
                    self.geom_side[g] = side
        self.world_geom = model.geom_bodyid == 0
        self.timestep = float(model.opt.timestep)

    def sample(self, data: mujoco.MjData, trace: GaitTrace) -> None:
        """Append the state of ``data`` to ``trace``."""
        trace.pelvis.append(data.xpos[self.pelvis].copy())
        trace.foot_l.append(data.xpos[self.calcn[0]].copy())
        trace.foot_r.append(data.xpos[self.calcn[1]].copy())
        pairs = data.contact.geom[: data.ncon]
        touching = [False, False]
        if len(pairs):
            a, b = pairs[:, 0], pairs[:, 1]
            for side in (0, 1):
                touching[side] = bool(
                    np.any((self.geom_side[a] == side) & self.world_geom[b])
                    | np.any((self.geom_side[b] == side) & self.world_geom[a])
                )
        trace.contact_l.append(touching[0])
        trace.contact_r.append(touching[1])


def gait_metrics(trace: GaitTrace) -> dict[str, float]:
    """The metrics of one episode (NaN where undefined: e.g. no stride, no symmetry)."""
    pelvis, left, right = (np.asarray(x, dtype=float).reshape(-1, 3) for x in (trace.pelvis, trace.foot_l,
                                                                                trace.foot_r))  # fmt: skip
    n = len(pelvis)
    nan = math.nan
    if n < 2:
        return dict.fromkeys(METRICS, nan)
    duration = (n - 1) * trace.dt
    ahead = pelvis @ FORWARD
    distance = float(ahead[-1] - ahead[0])
    # Which foot leads, with hysteresis so a foot hovering level with the other does not count steps.
    offset = (left - right) @ FORWARD
    lead, changes = 0, []
    for t, o in enumerate(offset):
        side = 1 if o > _MIN_OFFSET else -1 if o < -_MIN_OFFSET else 0
        if side and side != lead:
            if lead:
                changes.append(t)
            lead = side
    steps = len(changes)
    step_frequency = steps / duration
    stride_frequency = step_frequency / 2
    # Stride timing from the first to the last change: robust to partial cycles at the ends.
    if steps >= 2:
        stride_frequency = (steps - 1) / 2 / ((changes[-1] - changes[0]) * trace.dt)
        step_frequency = 2 * stride_frequency
    stride_length = distance / duration / stride_frequency if steps >= 2 else nan
    contacts = np.asarray([trace.contact_l, trace.contact_r], dtype=float)
    return {
        "speed": distance / duration,
        "distance": distance,
        "step_frequency": float(step_frequency),
        "stride_frequency": float(stride_frequency),
        "stride_length": float(stride_length),
        "duty_factor": float(contacts.mean()),
        "symmetry": _symmetry(left @ FORWARD - ahead, right @ FORWARD - ahead, stride_frequency, trace.dt)
        if steps >= 2
        else nan,
        "crossed_fraction": float(np.mean((left - right) @ LEFT < 0)),
    }


def _symmetry(left: np.ndarray, right: np.ndarray, stride_frequency: float, dt: float) -> float:
    """Correlation of the left foot's path with the right's half a stride later: 1 for mirrored legs."""
    lag = int(round(0.5 / stride_frequency / dt))
    if lag <= 0 or lag >= len(left) - 2:
        return math.nan
    a, b = left[:-lag], right[lag:]
    if a.std() < 1e-9 or b.std() < 1e-9:
        return math.nan
    return float(np.corrcoef(a, b)[0, 1])


def mean_metrics(per_episode: list[dict[str, float]]) -> dict[str, float]:
    """Each metric's mean over episodes, ignoring the episodes where it is undefined (NaN if it is for all)."""
    out = {}
    for k in METRICS:
        values = [e[k] for e in per_episode if math.isfinite(e[k])]
        out[k] = float(np.mean(values)) if values else math.nan
    return out
