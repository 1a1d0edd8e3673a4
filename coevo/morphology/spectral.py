"""The spectral manifold (the paper's offline phase): PCA of group-averaged muscle lengths under random excitation.

The model is driven by random excitation a ~ U(0, 1), each draw held for ``hold_time``; the root is free and
the body is reset to its standing keyframe whenever the pelvis drops below ``fall_height`` (or the state
stops being finite). Muscle (actuator) lengths are recorded every ``sample_every`` physics steps, averaged
within each symmetry group, standardised per group, and decomposed: the eigenvectors of their covariance,
sorted by explained variance, are the basis V (``n_groups × n_groups``; a design space keeps the first k).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from coevo.config import option
from coevo.errors import InputError
from coevo.morphology.symmetry import SymmetryGroups
from coevo.morphology.triad import muscle_names

FORMAT_VERSION = 1


class BasisError(InputError):
    """A basis file is missing, corrupted, of another format, or does not match the model."""


@dataclass(frozen=True)
class BasisConfig:
    """Settings of the offline phase (``coevo basis``)."""

    samples: int = option(20000, "muscle-length samples recorded", ge=100)
    hold_time: float = option(0.2, "seconds each random excitation is held", gt=0.0)
    sample_every: int = option(10, "physics steps between recorded samples (10 = the 100 Hz control rate)", ge=1)
    fall_height: float = option(0.5, "pelvis height (m) below which the body is reset to its keyframe", ge=0.0)
    keyframe: int = option(0, "model keyframe the body starts from and is reset to (0 = standing)", ge=0)
    symmetric: bool = option(True, "average left/right muscles into groups before PCA")
    seed: int = option(0, "random seed of the excitation", ge=0)


def sample_lengths(model: mujoco.MjModel, cfg: BasisConfig, progress: bool = True) -> tuple[np.ndarray, int]:
    """Record ``cfg.samples`` rows of actuator lengths under random excitation; also return the reset count."""
    if cfg.keyframe >= model.nkey:
        raise BasisError(f"basis.keyframe {cfg.keyframe} does not exist; the model has {model.nkey} keyframes")
    rng = np.random.default_rng(cfg.seed)
    data = mujoco.MjData(model)
    hold = max(1, round(cfg.hold_time / model.opt.timestep))
    root = model.body("pelvis").id

    def reset() -> None:
        mujoco.mj_resetDataKeyframe(model, data, cfg.keyframe)
        # mj_resetData leaves actuator_length zero until the next forward pass.
        mujoco.mj_forward(model, data)

    reset()
    out = np.empty((cfg.samples, model.nu))
    resets = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.samples, desc="basis: sampling muscle lengths", unit="sample", mininterval=1.0)
    step = 0
    recorded = 0
    while recorded < cfg.samples:
        if step % hold == 0:
            data.ctrl[:] = rng.uniform(0.0, 1.0, model.nu)
        mujoco.mj_step(model, data)
        step += 1
        if not np.isfinite(data.qpos).all() or data.xpos[root, 2] < cfg.fall_height:
            reset()
            resets += 1
            continue
        if step % cfg.sample_every == 0:
            out[recorded] = data.actuator_length
            recorded += 1
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    return out, resets


@dataclass(frozen=True)
class SpectralBasis:
    """Principal directions of group-averaged muscle lengths, with everything needed to reuse them."""

    muscle_names: tuple[str, ...]
    symmetric: bool
    vectors: np.ndarray
    """(n_groups, n_groups) orthonormal eigenvectors as columns, by decreasing variance."""
    variances: np.ndarray
    """(n_groups,) eigenvalues of the standardised covariance."""
    mean: np.ndarray
    """(n_groups,) mean group length (m) used for standardisation."""
    scale: np.ndarray
    """(n_groups,) standard deviation of group length (m) used for standardisation."""
    settings: dict[str, Any]
    """Excitation settings, seed, sample count, model file, resets: how the basis was made."""

    @property
    def groups(self) -> SymmetryGroups:
        """The symmetry groups the basis is defined over."""
        return SymmetryGroups.from_names(self.muscle_names, self.symmetric)

    @property
    def n_groups(self) -> int:
        """Dimension of the group space (40 for symmetric MyoLeg)."""
        return self.vectors.shape[0]

    def explained(self) -> np.ndarray:
        """Cumulative explained variance ratio for k = 1..n_groups."""
        return np.cumsum(self.variances) / self.variances.sum()

    def top(self, k: int) -> np.ndarray:
        """V_k: the first ``k`` basis vectors, (n_groups, k)."""
        if not 1 <= k <= self.n_groups:
            raise BasisError(f"k must be in [1, {self.n_groups}], got {k}")
        return self.vectors[:, :k]

    def check_model(self, muscle_names: Sequence[str]) -> None:
        """Refuse a model whose muscles (names and order) differ from the ones the basis was made on."""
        names = tuple(muscle_names)
        if names == self.muscle_names:
            return
        missing = sorted(set(self.muscle_names) - set(names))
        extra = sorted(set(names) - set(self.muscle_names))
        detail = []
        if missing:
            detail.append(f"missing from the model: {', '.join(missing[:5])}")
        if extra:
            detail.append(f"not in the basis: {', '.join(extra[:5])}")
        if not detail:
            detail.append("same muscles in another order")
        raise BasisError(
            f"basis was made on {len(self.muscle_names)} muscles, model has {len(names)}: {'; '.join(detail)}"
        )

    def save(self, path: str | Path) -> Path:
        """Write the basis to one ``.npz`` file (no pickles)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format_version": FORMAT_VERSION,
            "muscle_names": list(self.muscle_names),
            "symmetric": self.symmetric,
            "group_names": list(self.groups.group_names),
            "explained": self.explained().tolist(),
            "settings": self.settings,
        }
        tmp = path.with_name(f".{path.name}.tmp.npz")
        np.savez(
            tmp,
            vectors=self.vectors,
            variances=self.variances,
            mean=self.mean,
            scale=self.scale,
            meta=np.array(json.dumps(meta)),
        )
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> SpectralBasis:
        """Read a basis written by :meth:`save`, checking format, shapes and values."""
        path = Path(path)
        if not path.is_file():
            raise BasisError(f"basis file not found: {path} (make one with `coevo basis`)")
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {k: f[k] for k in ("vectors", "variances", "mean", "scale", "meta")}
            meta = json.loads(str(arrays.pop("meta")))
        except (OSError, ValueError, KeyError, EOFError) as err:
            raise BasisError(f"basis file {path} is corrupted or not a coevo basis: {err}") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise BasisError(
                f"basis file {path} has format version {meta.get('format_version')!r}; this coevo reads "
                f"{FORMAT_VERSION}: recompute it with `coevo basis`"
            )
        basis = cls(
            muscle_names=tuple(meta["muscle_names"]),
            symmetric=bool(meta["symmetric"]),
            vectors=arrays["vectors"],
            variances=arrays["variances"],
            mean=arrays["mean"],
            scale=arrays["scale"],
            settings=meta["settings"],
        )
        g = basis.groups.n_groups
        shapes_ok = basis.vectors.shape == (g, g) and all(
            a.shape == (g,) for a in (basis.variances, basis.mean, basis.scale)
        )
        if not shapes_ok:
            raise BasisError(f"basis file {path}: array shapes do not match its {g} muscle groups")
        if not all(np.isfinite(a).all() for a in arrays.values()):
            raise BasisError(f"basis file {path}: contains NaN or inf")
        if not np.allclose(basis.vectors.T @ basis.vectors, np.eye(g), atol=1e-8):
            raise BasisError(f"basis file {path}: vectors are not orthonormal")
        return basis


def fit_basis(
    lengths: np.ndarray, muscle_names: Sequence[str], symmetric: bool, settings: dict[str, Any]
) -> SpectralBasis:
    """PCA of standardised group-averaged lengths (samples × muscles)."""
    groups = SymmetryGroups.from_names(muscle_names, symmetric)
    h = groups.average(lengths)
    mean = h.mean(axis=0)
    scale = h.std(axis=0, ddof=1)
    if (scale <= 0).any():
        still = [groups.group_names[i] for i in np.flatnonzero(scale <= 0)]
        raise BasisError(f"muscle group(s) never changed length while sampling: {', '.join(still)}")
    z = (h - mean) / scale
    cov = z.T @ z / (len(z) - 1)
    variances, vectors = np.linalg.eigh(cov)
    order = np.argsort(variances)[::-1]
    variances, vectors = np.clip(variances[order], 0.0, None), vectors[:, order]
    # Eigenvectors are defined up to sign: fix it (largest-magnitude entry positive) for reproducible files.
    flip = np.sign(vectors[np.argmax(np.abs(vectors), axis=0), np.arange(vectors.shape[1])])
    vectors = vectors * flip
    return SpectralBasis(tuple(muscle_names), symmetric, vectors, variances, mean, scale, settings)


def compute_basis(model: mujoco.MjModel, cfg: BasisConfig, model_name: str, progress: bool = True) -> SpectralBasis:
    """The whole offline phase: sample under random excitation, group, standardise, PCA."""
    names = list(muscle_names(model))
    SymmetryGroups.from_names(names, cfg.symmetric)  # fail on unpaired muscles before sampling
    lengths, resets = sample_lengths(model, cfg, progress)
    settings = {**asdict(cfg), "model": model_name, "resets": resets, "timestep": float(model.opt.timestep)}
    return fit_basis(lengths, names, cfg.symmetric, settings)
