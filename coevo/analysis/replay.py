"""``coevo replay``: a sweep's candidate bodies under one frozen controller, each from its own fitness starts.

A sweep's generation mean moves with three things at once: the shared controller (the update rule), fine-tuning,
and the bodies CMA-ES happened to sample. Replaying every candidate body with one controller that never changes (the
sweep's start controller, say) takes the first two away: what is left is how much the generation mean moves with
the bodies alone. Its collapse ratio (:func:`coevo.analysis.inner_loop.collapse_ratio`) is the floor an update rule
is measured against: a rule cannot keep the sweep's own ratio above what a frozen controller gives on the same
bodies. Each body is evaluated as its candidate was (the sweep's episodes, seeds, evaluation policy and task), so
replayed with the controller the candidate's generation started from, a row repeats that candidate's
``return_before``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from coevo.analysis.inner_loop import collapse_ratio
from coevo.config import load_config
from coevo.errors import InputError
from coevo.experiment import ExperimentConfig, eval_episodes, upgrade_stored
from coevo.location import Location
from coevo.results.store import load as load_table
from coevo.rl.evaluate import evaluate, load_controller
from coevo.rl.shipped import controller_name
from coevo.rl.train import design_space, with_run_basis
from coevo.search.driver import fitness_seeds
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig


def replay(
    run_dir: str | Path | Location,
    controller: str | Path,
    generations: int | None = None,
    stream: TextIO | None = sys.stderr,
) -> pd.DataFrame:
    """One row per evaluated candidate of the sweep in ``run_dir``, with ``frozen``: ``controller`` on its body.

    Beside it the candidate's ``return_before`` and ``fitness`` as the sweep measured them. ``controller`` is a
    checkpoint, run folder or shipped name; ``generations`` replays only the first that many.
    """
    if generations is not None and generations < 1:
        raise InputError(f"--generations must be >= 1, got {generations}")
    run_dir = Location.of(run_dir)
    if not (run_dir / "config.yaml").is_file():
        raise InputError(f"{run_dir}: not a sweep folder (no config.yaml)")
    cfg = with_run_basis(load_config(ExperimentConfig, run_dir / "config.yaml", migrate=upgrade_stored), run_dir)
    candidates = load_table(run_dir, "candidates")
    candidates = candidates[candidates.status != "failed"].sort_values(["generation", "candidate"])
    if generations is not None:
        candidates = candidates[candidates.generation < generations]
    if candidates.empty:
        raise InputError(f"{run_dir}: no evaluated candidate to replay")
    space = design_space(cfg)  # the sweep's own space: its z decode to the bodies its candidates had
    ctrl = load_controller(controller)
    episodes = eval_episodes(cfg)
    task = cfg.task  # the sweep's (random starts or not), whatever the controller was trained with
    env = MyoLegVecEnv(cfg.terrain, SimConfig(num_envs=episodes, threads=1), task)
    rows = []
    try:
        for n, r in enumerate(candidates.itertuples(index=False), 1):
            triads = space.decode(np.asarray(r.z, dtype=float)).triads
            seed = fitness_seeds(cfg.sweep.seed, int(r.generation), cfg.sweep.eval_seeds)
            out = evaluate(ctrl, triads, cfg.terrain, episodes, seed, task=task, env=env, policy=cfg.sweep.eval_policy)
            rows.append({"generation": int(r.generation), "candidate": int(r.candidate), "frozen": out["return_mean"],
                         "frozen_length": out["length_mean"], "return_before": float(r.return_before),
                         "fitness": float(r.fitness)})  # fmt: skip
            if stream is not None and (n % 8 == 0 or n == len(candidates)):
                stream.write(f"[replay] {n}/{len(candidates)} bodies\n")
                stream.flush()
    finally:
        env.close()
    table = pd.DataFrame(rows)
    table.attrs["controller"] = controller_name(ctrl.path)  # a shipped one by its name
    return table


def replay_summary(table: pd.DataFrame) -> dict[str, Any]:
    """Per generation the mean of each column, the collapse ratio of each, and the bodies' spread when frozen.

    The spread is the frozen controller's, within a generation (sd over its bodies) and between generations (sd of
    the generation means). ``edge`` is the sweep's ``return_before`` minus ``frozen`` per generation: how far the
    shared controller the generation started from is above (or below) the frozen one on the bodies being sampled.
    """
    means = table.groupby("generation")[["frozen", "return_before", "fitness"]].mean().reset_index()

    def ratio(col: str) -> float:
        return collapse_ratio(means.rename(columns={col: "mean_fitness"})[["generation", "mean_fitness"]])

    means["edge"] = means.return_before - means.frozen  # the shared controller over the frozen one, on these bodies
    within = table.groupby("generation").frozen.std(ddof=1)
    return {
        "controller": table.attrs.get("controller"),
        "generations": len(means),
        "bodies": len(table),
        "collapse_frozen": ratio("frozen"),
        "collapse_before": ratio("return_before"),
        "collapse_fitness": ratio("fitness"),
        "edge_mean": float(means.edge.mean()),
        "edge_min": float(means.edge.min()),
        "frozen_mean": float(means.frozen.mean()),
        "frozen_sd_within_generation": float(within.mean()) if within.notna().any() else math.nan,
        "frozen_sd_of_generation_means": float(means.frozen.std(ddof=1)) if len(means) > 1 else math.nan,
        "per_generation": means.to_dict(orient="list"),
    }


def describe(summary: dict[str, Any]) -> str:
    """The summary as lines to print."""
    s = summary
    lines = [
        f"coevo replay: {s['bodies']} bodies of {s['generations']} generations under the frozen {s['controller']}",
        f"collapse ratio (lowest generation mean / best so far, past generation 5): frozen {s['collapse_frozen']:.3f}"
        f", the sweep's return_before {s['collapse_before']:.3f}, its fitness {s['collapse_fitness']:.3f}",
        f"frozen: mean {s['frozen_mean']:.1f}, sd over a generation's bodies {s['frozen_sd_within_generation']:.1f}, "
        f"sd of the generation means {s['frozen_sd_of_generation_means']:.1f}",
        f"the sweep's shared controller over the frozen one on the same bodies (return_before - frozen): mean "
        f"{s['edge_mean']:+.1f}, lowest generation {s['edge_min']:+.1f}",
        f"{'generation':>10}{'frozen':>10}{'before':>10}{'fitness':>10}{'edge':>10}",
    ]
    g = s["per_generation"]
    for i, gen in enumerate(g["generation"]):
        lines.append(f"{gen:>10}{g['frozen'][i]:>10.1f}{g['return_before'][i]:>10.1f}{g['fitness'][i]:>10.1f}"
                     f"{g['edge'][i]:>+10.1f}")  # fmt: skip
    return "\n".join(lines)
