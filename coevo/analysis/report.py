"""``coevo report``: an HTML page, its figures and a summary table for training runs and sweeps.

Everything is read through :func:`coevo.results.load`; the page embeds its PNGs, which are also written beside
it. Each figure answers one of the paper's questions: learning curves against env steps and wall time (RQ1,
efficiency), CMA-ES progress per generation, the basis's scree plot (RQ4, the latent dimension k), radar charts of
the evolved triads per muscle group (RQ2 triad synergy across the σ-, ν-, κ-only and full runs; RQ3 symmetric
against asymmetric), a few frames of each run's best design walking with its gait metrics, and a summary table
(also Markdown and CSV). Partial results (a sweep still running, a run without a design yet) are reported with
what is missing named; a folder with no coevo run is an error.
"""

from __future__ import annotations

import base64
import html
import json
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
import pandas as pd

from coevo.analysis.inner_loop import inner_loop_summary
from coevo.config import load_config
from coevo.errors import InputError
from coevo.experiment import ExperimentConfig, upgrade_stored
from coevo.location import Location
from coevo.results import figures
from coevo.results.store import load
from coevo.rl import checkpoint

TABLE_OF_KIND = {"train": "training", "sweep": "generations"}


@dataclass
class Run:
    """One training run or sweep found under a report's folders."""

    kind: str  # train | sweep
    folder: Location
    label: str
    table: pd.DataFrame
    candidates: pd.DataFrame | None = None
    design: dict[str, Any] | None = None
    checkpoint: str | None = None
    basis: str | None = None
    missing: list[str] = field(default_factory=list)

    @property
    def method(self) -> str:
        """The run's method name as its rows state it."""
        return str(self.table["method"].iloc[0])


def find_runs(dirs: Sequence[str | Path]) -> list[Run]:
    """Every training run and sweep below ``dirs`` (paths or URIs), with what each lacks named."""
    runs: list[Run] = []
    for d in dirs:
        root = Location.of(d)
        if not root.exists():
            raise InputError(f"report: {d}: no such folder")
        found: dict[str, tuple[str, Location]] = {}
        for kind, pattern in (("train", "training/*.parquet"), ("sweep", "generations/*.parquet"),
                              ("sweep", "candidates/*.parquet"), ("sweep", "sweep_state.pt")):  # fmt: skip
            for f in root.files(pattern):
                folder = f.parent if pattern == "sweep_state.pt" else f.parent.parent
                found.setdefault(folder.path, (kind, folder))
        if not found:
            raise InputError(
                f"report: {d}: no coevo run below it (no training, generations or candidates table, no sweep state)"
            )
        for _, (kind, folder) in sorted(found.items()):
            rel = PurePosixPath(folder.path).relative_to(root.path) if folder.path != root.path else None
            label = f"{Path(str(root)).name}/{rel}" if rel else Path(str(root)).name
            runs.append(_read_run(kind, folder, label))
    return runs


def _read_run(kind: str, folder: Location, label: str) -> Run:
    missing: list[str] = []
    try:
        table = load(folder, TABLE_OF_KIND[kind])
    except InputError:
        table = pd.DataFrame()
        missing.append(f"{label}: no {TABLE_OF_KIND[kind]} rows yet")
    run = Run(kind, folder, label, table, missing=missing)
    design_file = folder / ("learned_design.json" if kind == "train" else "best_design.json")
    if design_file.is_file():
        run.design = json.loads(design_file.read_text())
    else:
        missing.append(f"{label}: no {design_file.name} yet")
    if kind == "sweep":
        try:
            run.candidates = load(folder, "candidates")
        except InputError:
            missing.append(f"{label}: no candidates rows yet")
        if (folder / "basis.npz").is_file() and folder.local is not None:
            run.basis = str(folder.local / "basis.npz")
    ckpt_folder = folder if kind == "train" else folder / "shared"
    found = checkpoint.checkpoints(ckpt_folder.local) if ckpt_folder.local else []
    if found:
        run.checkpoint = str(found[-1])
    else:
        missing.append(f"{label}: no local checkpoint (frames need one)")
    if kind == "train" and (folder / "config.yaml").is_file():
        try:
            basis = load_config(ExperimentConfig, folder / "config.yaml", migrate=upgrade_stored).design.basis
        except InputError as err:
            missing.append(f"{label}: its config.yaml does not load ({err})")
        else:
            if Path(basis).is_file():
                run.basis = basis
    return run


def _final(run: Run) -> tuple[float, float]:
    """Final return ± spread: the last tenth of a run's iterations, or a sweep's last generation's candidates."""
    if run.table.empty:
        return math.nan, math.nan
    if run.kind == "train":
        t = run.table.sort_values("iteration")["return_mean"].dropna()
        tail = t.tail(max(1, len(t) // 10))
        return float(tail.mean()), float(tail.std(ddof=0))
    last = int(run.table["generation"].max())
    if run.candidates is not None and not run.candidates.empty:
        fit = run.candidates.loc[run.candidates["generation"] == last, "fitness"].dropna()
        if len(fit):
            return float(fit.mean()), float(fit.std(ddof=0))
    return float(run.table.loc[run.table["generation"] == last, "mean_fitness"].iloc[0]), math.nan


def _steps_to(run: Run, threshold: float) -> float:
    """Env steps when the (rolling) return or a generation's mean fitness first reached ``threshold``."""
    if run.table.empty:
        return math.nan
    if run.kind == "train":
        t = run.table.sort_values("iteration")
        reached = t["env_steps"][t["return_mean"].rolling(20, min_periods=1).mean() >= threshold]
    else:
        t = run.table.sort_values("generation")
        reached = t["env_steps"][t["mean_fitness"] >= threshold]
    return float(reached.iloc[0]) if len(reached) else math.nan


def summary_table(runs: Sequence[Run], threshold: float) -> pd.DataFrame:
    """One row per run: what ran, its budget, final return ± spread, steps to ``threshold``, best design, gait."""
    rows = []
    for run in runs:
        final, spread = _final(run)
        t = run.table
        has = not t.empty
        rows.append({
            "run": run.label, "kind": run.kind, "experiment": t["experiment"].iloc[0] if has else "?",
            "method": run.method if has else "?",
            "terrain": t["terrain"].iloc[0] if has else "?", "seed": int(t["seed"].iloc[0]) if has else -1,
            "iterations_or_generations": int(len(t)), "env_steps": int(t["env_steps"].max()) if has else 0,
            "wall_min": float(t["wall_s"].max() / 60) if has else math.nan,
            "final_return": final, "final_spread": spread, f"env_steps_to_{threshold:g}": _steps_to(run, threshold),
            "best_fitness": float(run.design["fitness"]) if run.design and "fitness" in run.design else math.nan,
            "platform": _platforms(run),
        })  # fmt: skip
    return pd.DataFrame(rows)


def _platforms(run: Run) -> str:
    """The platforms that computed a run's rows, joined by ``; `` (empty for rows of a coevo that did not record it).

    More than one means its figures need not repeat to the last digit on any one machine (README, "Where a sweep
    repeats").
    """
    tables = [run.table, run.candidates if run.candidates is not None else pd.DataFrame()]
    return _joined(p for t in tables if "platform" in t for p in t["platform"].dropna())


def _joined(platforms: Iterable[str]) -> str:
    """Platforms as one cell: each once, sorted, joined by ``; `` (a cell already joined counts as its parts)."""
    return "; ".join(sorted({part for p in platforms if p for part in p.split("; ")}))


def _aggregate(summary: pd.DataFrame) -> pd.DataFrame:
    """Runs that differ only in their seed, together: final return mean ± spread over them, best design.

    Runs are together when kind, experiment, method, terrain and budget (iterations or generations) agree, so a
    sweep's short pretraining never averages with a long learning run of the same method.
    """
    keys = ["kind", "experiment", "method", "terrain", "iterations_or_generations"]
    g = summary.groupby(keys, sort=True)
    return g.agg(runs=("run", "count"), seeds=("seed", "nunique"), final_return=("final_return", "mean"),
                 spread_over_runs=("final_return", lambda x: float(np.std(x, ddof=0))),
                 env_steps=("env_steps", "max"), best_fitness=("best_fitness", "max"),
                 platforms=("platform", _joined)).reset_index()  # fmt: skip


def _frames(run: Run, n: int, out: Path, missing: list[str]) -> dict[str, Any] | None:
    """``n`` frames of the run's design walking (a strip image) and that rollout's gait metrics."""
    from coevo.rl.evaluate import load_controller
    from coevo.rl.render import RenderError, check_gl, strip

    if run.checkpoint is None or run.design is None:
        return None
    try:
        check_gl()
        ctl = load_controller(run.checkpoint)
        triads = ctl.space.decode(np.asarray(run.design["z"], dtype=float)).triads
        return strip(ctl, triads, ctl.cfg.terrain, out / f"frames-{_slug(run.label)}.jpg", 1.5, n)
    except (RenderError, InputError) as err:
        missing.append(f"{run.label}: frames skipped ({err})")
        return None


def _final_of(rows: pd.DataFrame) -> float:
    """A training run's final return: the mean over the last tenth of its iterations."""
    t = rows.sort_values("iteration")["return_mean"].dropna()
    return float(t.tail(max(1, len(t) // 10)).mean()) if len(t) else math.nan


def _k_of(method: str) -> int | None:
    """The k of an SDE run from its method name (``sde`` is k = 5, ``sde-k3`` k = 3); None for other methods."""
    if method == "sde":
        return 5
    if method.startswith("sde-k") and method[5:].isdigit():
        return int(method[5:])
    return None


@dataclass
class StudySection:
    """A study root's figures (one per grid, the radars, return against k) and a table per figure."""

    name: str
    figures: dict[str, Path]
    captions: dict[str, str]
    tables: dict[str, pd.DataFrame]


def study_section(root: Location, out: Path, missing: list[str]) -> StudySection | None:
    """The paper's figures for a ``coevo study`` root (its ``runs`` table), or None when ``root`` is no study.

    Per grid of the study: return against env steps, one panel per terrain, one line per method, mean and 95 %
    interval over seeds (Figure 3 for ``figure3``; a grid without ``sde`` is drawn against the study's ``sde``
    runs on its terrains, as the triad, symmetry and k ablations are). Radars as small multiples, one per
    (method, terrain), the learned design's mean over seeds. Return against k where several k ran. Each figure's
    table: final return (mean over a run's last tenth of iterations) per method and terrain, mean ± 95 % interval.
    """
    if not root.files("runs/*.parquet"):
        return None
    runs_all = load(root, "runs")
    runs = runs_all[(runs_all["kind"] == "train") & (runs_all["folder"].str.len() > 0)]
    name = str(runs_all["experiment"].iloc[0]) if len(runs_all) else root.name
    section = StudySection(name, {}, {}, {})
    compared = bool(root.files("finals/*.parquet"))
    if compared:  # a comparison of searches stands on its finals, whatever kinds its runs are
        _comparison(root, runs_all, section, out)
    try:
        training = load(root, "training")
    except InputError:
        training = pd.DataFrame(columns=["run_id"])  # a study of sweeps, or none begun: no training rows
    training = training[training["run_id"].isin(set(runs["run_id"]))]
    finals = pd.DataFrame([{"run_id": rid, "method": g["method"].iloc[0], "terrain": g["terrain"].iloc[0],
                            "seed": int(g["seed"].iloc[0]), "final_return": _final_of(g)}
                           for rid, g in training.groupby("run_id")])  # fmt: skip
    if finals.empty:
        if not compared:
            missing.append(f"study {name}: no training rows yet")
        return section
    for group in dict.fromkeys(runs["group"]):
        mine = runs[runs["group"] == group]
        ids = set(mine["run_id"])
        if "sde" not in set(mine["method"]):  # an ablation: against the study's sde runs on its terrains
            ids |= set(runs.loc[(runs["method"] == "sde") & runs["terrain"].isin(set(mine["terrain"])), "run_id"])
        rows = training[training["run_id"].isin(ids)]
        if rows.empty:
            missing.append(f"study {name}: grid {group} has no training rows yet")
            continue
        key = f"study {group}"
        section.figures[key] = figures.terrain_curves(rows, out / f"study-{_slug(group)}.png", f"{name}: {group}")
        section.captions[key] = (f"Grid {group} of study {name}: mean episode return per terrain and method, mean "
                                 "over seeds with the 95 % interval.")  # fmt: skip
        section.tables[key] = _final_table(finals[finals["run_id"].isin(ids)])
    designs: dict[str, list[dict[str, Any]]] = {}
    for _, r in runs.iterrows():
        f = Location.of(r["folder"]) / "learned_design.json"
        if f.is_file():
            d = json.loads(f.read_text())
            if d.get("dim") and d.get("groups"):
                designs.setdefault(f"{r['method']} on {r['terrain']}", []).append(d["groups"])
    if designs:
        mean = {label: {g: {p: float(np.mean([d[g][p] for d in ds])) for p in ds[0][g]} for g in ds[0]}
                for label, ds in designs.items()}  # fmt: skip
        section.figures["study radars"] = figures.radar_grid(mean, out / "study-radars.png")
        section.captions["study radars"] = ("RQ2 and RQ3: each method's learned design (the design policy's mean, "
                                            "averaged over seeds), one radar per method and terrain.")  # fmt: skip
    k = finals.assign(k=finals["method"].map(_k_of)).dropna(subset=["k"])
    k = k[k["terrain"] == "walk"] if "walk" in set(k["terrain"]) else k
    if k["k"].nunique() > 1:
        section.figures["study k"] = figures.k_curve(k, out / "study-k.png")
        section.captions["study k"] = "RQ4: final return against k, each seed and the mean with its 95 % interval."
        section.tables["study k"] = _final_table(k)
    return section


def _comparison(root: Location, runs: pd.DataFrame, section: StudySection, out: Path) -> None:
    """The comparison of design searches (a study with a ``final:`` step) into ``section``."""
    from coevo.analysis import comparison
    from coevo.morphology.triad import muscle_names
    from coevo.sim.myoleg import load_model

    bodies = load(root, "finals")
    if not runs.empty:  # where each body was searched, when the final step put it on other ground
        searched = runs.drop_duplicates("run_id", keep="last").set_index("run_id")["terrain"]
        bodies = bodies.assign(searched_on=bodies["run_id"].map(searched))
    section.tables["study final bodies"] = comparison.final_bodies(bodies)
    matrix = comparison.terrain_matrix(bodies)
    if matrix.shape[1] > 4:  # entrant, mean, seeds and two terrains or more: bodies met several grounds
        section.tables["study body x terrain"] = matrix
        section.figures["study body x terrain"] = figures.terrain_matrix(matrix, out / "study-body-x-terrain.png")
        section.captions["study body x terrain"] = (
            "Each search's final body (mean over its seeds, their number in brackets) on each ground after the same "
            "fine-tuning on the mix; shades per column, darkest the ground's best body."
        )
    section.tables["study differences"] = comparison.differences(bodies)
    tables = {}
    for _, r in runs[(runs["folder"].str.len() > 0) & runs["kind"].isin(TABLE_OF_KIND)].iterrows():  # start: none
        try:
            tables[r["run_id"]] = load(r["folder"], TABLE_OF_KIND[r["kind"]])
        except InputError:
            continue  # a run not begun yet
    prog = comparison.progress(runs, tables)
    if not prog.empty:
        levels = comparison.thresholds(prog)
        section.tables["study steps to threshold"] = comparison.steps_to_threshold(prog, levels)
        section.figures["study progress"] = figures.threshold_curves(prog, levels, out / "study-progress.png")
        section.captions["study progress"] = (
            "Each search's progress against its own env steps: the best (running maximum) of the mean return of the "
            "bodies it samples (a coevo train run's training return, a sweep's generation mean fitness); dashed: "
            "50, 75 and 90 % of the highest level reached on that terrain, the steps-to-threshold table's levels."
        )
    model = load_model()
    names = list(muscle_names(model))
    section.figures["study final radars"] = figures.radar_grid(comparison.mean_bodies(bodies, names),
                                                               out / "study-final-radars.png")  # fmt: skip
    section.captions["study final radars"] = (
        "Each entrant's final body (σ, ν, κ per muscle group, left and right averaged), the mean over its seeds."
    )


def _adaptive(trains: Sequence[Run], out: Path, missing: list[str]) -> StudySection | None:
    """Runs whose design policy sees the terrain: its mean body per terrain kind (radars) and how far apart."""
    from coevo.analysis.comparison import terrain_bodies
    from coevo.experiment import terrain_obs
    from coevo.rl.evaluate import design_per_terrain, load_controller
    from coevo.sim.terrain import KINDS, parse_terrain

    section = StudySection("adaptive bodies", {}, {}, {})
    designs: dict[str, dict[str, dict[str, float]]] = {}
    tables = []
    for run in trains:
        if run.checkpoint is None:
            continue
        try:
            ctl = load_controller(run.checkpoint)
        except InputError as err:
            missing.append(f"{run.label}: adaptive bodies: {err}")
            continue
        if ctl.design_policy is None or not terrain_obs(ctl.cfg):
            continue
        kinds = list(parse_terrain(ctl.cfg.terrain)) if len(parse_terrain(ctl.cfg.terrain)) > 1 else list(KINDS)
        bodies = design_per_terrain(ctl, kinds)
        names = list(ctl.space.muscle_names)
        for kind, body in bodies.items():
            designs[f"{run.label}: {kind}"] = ctl.space.summary(body["z"])["groups"]
        tables.append(terrain_bodies(bodies, names).assign(run=run.label))
    if not tables:
        return None
    section.figures["study terrain bodies"] = figures.radar_grid(designs, out / "terrain-bodies.png")
    section.captions["study terrain bodies"] = (
        "Adaptive bodies: the design policy's mean body on each terrain (its start states on that ground, the "
        "terrain group included), σ, ν and κ per muscle group."
    )
    section.tables["study terrain bodies"] = pd.concat(tables, ignore_index=True)
    return section


def _final_table(finals: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (method, terrain), g in finals.groupby(["method", "terrain"], sort=True):
        mean, half = figures.ci95(g["final_return"])
        text = f"{mean:.1f} ± {half:.1f}" if half == half else f"{mean:.1f}"
        rows.append({"method": method, "terrain": terrain, "seeds": len(g), "final_return": mean,
                     "ci95": half, "final return (mean ± 95 %)": text})  # fmt: skip
    return pd.DataFrame(rows)


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in label)


def report(
    dirs: Sequence[str | Path], out: str | Path, frames: int = 3, threshold: float | None = None
) -> dict[str, Any]:
    """Write ``index.html``, every figure as PNG, ``summary.md`` and ``summary.csv`` into ``out``."""
    runs = find_runs(dirs)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    missing = [m for r in runs for m in r.missing]
    trains = [r for r in runs if r.kind == "train" and not r.table.empty]
    sweeps = [r for r in runs if r.kind == "sweep" and not r.table.empty]
    if threshold is None:  # half the best final return reached: a level every method could plausibly reach
        finals = [_final(r)[0] for r in (trains or sweeps)]
        threshold = round(0.5 * max((f for f in finals if math.isfinite(f)), default=0.0), 1)
    made: dict[str, Path] = {}
    if trains:
        made["learning curves"] = figures.return_curves(pd.concat([r.table for r in trains]), out / "learning.png")
    else:
        missing.append("learning curves: no training run with rows")
    if sweeps:
        made["CMA-ES progress"] = figures.cmaes_progress(pd.concat([r.table for r in sweeps]), out / "cmaes.png")
    else:
        missing.append("CMA-ES progress: no sweep with generations")
    basis = next((r.basis for r in runs if r.basis), None)
    if basis:
        from coevo.morphology.spectral import SpectralBasis

        made["spectral basis"] = figures.scree_plot(SpectralBasis.load(basis), out / "scree.png")
    else:
        missing.append("scree plot: no basis file found (a sweep's basis.npz or a run's design.basis)")
    designs = {r.label: r.design["groups"] for r in runs if r.design and r.design.get("groups")}
    if designs:
        made["evolved triads"] = figures.triad_radar(designs, out / "radar.png")
    else:
        missing.append("triad radar: no run has a design yet")
    sections = [sec for d in dirs if (sec := study_section(Location.of(d), out, missing)) is not None]
    adaptive = _adaptive(trains, out, missing)
    if adaptive is not None:
        sections.append(adaptive)
    captions = dict(_CAPTIONS)
    for sec in sections:
        made.update(sec.figures)
        captions.update(sec.captions)
    gaits = {}
    for r in runs if frames > 0 else []:
        shot = _frames(r, frames, out, missing)
        if shot:
            gaits[r.label] = shot
    summary = summary_table(runs, threshold)
    for label, shot in gaits.items():
        for k, v in shot["gait"].items():
            summary.loc[summary["run"] == label, f"gait_{k}"] = v
    summary.to_csv(out / "summary.csv", index=False)
    aggregate = _aggregate(summary)
    md = ["# coevo report", ""]
    for sec in sections:
        for key, table in sec.tables.items():
            md += [f"## Study {sec.name}: {key.removeprefix('study ')}", "", _markdown(table), ""]
            table.to_csv(out / f"{_slug(key)}.csv", index=False)
    inner = inner_loop_table(sweeps)
    if not inner.empty:
        md += ["## Sweeps: the inner loop", "", _markdown(inner), ""]
        inner.to_csv(out / "inner_loop.csv", index=False)
    md += ["## By method", "", _markdown(aggregate), "", "## By run", "", _markdown(summary)]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    page = _html(dirs, made, captions, aggregate, summary, gaits, missing, threshold, sections)
    (out / "index.html").write_text(page)
    return {"page": str(out / "index.html"), "figures": {k: str(v) for k, v in made.items()},
            "frames": {k: str(v["image"]) for k, v in gaits.items()}, "runs": len(runs), "missing": missing,
            "threshold": threshold}  # fmt: skip


def inner_loop_table(sweeps: Sequence[Run]) -> pd.DataFrame:
    """Per sweep: does fine-tuning help (mean gain, worst fifth, share improved), and does the controller collapse."""
    rows = []
    for r in sweeps:
        if r.candidates is None or r.candidates.empty:
            continue
        s = inner_loop_summary(r.candidates, r.table)
        rule = str(r.table.update_rule.iloc[-1])
        rows.append({"sweep": r.label, "update_rule": rule, "generations": s["generations"],
                     "gain_mean": round(s["gain_mean"], 1), "gain_worst_fifth": round(s["gain_min_part"], 1),
                     "improved": round(s["improved"], 2), "collapse_ratio": round(s["collapse_ratio"], 2),
                     "collapse_noise": round(s["collapse_noise"], 2), "collapse_p": round(s["collapse_p"], 3),
                     "update_effect": round(s["update_effect_mean"], 1),
                     "updates_worse": round(s["updates_worse"], 2),
                     "accepted": round(s["accepted"], 2)})  # fmt: skip
    return pd.DataFrame(rows)


def _markdown(df: pd.DataFrame) -> str:
    cells = df.map(lambda v: f"{v:.4g}" if isinstance(v, float) else str(v))
    head = "| " + " | ".join(df.columns) + " |\n|" + "---|" * len(df.columns)
    return head + "\n" + "\n".join("| " + " | ".join(row) + " |" for row in cells.to_numpy().tolist())


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    mime = "image/jpeg" if path.suffix == ".jpg" else "image/png"
    return f'<img src="data:{mime};base64,{data}" alt="{html.escape(path.name)}" style="max-width:100%">'


_CAPTIONS = {
    "learning curves": "RQ1, efficiency: mean episode return against env steps and wall time, mean over seeds.",
    "CMA-ES progress": "The outer loop: best, mean and median fitness per generation, CMA-ES's step size σ.",
    "spectral basis": "RQ4, the latent dimension k: explained variance of the spectral basis per component.",
    "evolved triads": "RQ2 triad synergy and RQ3 symmetry: σ, ν, κ per muscle group of each run's best design.",
}


def _html(dirs: Sequence[str | Path], made: dict[str, Path], captions: dict[str, str], aggregate: pd.DataFrame,
          summary: pd.DataFrame, gaits: dict[str, dict[str, Any]], missing: list[str], threshold: float,
          sections: Sequence[StudySection] = ()) -> str:  # fmt: skip
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>coevo report</title>",
        "<style>body{font-family:sans-serif;max-width:1200px;margin:auto}table{border-collapse:collapse;"
        "font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}</style></head><body>",
        "<h1>coevo report</h1>",
        f"<p>{html.escape(', '.join(map(str, dirs)))} — {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
        f"return threshold {threshold:g}</p>",
        *[
            f"<h2>Study {html.escape(sec.name)}: {html.escape(k.removeprefix('study '))}</h2>"
            + t.drop(
                columns=[
                    c
                    for c in ("final_return", "return_mean", "ci95")
                    if c in t and any("±" in str(x) for x in t.columns)
                ]
            ).to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="—")
            for sec in sections
            for k, t in sec.tables.items()
        ],  # fmt: skip
        "<h2>Summary by method</h2>",
        aggregate.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="—"),
        "<h2>Summary by run</h2>",
        summary.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="—"),
    ]
    for name, path in made.items():
        parts += [f"<h2>{html.escape(name.capitalize())}</h2>", f"<p>{html.escape(captions[name])}</p>", _img(path)]
    if gaits:
        parts.append("<h2>Gaits</h2><p>Each run's best design walking with its controller (side view, the first "
                     "1.5 s or until it falls), and that rollout's gait metrics.</p>")  # fmt: skip
        for label, shot in gaits.items():
            metrics = ", ".join(f"{k} {v:.3g}" for k, v in shot["gait"].items())
            parts += [f"<h3>{html.escape(label)}</h3>", _img(shot["image"]),
                      f"<p>{shot['seconds']:.2f} s ({shot['end']}): {html.escape(metrics)}</p>"]  # fmt: skip
    parts.append("<h2>Missing</h2>")
    parts.append("<ul>" + "".join(f"<li>{html.escape(m)}</li>" for m in missing) + "</ul>" if missing else
                 "<p>Nothing: every figure has its data.</p>")  # fmt: skip
    parts.append("</body></html>")
    return "\n".join(parts)
