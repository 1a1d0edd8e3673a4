"""The muscle triad (σ strength, ν velocity, κ stiffness) and how it maps onto MuJoCo's muscle parameters.

A *design* at the muscle level is an array ``triads`` of shape ``(..., n_muscles, 3)`` holding the
multipliers (σ, ν, κ) of each muscle; all ones is the unmodified model. :class:`MuscleParams` turns
designs into MuJoCo ``actuator_gainprm``/``actuator_biasprm`` rows, for one live ``MjModel`` or for a
whole batch of designs at once, through one code path (:meth:`MuscleParams.rows`).

MuJoCo's muscle parameter layout, shared by ``gainprm`` and ``biasprm``:
``[0] range_lo, [1] range_hi, [2] F0, [3] scale, [4] lmin, [5] lmax, [6] vmax, [7] fpmax, [8] fvmax``.
The active term reads gainprm [0, 1, 2, 4, 5, 6, 8], the passive term biasprm [0, 1, 2, 5, 7].

- σ scales F0 in **both** arrays, so active and passive force scale by exactly σ. (A muscle that
  leaves F0 to MuJoCo, F0 < 0, gets ``scale`` multiplied instead: MuJoCo then sets F0 = scale/acc0.)
- ν scales vmax, ``gainprm[6]``; ``biasprm[6]`` is written too so the two arrays stay identical.
- κ scales the **strain** of the passive force-length curve: ``biasprm[5]`` (passive lmax) becomes
  ``1 + (lmax - 1) / κ``. MuJoCo's passive curve depends on L only through (L - 1)/(lmax - 1), so this
  gives exactly ``FP_κ(L) = FP(1 + κ (L - 1))``: the native curve with its strain multiplied by κ, as κ
  multiplies the strain in the paper's exponential ``e^{κ (L - 1)}``. Slack length (L = 1) and the force
  ceiling fpmax stay; the slope at any force level is multiplied by κ. ``gainprm[5]`` (the active
  force-length curve's lmax) is left alone, so κ never touches active force.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from coevo.errors import InputError

#: The triad's parameters, in column order.
PARAMS: tuple[str, ...] = ("sigma", "nu", "kappa")
SYMBOLS: dict[str, str] = {"sigma": "σ", "nu": "ν", "kappa": "κ"}

#: The evolution box, as multipliers of the model's own values: the one place these numbers live.
BOUNDS: dict[str, tuple[float, float]] = {"sigma": (0.5, 1.5), "nu": (0.5, 1.5), "kappa": (0.5, 2.0)}
LOWER = np.array([BOUNDS[p][0] for p in PARAMS])
UPPER = np.array([BOUNDS[p][1] for p in PARAMS])

# MuJoCo muscle parameter indices (gainprm and biasprm share the layout).
RANGE_LO, RANGE_HI, F0, SCALE, LMIN, LMAX, VMAX, FPMAX, FVMAX = range(9)


class DesignError(InputError):
    """A design vector or triad array is malformed (shape, NaN/inf) or outside the box in strict mode."""


def param_index(name: str) -> int:
    """Column of a triad parameter, with a clear error for an unknown name."""
    try:
        return PARAMS.index(name)
    except ValueError:
        raise DesignError(f"unknown muscle parameter {name!r}; choose from {', '.join(PARAMS)}") from None


@dataclass(frozen=True)
class Clipped:
    """Triads clipped into the box, with how far outside they were (a fact about the design)."""

    triads: np.ndarray
    """(..., n_muscles, 3) multipliers inside the box."""
    excess: np.ndarray
    """(..., n_muscles, 3) absolute amount removed by clipping (0 where inside)."""

    @property
    def clip_l1(self) -> np.ndarray:
        """Total clipped amount per design, shape (...)."""
        return self.excess.sum(axis=(-1, -2))

    @property
    def clip_max(self) -> np.ndarray:
        """Largest single clipped amount per design, shape (...)."""
        return self.excess.max(axis=(-1, -2), initial=0.0)


def clip_triads(triads: np.ndarray, muscle_names: Sequence[str], strict: bool = False) -> Clipped:
    """Clip per-muscle triads into :data:`BOUNDS`; in strict mode, raise naming the first offender."""
    triads = np.asarray(triads, dtype=float)
    if triads.shape[-2:] != (len(muscle_names), 3):
        raise DesignError(f"triads must have shape (..., {len(muscle_names)}, 3), got {triads.shape}")
    if not np.isfinite(triads).all():
        bad = np.argwhere(~np.isfinite(triads))[0]
        raise DesignError(f"design is not finite: {PARAMS[bad[-1]]} of muscle {muscle_names[bad[-2]]!r}")
    clipped = np.clip(triads, LOWER, UPPER)
    excess = np.abs(triads - clipped)
    if strict and (excess > 0).any():
        where = np.argwhere(excess > 0)[0]
        m, p = where[-2], where[-1]
        lo, hi = BOUNDS[PARAMS[p]]
        raise DesignError(
            f"design outside the box: {PARAMS[p]} of muscle {muscle_names[m]!r} is {triads[tuple(where)]:.6g}, "
            f"allowed [{lo}, {hi}]"
        )
    return Clipped(clipped, excess)


def passive_force_length(length: np.ndarray, lmax: np.ndarray, fpmax: np.ndarray) -> np.ndarray:
    """MuJoCo's native passive force-length curve FP(L), in units of F0.

    0 for L <= 1, half-quadratic up to b = (1 + lmax)/2, then linear with the slope it reached at b.
    """
    length, lmax, fpmax = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (length, lmax, fpmax)))
    b = 0.5 * (1.0 + lmax)
    x = (length - 1.0) / np.maximum(b - 1.0, mujoco.mjMINVAL)
    return np.where(length <= 1.0, 0.0, np.where(length <= b, fpmax * 0.5 * x * x, fpmax * (x - 0.5)))


def passive_lmax(base_lmax: np.ndarray, kappa: np.ndarray) -> np.ndarray:
    """The κ mapping: passive lmax that scales the curve's strain by κ (see the module docstring)."""
    return 1.0 + (np.asarray(base_lmax) - 1.0) / np.asarray(kappa)


def native_force(
    kind: str, row: np.ndarray, lengthrange: np.ndarray, acc0: float, norm_length: np.ndarray, velocity: float = 0.0
) -> np.ndarray:
    """MuJoCo's own muscle curve for one muscle parameter ``row`` at normalised lengths, in N (positive).

    ``kind`` "passive" is mju_muscleBias; "active" is mju_muscleGain at full activation and ``velocity`` (L0/s).
    """
    prm = np.ascontiguousarray(row[:9], dtype=float)
    lo, hi = prm[RANGE_LO], prm[RANGE_HI]
    l0 = (lengthrange[1] - lengthrange[0]) / max(hi - lo, mujoco.mjMINVAL)
    lr = np.ascontiguousarray(lengthrange, dtype=float)
    out = []
    for L in np.atleast_1d(norm_length):
        length = lengthrange[0] + (L - lo) * l0
        if kind == "passive":
            out.append(-mujoco.mju_muscleBias(length, lr, acc0, prm))
        else:
            out.append(-mujoco.mju_muscleGain(length, velocity * l0, lr, acc0, prm))
    return np.array(out)


def normalized_length(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Each muscle's normalised length L (1 = optimal fibre length), as MuJoCo's muscle model sees it."""
    prm = model.actuator_gainprm
    lr = model.actuator_lengthrange
    l0 = (lr[:, 1] - lr[:, 0]) / np.maximum(prm[:, RANGE_HI] - prm[:, RANGE_LO], mujoco.mjMINVAL)
    return prm[:, RANGE_LO] + (data.actuator_length - lr[:, 0]) / np.maximum(l0, mujoco.mjMINVAL)


def muscle_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """The model's actuator names in actuator order: its muscles, as every design and observation orders them."""
    return tuple(model.actuator(i).name for i in range(model.nu))


class MuscleParams:
    """The unmodified muscle parameter rows of a model, and designs applied to them.

    Keeps the base rows so designs never compound: applying σ = 1.2 twice gives 1.2, not 1.44.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        muscle = model.actuator_gaintype == mujoco.mjtGain.mjGAIN_MUSCLE
        if not muscle.all():
            names = [model.actuator(i).name for i in np.flatnonzero(~muscle)]
            raise DesignError(f"every actuator must be a MuJoCo muscle; not muscles: {', '.join(names)}")
        self.muscle_names = muscle_names(model)
        self.base_gain = model.actuator_gainprm.copy()
        self.base_bias = model.actuator_biasprm.copy()

    @property
    def n_muscles(self) -> int:
        """Number of muscles (= actuators)."""
        return len(self.muscle_names)

    def rows(self, triads: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(gainprm, biasprm)`` rows for designs ``triads`` (..., n_muscles, 3), inside the box.

        The leading dimensions are kept: one design gives (n_muscles, 10) arrays, N designs (N, n_muscles, 10).
        """
        triads = np.asarray(triads, dtype=float)
        if triads.shape[-2:] != (self.n_muscles, 3):
            raise DesignError(f"triads must have shape (..., {self.n_muscles}, 3), got {triads.shape}")
        sigma, nu, kappa = triads[..., 0], triads[..., 1], triads[..., 2]
        lead = triads.shape[:-1]
        gain = np.broadcast_to(self.base_gain, lead + self.base_gain.shape[-1:]).copy()
        bias = np.broadcast_to(self.base_bias, lead + self.base_bias.shape[-1:]).copy()
        explicit_f0 = self.base_gain[:, F0] > 0
        for arr, base in ((gain, self.base_gain), (bias, self.base_bias)):
            arr[..., F0] = np.where(explicit_f0, base[:, F0] * sigma, base[:, F0])
            arr[..., SCALE] = np.where(explicit_f0, base[:, SCALE], base[:, SCALE] * sigma)
            arr[..., VMAX] = base[:, VMAX] * nu
        bias[..., LMAX] = passive_lmax(self.base_bias[:, LMAX], kappa)
        return gain, bias

    def apply(self, model: mujoco.MjModel, triads: np.ndarray) -> None:
        """Write one design (n_muscles, 3) into a live model (no recompile)."""
        gain, bias = self.rows(triads)
        if gain.ndim != 2:
            raise DesignError(f"apply() takes one design of shape ({self.n_muscles}, 3), got {np.shape(triads)}")
        model.actuator_gainprm[:] = gain
        model.actuator_biasprm[:] = bias
