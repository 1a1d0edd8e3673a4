"""Whether a sweep's inner loop is sound: fine-tuning that helps, and a shared controller that never collapses.

Both read the sweep's own tables. A candidate's *gain* is its return after fine-tuning minus its return before
(``fitness - return_before``: the same body, seeds and episodes). The *collapse* figure is the lowest ratio of a
generation's mean fitness to the best generation mean so far, once past a few warm-up generations. That figure moves
with the bodies CMA-ES draws as much as with the controller; a sweep run with ``sweep.audit_update`` also scored the
controller before each update on the next generation's bodies (``return_previous``), so each update's own effect
there is measured apart from the draw (:func:`update_effects`). How low the figure falls from sampling alone, in a
sweep whose generations never get worse, is :func:`noise_collapse`; how likely sampling alone takes it as low as a
sweep's own figure, :func:`collapse_p`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from coevo.results.figures import ci95


def finetune_gains(candidates: pd.DataFrame, parts: int = 5) -> pd.DataFrame:
    """Per ``parts``-th of the sweep's generations (fifths by default): mean gain ± 95 %, share improved, count."""
    ok = candidates[candidates.status != "failed"]
    gens = np.sort(ok.generation.unique())
    rows = []
    for j, chunk in enumerate(np.array_split(gens, min(parts, len(gens)))):
        sel = ok[ok.generation.isin(chunk)]
        gain = (sel.fitness - sel.return_before).to_numpy()
        mean, half = ci95(gain)
        rows.append({"part": j + 1, "generations": f"{chunk[0]}-{chunk[-1]}", "gain_mean": mean, "gain_ci95": half,
                     "improved": float((gain > 0).mean()), "candidates": len(gain)})  # fmt: skip
    return pd.DataFrame(rows)


def collapse_ratio(generations: pd.DataFrame, after: int = 5) -> float:
    """Lowest (generation mean fitness / best generation mean so far) past generation ``after``; NaN if none."""
    g = generations.sort_values("generation")
    best = g.mean_fitness.cummax()
    late = g.generation > after
    if not late.any():
        return math.nan
    return float((g.mean_fitness[late] / best[late]).min())


def noise_collapse(candidates: pd.DataFrame, after: int = 5, draws: int = 4000, seed: int = 0) -> float:
    """The collapse ratio that sampling noise alone gives a sweep of this shape: a median over ``draws`` series.

    Each series has one constant expected mean in every generation. A generation's mean is off it by the noise of
    a mean of that generation's candidates: their sd over the square root of their number, relative to their mean.
    The series have the sweep's length and noise, and nothing in them gets worse. A sweep's own
    :func:`collapse_ratio` near this figure is no lower than a process that never degrades would show, and a
    threshold above it is one that sampling alone mostly misses. Noise that a generation's candidates share (random
    starts drawn anew each generation, ``sweep.eval_seeds: generation``) moves its mean as a whole and is not in
    their spread: there the figure is an upper bound. NaN without a generation past ``after``.
    """
    ratios = _noise_collapses(candidates, after, draws, seed)
    return math.nan if ratios is None else float(np.median(ratios))


def collapse_p(candidates: pd.DataFrame, ratio: float, after: int = 5, draws: int = 4000, seed: int = 0) -> float:
    """The chance that sampling alone takes a sweep of this shape as low as ``ratio`` (its own collapse) or lower.

    The share of :func:`noise_collapse`'s series, in which nothing gets worse, whose collapse ratio is at most
    ``ratio``. A small figure says the sweep fell further than its generations' sampling explains: something got
    worse (the controller or the bodies). Over sweeps that never get worse it is spread evenly at 32 candidates a
    generation; at 8 it errs high (its mean over such sweeps is 0.6, not 0.5: each generation's spread is itself
    uncertain, which widens the simulated series). Noise the candidates share is not in their spread (as for
    :func:`noise_collapse`); there it errs low. NaN without a generation past ``after`` or a ratio.
    """
    ratios = _noise_collapses(candidates, after, draws, seed)
    return math.nan if ratios is None or math.isnan(ratio) else float((ratios <= ratio).mean())


def _noise_collapses(candidates: pd.DataFrame, after: int, draws: int, seed: int) -> np.ndarray | None:
    """The collapse ratios of ``draws`` simulated series with the sweep's length and per-generation noise."""
    ok = candidates[candidates.status != "failed"]
    per = ok.groupby("generation").fitness.agg(["mean", "std", "count"]).sort_index()
    late = per.index.to_numpy() > after
    if not late.any():
        return None
    cv = (per["std"] / np.sqrt(per["count"]) / per["mean"].abs()).fillna(0.0).to_numpy()
    means = 1.0 + cv * np.random.default_rng(seed).standard_normal((draws, len(cv)))
    best = np.maximum.accumulate(means, axis=1)
    return (means[:, late] / best[:, late]).min(axis=1)


def update_effects(generations: pd.DataFrame) -> pd.Series:
    """Per generation whose controller the last update changed (``sweep.audit_update``): its ``update_effect``.

    The mean over the generation's bodies of ``return_before - return_previous``: the new incumbent against the one
    it replaced, on bodies neither was selected on, from the same seeds. Empty without the audit. Only single steps
    are compared: chaining the steps' ratios into one course of the controller does not telescope, because each is
    measured on other bodies and these controllers' returns depend on the body chaotically (README).
    """
    if "audit_env_steps" not in generations:
        return pd.Series(dtype=float)
    changed = generations[generations.audit_env_steps.fillna(0) > 0].sort_values("generation")
    return changed.set_index("generation").update_effect.dropna()


def inner_loop_summary(candidates: pd.DataFrame, generations: pd.DataFrame) -> dict[str, Any]:
    """The figures the README's inner-loop table reports for one sweep."""
    ok = candidates[candidates.status != "failed"]
    gain = (ok.fitness - ok.return_before).to_numpy()
    parts = finetune_gains(candidates)
    accepted = generations.get("accepted")
    collapse = collapse_ratio(generations)
    return {
        "generations": int(generations.generation.nunique()),
        "gain_mean": float(gain.mean()) if len(gain) else math.nan,
        "gain_min_part": float(parts.gain_mean.min()) if len(parts) else math.nan,
        "improved": float((gain > 0).mean()) if len(gain) else math.nan,
        "first_mean": float(generations.sort_values("generation").mean_fitness.iloc[0]),
        "last_mean": float(generations.sort_values("generation").mean_fitness.iloc[-1]),
        "best_fitness": float(ok.fitness.max()) if len(ok) else math.nan,
        "collapse_ratio": collapse,
        "collapse_noise": noise_collapse(candidates),
        "collapse_p": collapse_p(candidates, collapse),
        **_effects_summary(update_effects(generations)),
        "accepted": float(accepted.astype(float).mean())
        if accepted is not None and accepted.notna().any()
        else math.nan,
        "env_steps": int(generations.env_steps.max()),
        "wall_s": float(generations.wall_s.max()),
    }


def _effects_summary(effects: pd.Series) -> dict[str, float]:
    """Mean update effect ± 95 %, and the share of updates that left the controller worse on the next bodies."""
    if effects.empty:
        return {"update_effect_mean": math.nan, "update_effect_ci95": math.nan, "updates_worse": math.nan}
    mean, half = ci95(effects.to_numpy())
    return {"update_effect_mean": mean, "update_effect_ci95": half, "updates_worse": float((effects < 0).mean())}
