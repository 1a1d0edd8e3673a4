"""Figures people look at: the basis's scree plot, the κ passive force-length curves, training curves."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from coevo.morphology.spectral import SpectralBasis  # noqa: E402
from coevo.morphology.triad import MuscleParams, native_force  # noqa: E402


def scree_plot(basis: SpectralBasis, path: str | Path, max_k: int = 10) -> Path:
    """Per-component and cumulative explained variance for k = 1..max_k."""
    ratio = basis.variances / basis.variances.sum()
    k = np.arange(1, min(max_k, basis.n_groups) + 1)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.bar(k, 100 * ratio[: len(k)], color="#8fb3d9", label="per component")
    ax.plot(k, 100 * np.cumsum(ratio)[: len(k)], "o-", color="#1f4e79", label="cumulative")
    for kk in (3, 5):
        if kk <= len(k):
            ax.annotate(
                f"{100 * np.cumsum(ratio)[kk - 1]:.2f} %",
                (kk, 100 * np.cumsum(ratio)[kk - 1]),
                textcoords="offset points",
                xytext=(0, -14),
                ha="center",
                fontsize=8,
            )
    ax.set_xlabel("k (principal components kept)")
    ax.set_ylabel("explained variance (%)")
    sym = "symmetric groups" if basis.symmetric else "all muscles"
    ax.set_title(f"Spectral basis: {basis.n_groups} {sym}, {basis.settings.get('samples')} samples")
    ax.set_xticks(k)
    ax.set_ylim(0, 101)
    ax.legend(loc="center right")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def passive_curves(
    model: mujoco.MjModel, muscles: Sequence[str], kappas: Sequence[float] = (0.5, 1.0, 2.0)
) -> dict[str, dict[float, tuple[np.ndarray, np.ndarray]]]:
    """MuJoCo's passive force (N) against normalised length, per muscle and κ, from the κ-mapped rows."""
    params = MuscleParams(model)
    out: dict[str, dict[float, tuple[np.ndarray, np.ndarray]]] = {}
    for name in muscles:
        i = model.actuator(name).id
        curves = {}
        for kappa in kappas:
            triads = np.ones((params.n_muscles, 3))
            triads[:, 2] = kappa
            _, bias = params.rows(triads)
            # The muscle's operating range (gainprm[1]) and a little beyond.
            lengths = np.linspace(0.9, params.base_gain[i, 1] + 0.2, 200)
            force = native_force("passive", bias[i], model.actuator_lengthrange[i], model.actuator_acc0[i], lengths)
            curves[float(kappa)] = (lengths, force)
        out[name] = curves
    return out


def passive_plot(curves: dict[str, dict[float, tuple[np.ndarray, np.ndarray]]], path: str | Path) -> Path:
    """One panel per muscle, one line per κ."""
    fig, axes = plt.subplots(1, len(curves), figsize=(4 * len(curves), 3.4), squeeze=False)
    for ax, (name, by_kappa) in zip(axes[0], curves.items(), strict=True):
        for kappa, (lengths, force) in by_kappa.items():
            ax.plot(lengths, force, label=f"κ = {kappa:g}")
        ax.set_title(name)
        ax.set_xlabel("normalised muscle length L")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("passive force (N)")
    axes[0][0].legend()
    fig.suptitle("Passive force-length under κ: FP_κ(L) = FP(1 + κ (L − 1)), MuJoCo native curve")
    return _save(fig, path)


def learning_curves(training: pd.DataFrame, path: str | Path, window: int = 20) -> Path:
    """Mean return and episode length against env steps, one line per (method, seed) of a ``training`` table.

    Each iteration's value is the mean over the episodes that ended in it; lines are a rolling mean over
    ``window`` iterations (the raw values are the faint lines behind).
    """
    if training.empty:
        raise ValueError("learning_curves: the training table is empty")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for (method, seed), run in training.sort_values("env_steps").groupby(["method", "seed"], sort=True):
        for ax, col in zip(axes, ("return_mean", "length_mean"), strict=True):
            x = run["env_steps"] / 1e6
            line = ax.plot(x, run[col].rolling(window, min_periods=1).mean(), label=f"{method} (seed {seed})")[0]
            ax.plot(x, run[col], color=line.get_color(), alpha=0.15, lw=0.8)
    terrains = ", ".join(sorted(training["terrain"].unique()))
    for ax, label in zip(axes, ("mean episode return", "mean episode length (steps)"), strict=True):
        ax.set_xlabel("env steps (millions)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"coevo train on {terrains}: rolling mean over {window} iterations")
    return _save(fig, path)


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
