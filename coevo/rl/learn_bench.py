"""``coevo bench learn``: configs trained for the same env-step budget in one sitting, compared at fixed marks.

Each config trains with :func:`coevo.rl.train.train` into a folder of its own (kept, so a run can be looked at or
continued with ``coevo train --resume``). For each, the bench reads the training table and reports, at marks of
the budget (default 10 %, 25 %, 50 %, 100 %), the mean training return and episode length over the iterations
around the mark (a window of 5 % of the budget, so one noisy iteration does not decide a row), its env steps per
second and wall time, and the return it had reached at the quickest entrant's wall time (a lever that costs speed
is measured per minute as well as per env step). Runs that already finished in the output folder are read, not
trained again, so a bench interrupted by the machine can be started again with the same arguments. Learning is
noisy: name the seeds.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from coevo.config import ConfigError, load_config, to_dict
from coevo.experiment import ExperimentConfig, method_name, upgrade_stored
from coevo.results.store import load as load_table
from coevo.rl import checkpoint
from coevo.rl.train import config_hash, train

MARKS = (0.1, 0.25, 0.5, 1.0)


@dataclasses.dataclass(frozen=True)
class Entrant:
    """One config of the bench: its label (the config's name) and the config."""

    label: str
    cfg: ExperimentConfig


def _with_budget(cfg: ExperimentConfig, env_steps: int) -> ExperimentConfig:
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, env_steps=env_steps))


def _finished(folder: Path, cfg: ExperimentConfig) -> bool:
    """Whether ``folder`` holds this config's run at its whole budget; a run of another config there is an error."""
    if not checkpoint.checkpoints(folder):
        return False
    stored = load_config(ExperimentConfig, folder / "config.yaml", migrate=upgrade_stored)
    if config_hash(stored) != config_hash(cfg):
        raise ConfigError(f"coevo bench learn: {folder} holds a run of another config; choose another --out")
    rows = load_table(folder, "training")
    return bool(len(rows)) and rows["iteration"].max() >= cfg.train.total_iterations(cfg.sim.num_envs) - 1


def marks_of(rows: pd.DataFrame, budget: int, marks: tuple[float, ...] = MARKS) -> list[dict[str, float]]:
    """Mean return and length over a window of 5 % of ``budget`` ending at each mark (NaN before a run got there)."""
    out = []
    rows = rows.sort_values("iteration")
    for mark in marks:
        end = mark * budget
        window = rows[(rows["env_steps"] <= end + 1) & (rows["env_steps"] > end - 0.05 * budget)]
        has = window["episodes"] > 0
        out.append(
            {
                "mark": mark,
                "env_steps": int(end),
                "return": float(window["return_mean"][has].mean()) if has.any() else float("nan"),
                "length": float(window["length_mean"][has].mean()) if has.any() else float("nan"),
            }
        )
    return out


def at_wall(rows: pd.DataFrame, wall_s: float, budget: int) -> dict[str, float]:
    """Return and length as :func:`marks_of` gives them at the env steps a run had made by ``wall_s`` seconds.

    Entrants that cost different time per env step compare here at equal wall-clock time, as well as at equal env
    steps: a lever that doubles the update must earn its return per minute too.
    """
    reached = rows["env_steps"][rows["wall_s"] <= wall_s]
    if not len(reached):
        return {"wall_s": float(wall_s), "env_steps": 0, "return": float("nan"), "length": float("nan")}
    steps = int(reached.max())
    mark = marks_of(rows, budget, (min(steps, budget) / budget,))[0]  # the quickest: its R at the budget's mark
    return {"wall_s": float(wall_s), "env_steps": steps, "return": mark["return"], "length": mark["length"]}


def run_learn_bench(
    entrants: list[Entrant], env_steps: int, out: str | Path, stream: TextIO | None = sys.stderr
) -> tuple[dict[str, Any], str]:
    """Train every entrant for ``env_steps`` into ``out/<label>``; return (figures, printable table)."""
    if not entrants:
        raise ConfigError("coevo bench learn: no config to train")
    if env_steps < 1:
        raise ConfigError(f"coevo bench learn: --env-steps must be >= 1, got {env_steps}")
    labels = [e.label for e in entrants]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"coevo bench learn: each config once, got {', '.join(labels)}")
    out = Path(out)
    results, tables = [], []
    for e in entrants:
        cfg = _with_budget(e.cfg, env_steps)
        folder = out / e.label
        if _finished(folder, cfg):
            if stream is not None:
                stream.write(f"[bench learn] {e.label}: finished earlier in {folder}, read\n")
        else:
            resume = bool(checkpoint.checkpoints(folder))
            if stream is not None:
                stream.write(f"[bench learn] {e.label}: {'resuming' if resume else 'training'} in {folder}\n")
            train(cfg, folder, resume=resume, stream=stream)
        rows = load_table(folder, "training")
        tables.append(rows)
        steps = int(rows["env_steps"].max())
        wall = float(rows["wall_s"].max())
        results.append(
            {
                "label": e.label,
                "method": method_name(cfg),
                "seed": cfg.train.seed,
                "config_hash": config_hash(cfg),
                "run_dir": str(folder),
                "env_steps": steps,
                "wall_s": wall,
                "env_steps_per_s": steps / wall if wall else float("nan"),
                "marks": marks_of(rows, env_steps),
                "train": to_dict(cfg)["train"],
            }
        )
    equal_wall = min(r["wall_s"] for r in results)  # the quickest entrant's whole run
    for r, rows in zip(results, tables, strict=True):
        r["at_equal_wall"] = at_wall(rows, equal_wall, env_steps)
    figures = {"env_steps": env_steps, "equal_wall_s": equal_wall, "entrants": results}
    return figures, _table(results, env_steps, equal_wall)


def _table(results: list[dict[str, Any]], budget: int, equal_wall: float) -> str:
    width = max(12, *(len(r["label"]) for r in results))
    head = f"{'config':<{width}}{'seed':>5}" + "".join(f"{'R@' + _steps(m * budget):>10}" for m in MARKS)
    head += f"{'L@end':>8}{'R@' + _minutes(equal_wall):>10}{'steps/s':>9}{'wall':>8}"
    lines = [f"coevo bench learn: {_steps(budget)} env steps each (R: mean training return, L: episode length, "
             "each over the last 5 % of the budget before the mark; R@<minutes>: at the quickest entrant's wall "
             "time)", head]  # fmt: skip
    for r in results:
        line = f"{r['label']:<{width}}{r['seed']:>5}" + "".join(f"{m['return']:>10.1f}" for m in r["marks"])
        line += f"{r['marks'][-1]['length']:>8.1f}{r['at_equal_wall']['return']:>10.1f}"
        line += f"{r['env_steps_per_s']:>9.0f}{_minutes(r['wall_s']):>8}"
        lines.append(line)
    best = max(results, key=lambda r: np.nan_to_num(r["marks"][-1]["return"], nan=-np.inf))
    lines.append(f"best at {_steps(budget)}: {best['label']}")
    return "\n".join(lines)


def _steps(n: float) -> str:
    return f"{n / 1e6:g}M" if n >= 1e6 else f"{n / 1e3:g}k"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f}m"
