"""Design spaces: a latent z decoded into per-muscle triads.

Every space is linear over per-group parameters: Θ(z) = Θ̄ + B z, clipped into the box, then expanded from
groups to muscles. Θ̄ is all ones (the unmodified body); Θ stacks the evolved parameters parameter-major,
[σ over groups, ν over groups, κ over groups] (only those evolved); parameters not evolved stay 1.

- **fixed**: no parameters, B is empty (0-D): the unmodified body.
- **direct**: every muscle × the chosen parameters, no symmetry, B = I (240-D for the full triad).
- **spectral**: B = blockdiag(V_k, …) with one V_k block per evolved parameter (15-D for k = 5 and the
  full triad), over symmetric groups or, without symmetry, over every muscle.

Latent bounds: z_j ∈ [Σ_i min(B_ij a_i, B_ij b_i), Σ_i max(B_ij a_i, B_ij b_i)] with [a_i, b_i] = box − 1 for
the parameter of row i. For any Θ in the box, z_j = B_jᵀ (Θ − Θ̄) (B has orthonormal columns) lies in that
interval, so every in-box design of the spanned subspace is reachable; for ``direct`` the latent box is the
parameter box itself.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from coevo.config import ConfigError, option
from coevo.errors import InputError
from coevo.location import Location
from coevo.morphology.spectral import SpectralBasis
from coevo.morphology.symmetry import SymmetryGroups
from coevo.morphology.triad import BOUNDS, PARAMS, Clipped, DesignError, clip_triads, param_index

SpaceKind = Literal["fixed", "direct", "spectral"]

#: The first step over bodies when none is given (``sweep.sigma0``, ``train.design_policy.init_std``): each evolved
#: multiplier changes by this RMS, in whichever space. It is what 0.3 latent units do in the spectral default (k = 5,
#: three parameters, tied pairs: √(1/8) per unit), the step the sweep and the design policy always had there.
BODY_STEP = 0.3 * math.sqrt(1 / 8)


@dataclass(frozen=True)
class DesignConfig:
    """Which design space a run searches."""

    space: SpaceKind = option("spectral", "fixed | direct | spectral")
    params: tuple[str, ...] = option(PARAMS, "evolved parameters, a subset of sigma, nu, kappa", choices=PARAMS)
    k: int = option(5, "spectral: basis vectors kept per parameter", ge=1)
    basis: str = option("results/basis/basis.npz", "spectral: basis file written by `coevo basis`")
    strict: bool = option(False, "a design outside the box is an error (else it is clipped and reported)")

    def validate(self, prefix: str = "") -> None:
        """Cross-field checks."""
        key = f"{prefix}.params" if prefix else "params"
        if len(set(self.params)) != len(self.params):
            raise ConfigError(f"config key '{key}': repeated parameter in {list(self.params)}")
        if self.space != "fixed" and not self.params:
            raise ConfigError(f"config key '{key}': a {self.space} space needs at least one parameter")


@dataclass(frozen=True)
class Decoded:
    """Designs decoded from latents."""

    z: np.ndarray
    """(..., dim) the latents."""
    triads: np.ndarray
    """(..., n_muscles, 3) multipliers, inside the box."""
    clip_l1: np.ndarray
    """(...) total amount clipped off each design (0 when z decodes inside the box)."""
    clip_max: np.ndarray
    """(...) largest single clipped amount."""


class DesignSpace:
    """A linear design space Θ(z) = Θ̄ + B z over groups of muscles (see the module docstring)."""

    def __init__(
        self,
        name: str,
        groups: SymmetryGroups,
        params: Sequence[str],
        basis: np.ndarray,
        strict: bool = False,
    ) -> None:
        self.name = name
        self.groups = groups
        self.params = tuple(params)
        self.columns = [param_index(p) for p in self.params]
        self.basis = np.asarray(basis, dtype=float)
        rows = len(self.params) * groups.n_groups
        if self.basis.shape[0] != rows:
            raise DesignError(f"basis has {self.basis.shape[0]} rows, the space needs {rows}")
        self.strict = strict
        lo = np.repeat([BOUNDS[p][0] - 1.0 for p in self.params], groups.n_groups)
        hi = np.repeat([BOUNDS[p][1] - 1.0 for p in self.params], groups.n_groups)
        b = self.basis
        self.lower = np.minimum(b * lo[:, None], b * hi[:, None]).sum(axis=0)
        self.upper = np.maximum(b * lo[:, None], b * hi[:, None]).sum(axis=0)

    @property
    def dim(self) -> int:
        """Latent dimension (0 fixed, 240 direct full triad, 3k spectral)."""
        return self.basis.shape[1]

    @property
    def muscle_names(self) -> tuple[str, ...]:
        """The muscles designs are made for."""
        return self.groups.muscle_names

    @property
    def step_rms(self) -> float:
        """The RMS change of an evolved per-muscle multiplier per unit latent step, z ~ N(0, I) (0 for a 0-D space).

        Tied muscles move together, so a group counts once per member: ``sqrt(Σ_g |g| Σ_c B[g, c]² / (muscles ×
        params))`` over the basis rows ``B``. The spectral default (k = 5, three parameters, 40 tied pairs) moves each
        multiplier by √(1/8) ≈ 0.354 per latent unit, the direct space by 1.
        """
        if not self.dim:
            return 0.0
        sizes = np.tile([len(m) for m in self.groups.members], len(self.params))
        return float(np.sqrt((sizes[:, None] * self.basis**2).sum() / (self.groups.n_muscles * len(self.params))))

    def latent_step(self, given: float | None = None) -> float:
        """A first step in this space's latent units: ``given`` as it is, or :data:`BODY_STEP` made latent.

        ``sweep.sigma0`` (CMA-ES's σ0) and ``train.design_policy.init_std`` (the design policy's first std) both
        come through here, so a null of either moves every evolved multiplier by the same RMS in any space. The 0-D
        space has no step (0).
        """
        if given is not None:
            return float(given)
        return BODY_STEP / self.step_rms if self.dim else 0.0

    def _check_z(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        if z.ndim == 0 or z.shape[-1] != self.dim:
            raise DesignError(f"{self.name} design vector must have length {self.dim}, got shape {z.shape}")
        if not np.isfinite(z).all():
            raise DesignError(
                f"{self.name} design vector contains NaN or inf at index {np.argwhere(~np.isfinite(z))[0][-1]}"
            )
        return z

    def group_values(self, z: np.ndarray) -> np.ndarray:
        """Unclipped Θ(z) as (..., n_groups, 3) multipliers (parameters not evolved are 1)."""
        z = self._check_z(z)
        theta = np.ones(z.shape[:-1] + (self.groups.n_groups, len(PARAMS)))
        if self.dim:
            delta = (z @ self.basis.T).reshape(z.shape[:-1] + (len(self.params), self.groups.n_groups))
            theta[..., self.columns] += np.swapaxes(delta, -1, -2)
        return theta

    def decode(self, z: np.ndarray) -> Decoded:
        """Latents (..., dim) → per-muscle triads (..., n_muscles, 3), clipped into the box (or strict error)."""
        z = self._check_z(z)
        triads = self.groups.expand(self.group_values(z))
        clipped: Clipped = clip_triads(triads, self.muscle_names, strict=self.strict)
        # Report clipping per group parameter, not per muscle, so tied muscles don't count twice.
        excess = clipped.excess[..., self.groups.representatives, :]
        return Decoded(z, clipped.triads, excess.sum(axis=(-1, -2)), excess.max(axis=(-1, -2), initial=0.0))

    def encode(self, triads: np.ndarray) -> np.ndarray:
        """Per-muscle triads → the latent of their projection onto the space (exact for designs in it).

        Tied muscles are averaged; for a design of the space (in the box), ``decode(encode(t)) == t``.
        """
        triads = np.asarray(triads, dtype=float)
        if triads.shape[-2:] != (self.groups.n_muscles, 3):
            raise DesignError(f"triads must have shape (..., {self.groups.n_muscles}, 3), got {triads.shape}")
        per_group = np.stack([self.groups.average(triads[..., c]) for c in self.columns], axis=-2)
        delta = (per_group - 1.0).reshape(triads.shape[:-2] + (-1,))
        return delta @ self.basis  # B has orthonormal columns

    def summary(self, z: np.ndarray) -> dict[str, object]:
        """One design for files and ``--json``: z, how much decoding clipped, and (σ, ν, κ) per muscle group."""
        decoded = self.decode(z)
        triads = decoded.triads[self.groups.representatives]
        return {
            "space": self.name,
            "dim": self.dim,
            "z": np.asarray(z, dtype=float).tolist(),
            "clip_l1": float(decoded.clip_l1),
            "clip_max": float(decoded.clip_max),
            "groups": {
                g: dict(zip(PARAMS, map(float, t), strict=True))
                for g, t in zip(self.groups.group_names, triads, strict=True)
            },
        }

    def describe(self) -> dict[str, object]:
        """Summary for tables and ``--json``."""
        return {
            "space": self.name,
            "dim": self.dim,
            "params": list(self.params),
            "groups": self.groups.n_groups,
            "symmetric": self.groups.symmetric,
            "muscles": self.groups.n_muscles,
            "strict": self.strict,
        }


def fixed_space(muscle_names: Sequence[str]) -> DesignSpace:
    """The unmodified body (0-D)."""
    groups = SymmetryGroups.from_names(muscle_names, symmetric=False)
    return DesignSpace("fixed", groups, (), np.zeros((0, 0)))


def direct_space(muscle_names: Sequence[str], params: Sequence[str] = PARAMS, strict: bool = False) -> DesignSpace:
    """Every muscle × ``params`` searched directly, no symmetry, no PCA (the Transform2Act-style baseline)."""
    groups = SymmetryGroups.from_names(muscle_names, symmetric=False)
    n = len(params) * groups.n_groups
    return DesignSpace("direct", groups, params, np.eye(n), strict)


def spectral_space(basis: SpectralBasis, k: int, params: Sequence[str] = PARAMS, strict: bool = False) -> DesignSpace:
    """Θ(z) = Θ̄ + blockdiag(V_k, …) z over the basis's groups (symmetric or not)."""
    vk = basis.top(k)
    return DesignSpace("spectral", basis.groups, params, np.kron(np.eye(len(params)), vk), strict)


def make_space(cfg: DesignConfig, muscle_names: Sequence[str]) -> DesignSpace:
    """The design space a config names, for a model with ``muscle_names``."""
    if cfg.space == "fixed":
        return fixed_space(muscle_names)
    if cfg.space == "direct":
        return direct_space(muscle_names, cfg.params, cfg.strict)
    basis = SpectralBasis.load(cfg.basis)
    basis.check_model(muscle_names)
    if cfg.k > basis.n_groups:
        raise ConfigError(f"config key 'design.k': must be <= {basis.n_groups} (the basis's groups), got {cfg.k}")
    return spectral_space(basis, cfg.k, cfg.params, cfg.strict)


def _design_json(path: str | Path) -> dict:
    try:
        data = json.loads(Location.of(path).read_text())
    except InputError as err:
        raise InputError(f"design file {err}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"design file {path}: not a readable JSON file ({err})") from None
    if not isinstance(data, dict) or not ({"z", "triads"} & set(data)):
        raise InputError(f"design file {path}: expected a JSON object with 'z' or 'triads'")
    return data


def latent_from_file(path: str | Path, space: DesignSpace) -> np.ndarray:
    """The latent ``z`` of a design file (a run's ``learned_design.json``, a sweep's ``best_design.json``), checked."""
    data = _design_json(path)
    if "z" not in data:
        raise InputError(f"design file {path}: has no 'z' (per-muscle triads are not a latent of a space)")
    try:
        z = np.asarray(data["z"], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"design file {path}: 'z' is not a list of numbers") from None
    space.decode(z)  # length and finiteness, the error naming the space
    return z


def design_from_file(path: str | Path, space: DesignSpace) -> np.ndarray:
    """Per-muscle triads of a design file: its ``z`` decoded in ``space``, or its per-muscle ``triads`` (in the box)."""
    data = _design_json(path)
    if "z" in data:
        return space.decode(latent_from_file(path, space)).triads
    triads = np.asarray(data["triads"], dtype=float)
    if triads.shape != (len(space.muscle_names), 3):
        raise InputError(f"design file {path}: triads must be ({len(space.muscle_names)}, 3), got {triads.shape}")
    return clip_triads(triads, space.muscle_names, strict=True).triads
