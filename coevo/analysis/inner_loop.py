"""Whether a sweep's inner loop is sound: fine-tuning that helps, and a shared controller that never collapses.

Both read the sweep's own tables. A candidate's *gain* is its return after fine-tuning minus its return before
(``fitness - return_before``: the same body, seeds and episodes). The *collapse* figure is the lowest ratio of a
generation's mean fitness to the best generation mean so far, once past a few warm-up generations. That figure moves
with the bodies CMA-ES draws as much as with the controller; a sweep run with ``sweep.audit_update`` also scored the
controller before each update on the next generation's bodies (``return_previous``), and chaining those same-body
ratios gives the controller's own course, :func:`update_index`, whose collapse ratio is the update rule's alone.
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


def update_index(candidates: pd.DataFrame) -> pd.DataFrame:
    """The shared controller's course over a sweep, measured on the bodies each generation sampled.

    Per generation, ``ratio`` = mean ``return_before`` / mean ``return_previous`` over its audited bodies: the
    controller this generation started from against the one before the last update, the same bodies and seeds.
    ``index`` chains them from 1 at generation 0 (a chain index, as for prices whose basket changes), so it follows
    the controller alone, not the draw of bodies. Without the audit (``sweep.audit_update`` off) the ratios are NaN
    and so is the index from there on.
    """
    ok = candidates[candidates.status != "failed"]
    rows, index = [], 1.0
    for g, sel in ok.groupby("generation", sort=True):
        audited = sel[np.isfinite(sel.return_previous)] if "return_previous" in sel else sel.iloc[:0]
        ratio = (audited.return_before.mean() / audited.return_previous.mean()) if len(audited) else math.nan
        if g > 0:
            index *= ratio
        rows.append({"generation": int(g), "ratio": ratio, "index": index, "audited": len(audited)})
    return pd.DataFrame(rows)


def update_collapse(candidates: pd.DataFrame, after: int = 5) -> float:
    """:func:`collapse_ratio` of :func:`update_index`: the lowest controller index / best so far past ``after``."""
    idx = update_index(candidates)
    if idx.empty:
        return math.nan
    return collapse_ratio(idx.rename(columns={"index": "mean_fitness"}), after)


def inner_loop_summary(candidates: pd.DataFrame, generations: pd.DataFrame) -> dict[str, Any]:
    """The figures the README's inner-loop table reports for one sweep."""
    ok = candidates[candidates.status != "failed"]
    gain = (ok.fitness - ok.return_before).to_numpy()
    parts = finetune_gains(candidates)
    accepted = generations.get("accepted")
    return {
        "generations": int(generations.generation.nunique()),
        "gain_mean": float(gain.mean()) if len(gain) else math.nan,
        "gain_min_part": float(parts.gain_mean.min()) if len(parts) else math.nan,
        "improved": float((gain > 0).mean()) if len(gain) else math.nan,
        "first_mean": float(generations.sort_values("generation").mean_fitness.iloc[0]),
        "last_mean": float(generations.sort_values("generation").mean_fitness.iloc[-1]),
        "best_fitness": float(ok.fitness.max()) if len(ok) else math.nan,
        "collapse_ratio": collapse_ratio(generations),
        "update_collapse": update_collapse(candidates),
        "accepted": float(accepted.astype(float).mean())
        if accepted is not None and accepted.notna().any()
        else math.nan,
        "env_steps": int(generations.env_steps.max()),
        "wall_s": float(generations.wall_s.max()),
    }
