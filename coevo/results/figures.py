"""Figures people look at: the basis's scree plot, κ passive curves, learning curves, CMA-ES progress, triad radars."""

from __future__ import annotations

import math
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


def _rolling(values: pd.Series, window: int) -> np.ndarray:
    return values.rolling(window, min_periods=1).mean().to_numpy()


def return_curves(training: pd.DataFrame, path: str | Path, window: int = 20) -> Path:
    """Return against env steps and against wall time per (method, terrain): mean over seeds, band min–max.

    Runs are averaged together when they differ only in their seed: same experiment, method, terrain and number of
    iterations (a sweep's short pretraining is its own line, not a seed of a long run). Each run's return (rolling
    mean over ``window`` iterations) is interpolated onto a common grid up to the group's shortest run.
    """
    if training.empty:
        raise ValueError("return_curves: the training table is empty")
    iterations = training.groupby("run_id")["iteration"].transform("max") + 1
    training = training.assign(_iterations=iterations)
    keys = ["experiment", "method", "terrain", "_iterations"]
    several = training.groupby(["method", "terrain"])["_iterations"].nunique().max() > 1
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for (_, method, terrain, its), group in training.groupby(keys, sort=True):
        runs = [r.sort_values("iteration") for _, r in group.groupby("run_id")]
        for ax, xcol, scale in zip(axes, ("env_steps", "wall_s"), (1e6, 60.0), strict=True):
            end = min(r[xcol].max() for r in runs)
            grid = np.linspace(min(r[xcol].min() for r in runs), end, 200)
            ys = np.array([np.interp(grid, r[xcol], _rolling(r["return_mean"].ffill(), window)) for r in runs])
            label = f"{method} on {terrain}" + (f", {its} iterations" if several else "")
            label += f" ({group['seed'].nunique()} seeds)" if len(runs) > 1 else ""
            line = ax.plot(grid / scale, ys.mean(axis=0), label=label)[0]
            if len(runs) > 1:
                ax.fill_between(grid / scale, ys.min(axis=0), ys.max(axis=0), color=line.get_color(), alpha=0.2)
    for ax, xlabel in zip(axes, ("env steps (millions)", "wall time (minutes)"), strict=True):
        ax.set_xlabel(xlabel)
        ax.set_ylabel("mean episode return")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Learning curves: rolling mean over {window} iterations, mean over seeds (band: min–max)")
    return _save(fig, path)


def cmaes_progress(generations: pd.DataFrame, path: str | Path) -> Path:
    """Per sweep: best, mean and median fitness per generation, CMA-ES's σ (right axis) and failures (×)."""
    if generations.empty:
        raise ValueError("cmaes_progress: the generations table is empty")
    sweeps = list(generations.groupby("run_id", sort=True))
    cols = min(3, len(sweeps))
    rows = -(-len(sweeps) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False)
    for ax, (run_id, g) in zip(axes.flat, sweeps, strict=False):
        g = g.sort_values("generation")
        for col, style in (("best_fitness", "-"), ("mean_fitness", "--"), ("median_fitness", ":")):
            ax.plot(g["generation"], g[col], style, label=col.split("_")[0])
        failed = g[g["failures"] > 0]
        ax.plot(failed["generation"], failed["mean_fitness"], "x", color="red", label="failures")
        twin = ax.twinx()
        twin.plot(g["generation"], g["sigma"], color="gray", lw=1, label="σ")
        twin.set_ylabel("CMA-ES σ", color="gray")
        ax.set_title(f"{g['method'].iloc[0]} on {g['terrain'].iloc[0]}: {run_id}", fontsize=9)
        ax.set_xlabel("generation")
        ax.set_ylabel("fitness (evaluation return)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    for ax in list(axes.flat)[len(sweeps) :]:
        ax.axis("off")
    fig.suptitle("CMA-ES progress per generation")
    return _save(fig, path)


def triad_radar(designs: dict[str, dict[str, dict[str, float]]], path: str | Path) -> Path:
    """Radar charts of σ, ν and κ per muscle group, one line per design (``{label: {group: {param: value}}}``).

    Groups are the 40 symmetric ones; a design of a space without symmetry (per-muscle ``<group>_l``/``_r``) is
    drawn as two lines, its left and its right side, so an asymmetric body shows as two shapes.
    """
    if not designs:
        raise ValueError("triad_radar: no designs")
    lines: dict[str, dict[str, dict[str, float]]] = {}
    for label, groups in designs.items():
        sides = {s: {g[: -len(s)]: v for g, v in groups.items() if g.endswith(s)} for s in ("_l", "_r")}
        if sides["_l"] and len(sides["_l"]) == len(sides["_r"]) and len(sides["_l"]) * 2 == len(groups):
            lines[f"{label} (left)"], lines[f"{label} (right)"] = sides["_l"], sides["_r"]
        else:
            lines[label] = groups
    names = sorted(set().union(*(set(g) for g in lines.values())))
    angles = np.linspace(0, 2 * np.pi, len(names), endpoint=False)
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.6), subplot_kw={"projection": "polar"})
    bounds = {"sigma": (0.5, 1.5), "nu": (0.5, 1.5), "kappa": (0.5, 2.0)}
    for ax, (param, (lo, hi)) in zip(axes, bounds.items(), strict=True):
        ax.plot(np.append(angles, angles[0]), np.ones(len(names) + 1), color="black", lw=0.8, ls=":",
                label="unmodified (1.0)")  # fmt: skip
        for label, groups in lines.items():
            values = np.array([groups.get(n, {}).get(param, np.nan) for n in names])
            ax.plot(np.append(angles, angles[0]), np.append(values, values[0]), lw=1.2, label=label)
        ax.set_ylim(lo, hi)
        ax.set_xticks(angles)
        ax.set_xticklabels(names, fontsize=5)
        ax.set_title({"sigma": "σ strength", "nu": "ν velocity", "kappa": "κ stiffness"}[param], pad=18)
    axes[0].legend(loc="upper left", bbox_to_anchor=(-0.35, 1.18), fontsize=7)
    fig.suptitle("Evolved triads per muscle group (multipliers of the model's values)")
    return _save(fig, path)


_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of the 95 % interval over seeds (Student's t; NaN half-width for one value)."""
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), math.nan
    df = len(v) - 1
    t = _T975[df - 1] if df <= len(_T975) else 1.96 + 2.4 / df
    return float(v.mean()), float(t * v.std(ddof=1) / np.sqrt(len(v)))


def terrain_order(names: Sequence[str]) -> list[str]:
    """Distinct terrain names in the kinds' order (walk, rough, hilly, stair), then any other (a mix) by name."""
    known = ("walk", "rough", "hilly", "stair")
    return sorted(set(names), key=lambda t: (known.index(t) if t in known else len(known), t))


def terrain_curves(training: pd.DataFrame, path: str | Path, title: str, window: int = 20) -> Path:
    """One panel per terrain, one line per method: return against env steps, mean over seeds, band its 95 % CI.

    Each run's return (rolling mean over ``window`` iterations) is interpolated onto a grid up to the shortest
    run of its (method, terrain).
    """
    if training.empty:
        raise ValueError("terrain_curves: the training table is empty")
    terrains = terrain_order(training["terrain"])
    fig, axes = plt.subplots(1, len(terrains), figsize=(4.6 * len(terrains), 3.8), squeeze=False)
    for ax, terrain in zip(axes[0], terrains, strict=True):
        for method, group in training[training["terrain"] == terrain].groupby("method", sort=True):
            runs = [r.sort_values("iteration") for _, r in group.groupby("run_id")]
            grid = np.linspace(max(r["env_steps"].min() for r in runs), min(r["env_steps"].max() for r in runs), 200)
            ys = np.array([np.interp(grid, r["env_steps"], _rolling(r["return_mean"].ffill(), window)) for r in runs])
            line = ax.plot(grid / 1e6, ys.mean(axis=0), label=f"{method} ({len(runs)} seeds)")[0]
            if len(runs) > 1:
                half = np.array([ci95(col)[1] for col in ys.T])
                ax.fill_between(grid / 1e6, ys.mean(axis=0) - half, ys.mean(axis=0) + half, color=line.get_color(),
                                alpha=0.2)  # fmt: skip
        ax.set_title(terrain)
        ax.set_xlabel("env steps (millions)")
        ax.set_ylabel("mean episode return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{title}: mean over seeds, band 95 % interval (rolling mean over {window} iterations)")
    return _save(fig, path)


def radar_grid(designs: dict[str, dict[str, dict[str, float]]], path: str | Path) -> Path:
    """Small multiples: one radar per design (``{label: {group: {param: value}}}``), σ, ν and κ as its three lines.

    Readable where one radar of a dozen overlaid designs is not; the dotted circle is the unmodified body (1.0).
    """
    if not designs:
        raise ValueError("radar_grid: no designs")
    cols = min(4, len(designs))
    rows = -(-len(designs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), subplot_kw={"projection": "polar"},
                             squeeze=False)  # fmt: skip
    for ax, (label, groups) in zip(axes.flat, designs.items(), strict=False):
        names = sorted(groups)
        angles = np.linspace(0, 2 * np.pi, len(names), endpoint=False)
        closed = np.append(angles, angles[0])
        ax.plot(closed, np.ones(len(closed)), color="black", lw=0.8, ls=":")
        for param, name in (("sigma", "σ"), ("nu", "ν"), ("kappa", "κ")):
            values = np.array([groups[n].get(param, np.nan) for n in names])
            ax.plot(closed, np.append(values, values[0]), lw=1.1, label=name)
        ax.set_ylim(0.5, 2.0)
        ax.set_yticks([1.0, 1.5, 2.0])
        ax.tick_params(axis="y", labelsize=6)
        ax.set_xticks(angles)
        ax.set_xticklabels(names if len(names) <= 40 else [], fontsize=4)
        ax.set_title(label, fontsize=9, pad=14)
    for ax in list(axes.flat)[len(designs) :]:
        ax.axis("off")
    fig.suptitle("Triads per muscle group (multipliers; dotted: unmodified)", fontsize=10)
    fig.tight_layout()
    fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="upper left", fontsize=8, ncol=3)  # one for all
    return _save(fig, path)


def threshold_curves(progress: pd.DataFrame, levels: dict[str, list[float]], path: str | Path) -> Path:
    """One panel per terrain, one line per entrant: the best return reached so far against env steps.

    ``progress`` is :func:`coevo.analysis.comparison.progress`'s table; thin lines are seeds, thick their mean
    (interpolated onto a grid up to the shortest seed), dashed the ``levels`` the steps-to-threshold table uses.
    """
    if progress.empty:
        raise ValueError("threshold_curves: no progress rows")
    terrains = terrain_order(progress["terrain"])
    fig, axes = plt.subplots(1, len(terrains), figsize=(5.2 * len(terrains), 4), squeeze=False)
    for ax, terrain in zip(axes[0], terrains, strict=True):
        here = progress[progress["terrain"] == terrain]
        for name in dict.fromkeys(here["entrant"]):  # in the table's order
            runs = [g.sort_values("env_steps") for _, g in here[here["entrant"] == name].groupby("run_id")]
            grid = np.linspace(max(r["env_steps"].min() for r in runs), min(r["env_steps"].max() for r in runs), 200)
            ys = np.array([np.interp(grid, r["env_steps"], r["best"]) for r in runs])
            line = ax.plot(grid / 1e3, ys.mean(axis=0), lw=2, label=f"{name} ({len(runs)} seeds)")[0]
            for r in runs:
                ax.plot(r["env_steps"] / 1e3, r["best"], lw=0.6, alpha=0.4, color=line.get_color())
        for level in levels.get(terrain, []):
            ax.axhline(level, color="grey", ls="--", lw=0.7)
        ax.set_title(terrain)
        ax.set_xlabel("env steps of the search (thousands)")
        ax.set_ylabel("best return so far")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    # Two short lines: one panel (a study on one terrain) is 5.2 in wide, and one long line ran off both sides.
    fig.suptitle("Progress of each search; dashed: threshold levels\n"
                 "train: mean training return; sweep: generation mean fitness", fontsize=9)  # fmt: skip
    return _save(fig, path)


def k_curve(finals: pd.DataFrame, path: str | Path) -> Path:
    """Final return against the latent dimension k: each seed (dots) and the mean with its 95 % interval."""
    if finals.empty:
        raise ValueError("k_curve: no runs")
    fig, ax = plt.subplots(figsize=(5, 3.8))
    ks = sorted(finals["k"].unique())
    stats = [ci95(finals.loc[finals["k"] == k, "final_return"]) for k in ks]
    ax.plot(finals["k"], finals["final_return"], "o", alpha=0.4, label="seeds")
    ax.errorbar(ks, [m for m, _ in stats], yerr=[0 if h != h else h for _, h in stats], fmt="-s", capsize=4,
                label="mean, 95 % interval")  # fmt: skip
    ax.set_xticks(ks)
    ax.set_xlabel("k (basis vectors per parameter)")
    ax.set_ylabel("final return")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Return against k")
    return _save(fig, path)


def terrain_matrix(matrix: pd.DataFrame, path: str | Path) -> Path:
    """Bodies × terrains as a heat map (:func:`coevo.analysis.comparison.terrain_matrix`), each cell its return.

    Colours are per column (each ground's best body darkest), so a body's rank on every ground reads at a glance
    although the grounds' returns differ in scale.
    """
    cols = [c for c in matrix.columns if c not in ("entrant", "seeds")]
    if matrix.empty or not cols:
        raise ValueError("terrain_matrix: no bodies or no terrains")
    values = matrix[cols].to_numpy(float)
    lo, hi = np.nanmin(values, axis=0), np.nanmax(values, axis=0)
    shade = (values - lo) / np.where(hi > lo, hi - lo, 1.0)
    fig, ax = plt.subplots(figsize=(1.2 * len(cols) + 2.5, 0.45 * len(matrix) + 1.2))
    ax.imshow(shade, cmap="Blues", vmin=-0.15, vmax=1.15, aspect="auto")
    for (i, j), v in np.ndenumerate(values):
        ax.text(j, i, "" if v != v else f"{v:,.0f}", ha="center", va="center", fontsize=8,
                color="white" if shade[i, j] > 0.6 else "black")  # fmt: skip
    ax.set_yticks(range(len(matrix)), [f"{e} ({n})" for e, n in zip(matrix["entrant"], matrix["seeds"], strict=True)])
    ax.set_xticks(range(len(cols)), cols)
    ax.axvline(len(cols) - 1.5, color="white", lw=3)  # the mean column apart
    ax.set_title("Return of each body on each ground (seeds in brackets)", fontsize=9)
    return _save(fig, path)


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
