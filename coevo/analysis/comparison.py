"""A comparison of design searches: each entrant's final body, whether the differences beat seed noise, and progress.

It reads a study root with a ``final:`` step (``coevo study compare``): the ``finals`` table holds every run's final
body after the same fine-tuning from the same start controller, with its evaluation episodes; the runs' own tables
(``training`` for a ``coevo train`` run, ``generations`` for a sweep) hold how each search progressed.

An *entrant* is a search, named from its row: ``design policy`` (SDE's π(z | s0), a ``coevo train`` run),
``CMA-ES spectral`` / ``CMA-ES direct`` (a sweep over that space), ``fixed body`` (a sweep over the fixed space:
the same inner loop, no search) and ``start body`` (``coevo final`` of the start controller itself: the body every
search began from, through the same final step). Its seeds are its runs.
"""

from __future__ import annotations

import itertools
import math
import re
from typing import Any

import numpy as np
import pandas as pd

from coevo.experiment import body_tag
from coevo.results.figures import ci95, terrain_order

#: How entrants are ordered in tables and figures (others follow, sorted).
ORDER = ("design policy", "CMA-ES spectral", "CMA-ES direct", "fixed body", "start body")


def entrant_name(kind: str, method: str) -> str:
    """An entrant's name from a finals or runs row's ``kind`` (train | sweep | …) and ``method``."""
    if kind == "train":
        return "design policy" if method == "sde" else f"design policy ({method})"
    if kind == "start":  # another method's start controller on its own body is another reference
        return "start body" if method == "sde" else f"start body ({method})"
    if method == "fixed":
        return "fixed body"
    return "CMA-ES spectral" if method == "sde" else f"CMA-ES {method}"


def _order(names: Any) -> list[str]:
    names = list(dict.fromkeys(names))
    return [n for n in ORDER if n in names] + sorted(n for n in names if n not in ORDER)


def _terrains(names: Any) -> list[str]:
    return terrain_order(list(names))


def ground(spec: str) -> str:
    """A terrain or mix as a short label: ``stair``, or ``walk+rough+hilly+stair`` for a mix (weights dropped)."""
    from coevo.sim.terrain import parse_terrain

    return "+".join(parse_terrain(spec))


def with_entrants(finals: pd.DataFrame) -> pd.DataFrame:
    """The finals table with an ``entrant_name`` column.

    With a ``searched_on`` column (a study's runs' own terrain, when its final step put every body on another
    ground, as the ``universal`` study does) the searches are told apart by where they searched:
    ``CMA-ES spectral (searched on stair)``. A sweep's final body other than the default (``body`` ``mean``:
    CMA-ES's mean, not the highest fitness seen) is told apart as ``CMA-ES spectral (mean body)``, so one finals
    folder may hold both bodies of the same sweeps without their rows counting as more seeds of one entrant.
    """
    names = [entrant_name(k, m) for k, m in zip(finals["kind"], finals["method"], strict=True)]
    if "body" in finals:
        tags = [body_tag(b) for b in finals["body"]]
        names = [f"{n} ({t} body)" if t else n for n, t in zip(names, tags, strict=True)]
    if "searched_on" in finals:
        names = [n if not isinstance(s, str) or s == t else f"{n} (searched on {ground(s)})"
                 for n, s, t in zip(names, finals["searched_on"], finals["terrain"], strict=True)]  # fmt: skip
    return finals.assign(entrant_name=names)


def final_bodies(finals: pd.DataFrame) -> pd.DataFrame:
    """Per terrain and entrant: the final bodies' return over seeds, mean ± 95 % (Student's t), and how they walk.

    ``eval_se`` is the evaluation's own noise in one seed's figure: the standard error of a mean over its episodes
    (their sd / √episodes), averaged over seeds; NaN where the rows lack ``return_std`` or ``episodes``. Set
    beside ``return_sd_over_seeds`` it says how much of the seeds' spread the evaluation episodes alone explain.
    ``finetune_se`` is the same for the final fine-tuning's own noise, from rows of several fine-tunings
    (``finetune_sd`` / √``finetunes``, averaged over seeds); NaN where no row has more than one.
    """
    finals = with_entrants(finals)
    rows = []
    for terrain in _terrains(finals["terrain"]):
        here = finals[finals["terrain"] == terrain]
        for name in _order(here["entrant_name"]):
            g = here[here["entrant_name"] == name]
            mean, half = ci95(g["return_mean"])
            se = (g["return_std"] / np.sqrt(g["episodes"])).mean() if {"return_std", "episodes"} <= set(g) else math.nan
            ft = (g["finetune_sd"] / np.sqrt(g["finetunes"])).mean() if "finetune_sd" in g else math.nan
            rows.append({
                "terrain": terrain, "entrant": name, "seeds": len(g), "return_mean": mean, "ci95": half,
                "return_sd_over_seeds": float(g["return_mean"].std(ddof=1)) if len(g) > 1 else math.nan,
                "eval_se": float(se), "finetune_se": float(ft),
                "return_before": float(g["return_before"].mean()), "length_mean": float(g["length_mean"].mean()),
                "fell_fraction": float(g["fell_fraction"].mean()),
                "final body return (mean ± 95 %)": f"{mean:.1f} ± {half:.1f}" if half == half else f"{mean:.1f}",
            })  # fmt: skip
    return pd.DataFrame(rows)


def differences(finals: pd.DataFrame, resamples: int = 10_000, seed: int = 0) -> pd.DataFrame:
    """Every pair of entrants per terrain: difference of mean final-body returns, Welch's test and a bootstrap.

    The bootstrap resamples each entrant's seeds with replacement (``resamples`` times, seeded) and takes the 2.5
    and 97.5 percentiles of the difference of means. A difference is called *beyond seed noise* when Welch's
    two-sided p < 0.05 and the bootstrap interval excludes 0; with 3 seeds per entrant only large, consistent
    differences pass, which is the point.

    ``paired_p`` is the paired t-test over the seeds both entrants ran (``paired_seeds``; NaN below 2): a final body
    of seed S is evaluated from the same starts whatever the entrant (:func:`coevo.search.final.final`), so from
    random starts, where the starts' luck is shared by every entrant of a seed, pairing removes it. It is reported
    beside the verdict, which stays the unpaired one.
    """
    from scipy import stats

    finals = with_entrants(finals)
    rng = np.random.default_rng(seed)
    rows = []
    for terrain in _terrains(finals["terrain"]):
        here = finals[finals["terrain"] == terrain]
        for a, b in itertools.combinations(_order(here["entrant_name"]), 2):
            x = here.loc[here["entrant_name"] == a, "return_mean"].to_numpy(float)
            y = here.loc[here["entrant_name"] == b, "return_mean"].to_numpy(float)
            diff = float(x.mean() - y.mean())
            if len(x) > 1 and len(y) > 1 and (x.std() > 0 or y.std() > 0):
                p = float(stats.ttest_ind(x, y, equal_var=False).pvalue)
            else:
                p = math.nan
            boot = rng.choice(x, (resamples, len(x))).mean(1) - rng.choice(y, (resamples, len(y))).mean(1)
            lo, hi = (float(v) for v in np.percentile(boot, [2.5, 97.5]))
            beyond = bool(p < 0.05 and (lo > 0 or hi < 0))
            verdict = f"{a} {'>' if diff > 0 else '<'} {b}" if beyond else "within seed noise"
            by_seed = [here[here["entrant_name"] == n].groupby("seed")["return_mean"].mean() for n in (a, b)]
            both = pd.concat(by_seed, axis=1, join="inner").to_numpy(float)
            d = both[:, 0] - both[:, 1]
            paired = float(stats.ttest_rel(both[:, 0], both[:, 1]).pvalue) if len(d) > 1 and d.std() > 0 else math.nan
            rows.append({"terrain": terrain, "a": a, "b": b, "difference": diff, "bootstrap_lo": lo,
                         "bootstrap_hi": hi, "welch_p": p, "beyond_seed_noise": beyond, "verdict": verdict,
                         "paired_seeds": len(d), "paired_p": paired})  # fmt: skip
    return pd.DataFrame(rows)


def progress(runs: pd.DataFrame, tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Each run's search progress against its env steps: run_id, entrant, terrain, seed, env_steps, value.

    ``tables`` maps run ids to their ``training`` rows (a ``coevo train`` run: the mean training return, a rolling
    mean over 10 iterations) or ``generations`` rows (a sweep: the generation's mean fitness). Both are the
    return of the bodies the search is sampling at that point, averaged over them; ``best`` is its running maximum.
    """
    out = []
    for _, r in runs.iterrows():
        t = tables.get(r["run_id"])
        if t is None or t.empty:
            continue
        if r["kind"] == "train":
            t = t.sort_values("iteration")
            value = t["return_mean"].ffill().rolling(10, min_periods=1).mean().to_numpy()
        else:
            t = t.sort_values("generation")
            value = t["mean_fitness"].to_numpy()
        out.append(pd.DataFrame({"run_id": r["run_id"], "entrant": entrant_name(r["kind"], r["method"]),
                                 "terrain": r["terrain"], "seed": int(r["seed"]),
                                 "env_steps": t["env_steps"].to_numpy(), "value": value}))  # fmt: skip
    if not out:
        return pd.DataFrame(columns=["run_id", "entrant", "terrain", "seed", "env_steps", "value", "best"])
    df = pd.concat(out, ignore_index=True)
    df["best"] = df.groupby("run_id")["value"].cummax()
    rank = {name: i for i, name in enumerate(_order(df["entrant"]))}
    return df.sort_values("entrant", key=lambda c: c.map(rank), kind="stable").reset_index(drop=True)


def thresholds(prog: pd.DataFrame, fractions: tuple[float, ...] = (0.5, 0.75, 0.9)) -> dict[str, list[float]]:
    """Per terrain, return levels to reach: ``fractions`` of the highest level any run reached there."""
    return {t: [round(f * float(g["best"].max()), 1) for f in fractions] for t, g in prog.groupby("terrain")}


def steps_to_threshold(prog: pd.DataFrame, levels: dict[str, list[float]]) -> pd.DataFrame:
    """Per terrain, entrant and level: the env steps each seed first reached it (median over seeds that did)."""
    rows = []
    for terrain in _terrains(prog["terrain"]):
        here = prog[prog["terrain"] == terrain]
        for name in _order(here["entrant"]):
            mine = here[here["entrant"] == name]
            for level in levels.get(terrain, []):
                hit = [float(g.loc[g["best"] >= level, "env_steps"].min()) if (g["best"] >= level).any() else math.nan
                       for _, g in mine.groupby("run_id")]  # fmt: skip
                done = [h for h in hit if h == h]
                median = float(np.median(done)) if done else math.nan
                rows.append({"terrain": terrain, "entrant": name, "level": level, "seeds": len(hit),
                             "reached": len(done), "median_env_steps": median})  # fmt: skip
    return pd.DataFrame(rows)


def body_groups(row: pd.Series, muscle_names: list[str]) -> dict[str, dict[str, float]]:
    """A finals row's body as ``{muscle group: {sigma, nu, kappa}}``, left and right averaged (for the radars)."""
    names = list(muscle_names)
    if len(row["sigma"]) != len(names):  # rows of a symmetric space once held one muscle per left/right group
        from coevo.morphology.symmetry import SymmetryGroups

        names = [names[i] for i in SymmetryGroups.from_names(names).representatives]
    groups: dict[str, dict[str, list[float]]] = {}
    for name, s, n, k in zip(names, row["sigma"], row["nu"], row["kappa"], strict=True):
        base = name[:-2] if name.endswith(("_l", "_r")) else name
        g = groups.setdefault(base, {"sigma": [], "nu": [], "kappa": []})
        g["sigma"].append(s), g["nu"].append(n), g["kappa"].append(k)
    return {b: {p: float(np.mean(v)) for p, v in g.items()} for b, g in groups.items()}


def mean_bodies(finals: pd.DataFrame, muscle_names: list[str]) -> dict[str, dict[str, dict[str, float]]]:
    """Each entrant's final body per terrain, averaged over seeds: ``{"<entrant> on <terrain>": groups}``."""
    finals = with_entrants(finals)
    out = {}
    for terrain in _terrains(finals["terrain"]):
        here = finals[finals["terrain"] == terrain]
        for name in _order(here["entrant_name"]):
            bodies = [body_groups(r, muscle_names) for _, r in here[here["entrant_name"] == name].iterrows()]
            out[f"{name} on {ground(terrain)}"] = {
                g: {p: float(np.mean([b[g][p] for b in bodies])) for p in bodies[0][g]} for g in bodies[0]
            }
    return out


def terrain_bodies(bodies: dict[str, dict[str, Any]], muscle_names: list[str]) -> pd.DataFrame:
    """How far apart a design policy's bodies per terrain are (:func:`coevo.rl.evaluate.design_per_terrain`).

    One row per pair of terrains: the latent distance ‖z_a − z_b‖, and per parameter the mean over muscles of
    |θ_a − θ_b| (multipliers) with the muscle group that differs most.
    """
    rows = []
    for a, b in itertools.combinations(list(bodies), 2):
        ta, tb = bodies[a]["triads"], bodies[b]["triads"]
        diff = np.abs(ta - tb)
        row = {"a": a, "b": b, "latent_distance": float(np.linalg.norm(bodies[a]["z"] - bodies[b]["z"]))}
        for j, p in enumerate(("sigma", "nu", "kappa")):
            row[f"mean_abs_d{p}"] = float(diff[:, j].mean())
            row[f"most_{p}"] = muscle_names[int(diff[:, j].argmax())]
        rows.append(row)
    return pd.DataFrame(rows)


def search_label(entrant: str, seed: int) -> str:
    """The search a finals row's body came from: its label without the seed (a study's run ids carry it, ``-seed1``)."""
    return re.sub(rf"(^|-)seed{int(seed)}(?=-|$)", "", entrant).strip("-") or entrant


def terrain_matrix(finals: pd.DataFrame) -> pd.DataFrame:
    """Bodies × terrains: each finals row's return per terrain kind (its ``return_<kind>`` columns), mean over seeds.

    Rows are the searches (the entrants' labels without their seed, so a study's ``walk-seed0`` … ``walk-seed2`` are
    one row, ``walk``); columns the kinds any row was evaluated on, their mean, and the seeds averaged. For bodies
    evaluated on a mix (``coevo final --set terrain=walk+rough+hilly+stair``, or a study's ``final.terrain``), so each
    body meets every ground after the same fine-tuning.
    """
    from coevo.sim.terrain import KINDS

    cols = [f"return_{k}" for k in KINDS if f"return_{k}" in finals and finals[f"return_{k}"].notna().any()]
    seeds = finals["seed"] if "seed" in finals else pd.Series(0, index=finals.index)
    search = [search_label(e, s) for e, s in zip(finals["entrant"], seeds, strict=True)]
    grouped = finals.assign(entrant=search).groupby("entrant", sort=False)
    table = grouped[cols].mean()
    table.columns = [c.removeprefix("return_") for c in cols]
    table["mean"] = table.mean(axis=1)
    table["seeds"] = grouped.size()
    return table.reset_index()
