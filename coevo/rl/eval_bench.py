"""``coevo bench eval``: env steps per second of ``coevo eval`` under each policy, beside MyoSuite's env, in one run.

One controller on its own body (a shipped one by default), E episodes from the same seed, every row run once per
round and keeping its best round (this VM's speed drifts):

- **coevo eval**, ``--policy mean``, ``expected`` and ``sampled``: :func:`coevo.rl.evaluate.evaluate`, its E
  episodes stepped as one batch of E envs (what ``coevo eval`` and a sweep worker run);
- **MyoSuite's env**, ``--in-myosuite`` (mean): :func:`coevo.rl.evaluate.evaluate_in_myosuite`, the same episodes
  in ``gym.make`` envs one after another (what a user writes without coevo).

Episodes end when they fall, so the policies run different numbers of steps: the figure is env steps (control
steps of 10 physics steps) per wall-clock second, gait metrics and the return included, and each row over the
mean's.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from typing import Any

import torch

from coevo.errors import InputError
from coevo.rl.evaluate import evaluate, evaluate_in_myosuite, load_controller


def _timed(run: Callable[[], dict[str, Any]]) -> dict[str, float]:
    start = time.perf_counter()
    out = run()
    wall = time.perf_counter() - start
    steps = out["env_steps"]
    return {"env_steps_per_s": steps / wall, "env_steps": steps, "wall_s": wall, "return_mean": out["return_mean"]}


def run_eval_bench(controller: str = "sde", episodes: int = 8, rounds: int = 2) -> tuple[dict[str, Any], str]:
    """Time ``coevo eval``'s policies and MyoSuite's env on ``controller``'s own body; figures and a table."""
    if episodes < 1 or rounds < 1:
        raise InputError(f"--episodes and --rounds must be >= 1, got {episodes} and {rounds}")
    ctl = load_controller(controller)
    triads = ctl.space.decode(ctl.default_z()).triads
    terrain = ctl.cfg.terrain
    torch.set_num_threads(1)  # as a sweep worker evaluates: one CPU
    rows: dict[str, Callable[[], dict[str, Any]]] = {
        f"coevo eval --policy {p}": (lambda p=p: evaluate(ctl, triads, terrain, episodes, 0, policy=p))
        for p in ("mean", "expected", "sampled")
    }
    rows["MyoSuite's env (--in-myosuite, mean)"] = lambda: evaluate_in_myosuite(ctl, triads, terrain, episodes, 0)
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        for name, run in rows.items():
            got = _timed(run)
            if name not in best or got["env_steps_per_s"] > best[name]["env_steps_per_s"]:
                best[name] = got
    base = best["coevo eval --policy mean"]["env_steps_per_s"]
    machine = f"{platform.machine()}, {os.cpu_count()} cores"
    figures = {"machine": machine, "controller": ctl.path, "terrain": terrain, "episodes": episodes,
               "rows": best, "over_mean": {k: v["env_steps_per_s"] / base for k, v in best.items()}}  # fmt: skip
    lines = [
        f"bench eval ({machine}): {ctl.path} on its own body, {terrain}, {episodes} episodes, best of {rounds}",
        f"{'what':<40}{'env steps/s':>12}{'× mean':>8}{'env steps':>11}{'return':>10}",
    ]
    lines += [f"{k:<40}{v['env_steps_per_s']:>12.0f}{v['env_steps_per_s'] / base:>8.2f}{v['env_steps']:>11.0f}"
              f"{v['return_mean']:>10.1f}" for k, v in best.items()]  # fmt: skip
    return figures, "\n".join(lines)
