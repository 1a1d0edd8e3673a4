"""The basis a spectral config reads: the shipped controllers' copy where its settings are theirs, else built.

The offline phase of ``coevo basis``, and what every run, sweep and study does with a basis file that is missing.

Kept free of torch and rsl-rl, so ``coevo basis`` starts in the time MuJoCo takes to import.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from coevo.location import is_uri
from coevo.morphology.spectral import BasisConfig, SpectralBasis, compute_basis
from coevo.sim.myoleg import MODEL_FILE, load_model

if TYPE_CHECKING:
    from coevo.experiment import ExperimentConfig


def ensure_basis(cfg: ExperimentConfig, stream: TextIO | None = sys.stderr) -> None:
    """Give a spectral config its missing basis where the config reads it (``design.basis``), with progress.

    So every shipped config trains on a fresh clone. A basis that exists is never replaced (runs made with it refer
    to it by its SHA-256).
    """
    path = cfg.design.basis
    if cfg.design.space != "spectral" or is_uri(path) or Path(path).is_file():
        return
    if stream is not None:
        stream.write(f"basis file {path} not found: ")
    make_basis(cfg.basis, Path(path), prefer_shipped=True, stream=stream)


def make_basis(cfg: BasisConfig, path: Path, prefer_shipped: bool, stream: TextIO | None = sys.stderr) -> SpectralBasis:
    """The offline phase into ``path``, saying on ``stream`` what it does (and showing progress).

    Where ``prefer_shipped`` and a shipped controller's basis was made with these settings, that file is copied bit
    for bit (a rebuild on another CPU differs in LAPACK's rounding, and the controllers name their basis by SHA-256);
    else the basis is computed (~16 s on 2 cores).
    """
    from coevo.rl.shipped import shipped_basis

    shipped = shipped_basis(cfg) if prefer_shipped else None
    if shipped is not None:
        if stream is not None:
            stream.write("copying the shipped controllers' basis, made with the same settings\n")
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shipped, path)
        return SpectralBasis.load(path)
    if stream is not None:
        stream.write(f"building it (coevo basis, {cfg.samples} samples)\n")
    basis = compute_basis(load_model(), cfg, MODEL_FILE, progress=stream is not None)
    basis.save(path)
    reference = shipped_basis(cfg)
    if stream is not None and reference is not None and reference.read_bytes() != path.read_bytes():
        # Runs name their basis by SHA-256: a rebuild that differs in the last bits is another basis to them.
        diff = float(np.abs(SpectralBasis.load(reference).vectors - basis.vectors).max())
        stream.write(
            f"note: {path} differs from the shipped controllers' basis of these settings (this CPU rounds it "
            f"otherwise: max |difference| {diff:.1e} in its vectors), so the shipped controllers do not fit it; "
            f"without the file, `coevo basis --if-missing` and every run copy theirs\n"
        )
    return basis
