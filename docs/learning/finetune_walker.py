"""What the sweep's fine-tuning does to a walking controller: each lever on the same bodies, seeds and episodes.

A sweep candidate's fitness is the shared controller fine-tuned on its body (``coevo.search.worker``). From the
distilled ``sde-sac``, which walks, a 6-generation sweep lost walkers to its fine-tuning (README, "A walking coevo
controller"). This script measures the levers without the sweep's CMA-ES in the way: it takes bodies from a sweep's
candidates table (spread over that sweep's fitness, so walkers and fallers both), and runs one
:class:`~coevo.search.worker.CandidateWorker` per lever over them, each body with the same fine-tuning seed and
evaluation seed under every lever. It writes one row per (lever, body) to ``OUT/rows.csv`` and a summary per lever
to ``OUT/summary.csv``, and prints the summary.

    python docs/learning/finetune_walker.py --sweep RUN --out OUT --bodies 12 \
        --lever default= --lever lr3e-5=sweep.finetune_lr=3e-5 ...

A lever is ``NAME=KEY=VALUE[,KEY=VALUE...]`` of sweep config overrides laid over ``RUN/config.yaml`` (with
``sweep.finetune_iterations`` 5 and ``sweep.finetune_critic_iterations`` 2, the sweep's defaults, unless a lever sets
them). ``--repeats R`` fine-tunes each body R times with different seeds, to show the gain's own spread.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from coevo.config import load_config, to_dict
from coevo.experiment import ExperimentConfig
from coevo.rl.train import design_space
from coevo.search.driver import controller_weights
from coevo.search.worker import CandidateWorker, load_numpy

DEFAULTS = ("sweep.finetune_iterations=5", "sweep.finetune_critic_iterations=2")
WALKED = 999.5  # a mean episode length at the time-out: every evaluation episode walked


def bodies(run: Path, n: int) -> pd.DataFrame:
    """``n`` candidates of the sweep at ``run``, evenly spaced over its fitness ranking (lowest to highest)."""
    table = pd.read_parquet(run / "candidates")
    table = table[table["status"] == "ok"].sort_values("fitness").reset_index(drop=True)
    picks = np.unique(np.linspace(0, len(table) - 1, n).round().astype(int))
    return table.iloc[picks].reset_index(drop=True)


def parse_lever(text: str) -> tuple[str, list[str]]:
    """``NAME=KEY=VALUE[,KEY=VALUE...]`` as the lever's name and its overrides."""
    name, _, overrides = text.partition("=")
    if not name:
        raise SystemExit(f"--lever {text!r}: expected NAME=KEY=VALUE[,KEY=VALUE...]")
    return name, [o for o in overrides.split(",") if o]


def run_lever(run: Path, overrides: list[str], table: pd.DataFrame, repeats: int, seed: int) -> list[dict]:
    """One worker with the lever's config fine-tunes the sweep's controller on each body; one row per fine-tuning."""
    cfg = load_config(ExperimentConfig, run / "config.yaml", [*DEFAULTS, *overrides])
    space = design_space(cfg)
    cfg, weights, _ = controller_weights(cfg, cfg.sweep.controller)
    worker = CandidateWorker(to_dict(cfg), 0, space)
    rows = []
    try:
        for b, body in table.iterrows():
            z = np.asarray(body["z"])
            # The evaluation before, as the worker's own (its generator left as it was found), with its lengths.
            load_numpy(worker.runner.alg.actor, worker.runner.alg.critic, weights)
            first = worker._evaluate(space.decode(z).triads, seed)
            for r in range(repeats):
                out = worker.evaluate_candidate(weights, z, seed, seed + 1000 * r + b, before=False)
                rows.append({"body": b, "repeat": r, "generation": int(body["generation"]),
                             "candidate": int(body["candidate"]), "before": first["return_mean"],
                             "length_before": first["length_mean"], "after": out["fitness"],
                             "length_after": out["length_mean"], "env_steps": out["env_steps"] + first["env_steps"],
                             "wall_s": out["wall_s"]})  # fmt: skip
    finally:
        worker.close()
    return rows


def summarise(rows: pd.DataFrame) -> dict[str, float]:
    """A lever's mean gain with its 95 % interval, and how many bodies walked the whole episode before and after."""
    gain = rows["after"] - rows["before"]
    walked_before = rows["length_before"] >= WALKED
    walked_after = rows["length_after"] >= WALKED
    kept, made = walked_before & walked_after, ~walked_before & walked_after
    half = 1.96 * gain.std(ddof=1) / math.sqrt(len(gain)) if len(gain) > 1 else float("nan")
    return {"runs": len(rows), "gain": gain.mean(), "gain_ci95": half, "improved": (gain > 0).mean(),
            "walkers_before": int(walked_before.sum()), "walkers_after": int(walked_after.sum()),
            "walkers_kept": int(kept.sum()), "walkers_made": int(made.sum()),
            "length_before": rows["length_before"].mean(), "length_after": rows["length_after"].mean(),
            "env_steps": rows["env_steps"].mean(), "wall_s": rows["wall_s"].mean()}  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    """Run every ``--lever`` over the same bodies and append their rows and summaries to ``--out``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweep", type=Path, required=True, help="a sweep's run folder: its config and candidates")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--bodies", type=int, default=12)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0, help="the evaluation seed; fine-tuning seeds derive from it")
    ap.add_argument("--lever", action="append", required=True, help="NAME=KEY=VALUE[,KEY=VALUE...]")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    table = bodies(args.sweep, args.bodies)
    summary = []
    for text in args.lever:
        name, overrides = parse_lever(text)
        t0 = time.perf_counter()
        rows = pd.DataFrame(run_lever(args.sweep, overrides, table, args.repeats, args.seed))
        rows.insert(0, "lever", name)
        path = args.out / "rows.csv"
        rows.to_csv(path, mode="a", header=not path.exists(), index=False, lineterminator="\n")
        summary.append({"lever": name, "overrides": " ".join(overrides), **summarise(rows)})
        print(f"[finetune_walker] {name}: {summary[-1]} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    frame = pd.DataFrame(summary)
    path = args.out / "summary.csv"
    frame.to_csv(path, mode="a", header=not path.exists(), index=False, lineterminator="\n", quoting=csv.QUOTE_MINIMAL)
    print(frame.to_string(index=False))


if __name__ == "__main__":
    main()
