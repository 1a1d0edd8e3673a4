"""``coevo bench sweep``: what the sweep service costs beyond its candidates, and how it scales over workers.

In one run: raw ``mj_step`` on 1 and 2 threads (the machine's own 1 → 2 scaling, the ceiling), and the same small
local sweep with 1 and with 2 workers (random starting weights, no pretraining; its first generation, which waits
for the actors to build, is a warm-up). Reported per sweep: candidates per hour, and the dispatch overhead — the
share of the workers' time not spent inside candidates (putting weights, dispatch, collection, the driver's
writes, waiting for the generation's slowest candidate) — and the scaling efficiency: the 2-worker speed-up over
raw ``mj_step``'s 2-thread speed-up. Then the size and ``ray.put`` time of the shared controller each generation
broadcasts, with and without Adam's moments (``sweep.finetune_optimizer: carried``).
"""

from __future__ import annotations

import dataclasses
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

from coevo.errors import InputError
from coevo.experiment import ExperimentConfig
from coevo.results.store import load as load_table
from coevo.search.driver import sweep
from coevo.sim.bench import bench_raw


def _measure(cfg: ExperimentConfig, workers: int, folder: Path) -> dict[str, float]:
    sw = dataclasses.replace(cfg.sweep, workers=workers, worker_cpus=1, pretrain_iterations=0, controller=None)
    sweep(dataclasses.replace(cfg, sweep=sw), folder)
    gens = load_table(folder, "generations").sort_values("generation")
    cand = load_table(folder, "candidates")
    measured = cand[cand.generation >= 1]
    wall = float(gens.wall_s.iloc[-1] - gens.wall_s.iloc[0])  # generations 1.. (generation 0 is the warm-up)
    busy = float(measured.wall_s.sum())
    return {
        "workers": workers,
        "candidates": len(measured),
        "wall_s": wall,
        "candidate_s": busy / len(measured),
        "candidates_per_hour": 3600 * len(measured) / wall,
        "overhead_fraction": max(0.0, 1 - busy / (workers * wall)),
    }


def broadcast_cost(cfg: ExperimentConfig, repeats: int = 20) -> dict[str, dict[str, float]]:
    """Size and ``ray.put`` time of the shared controller a generation broadcasts, without and with Adam's moments.

    The controller is the config's networks after one optimiser step (so the moments exist); Ray must be running.
    """
    import pickle
    import time

    import ray
    import torch

    from coevo.rl.evaluate import build_models
    from coevo.search.worker import moments, to_numpy

    actor, critic = build_models(cfg)
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=1e-4)
    sum(p.sum() for p in [*actor.parameters(), *critic.parameters()]).backward()
    opt.step()
    plain = to_numpy(actor, critic)
    out = {}
    for name, weights in (("fresh", plain), ("carried", {**plain, "optimizer": moments(opt.state_dict())})):
        start = time.perf_counter()
        for _ in range(repeats):
            ray.put(weights)
        out[name] = {"mb": len(pickle.dumps(weights)) / 1e6, "put_ms": 1000 * (time.perf_counter() - start) / repeats}
    return out


def run_sweep_bench(cfg: ExperimentConfig, generations: int = 3, seconds: float = 2.0) -> tuple[dict[str, Any], str]:
    """Measure (see the module docstring); return (figures, printable table)."""
    if generations < 2:
        raise InputError("--generations must be >= 2 (the first is a warm-up)")
    cfg = dataclasses.replace(cfg, sweep=dataclasses.replace(cfg.sweep, generations=generations, env_steps=None))
    raw = {t: bench_raw(cfg.terrain, seconds, t).wall for t in (1, 2)}
    rows = []
    with tempfile.TemporaryDirectory(prefix="coevo-bench-sweep-") as tmp:
        for w in (1, 2):
            rows.append(_measure(cfg, w, Path(tmp) / f"w{w}"))
            print(f"bench sweep: {w} worker(s): {rows[-1]['candidates_per_hour']:.0f} candidates/h", file=sys.stderr)
        from coevo.search import cluster

        cluster.start(None, 1)
        try:
            put = broadcast_cost(cfg)
        finally:
            cluster.stop()
    ceiling = raw[2] / raw[1]
    speedup = rows[1]["candidates_per_hour"] / rows[0]["candidates_per_hour"]
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}"
    figures = {
        "machine": machine,
        "population": cfg.sweep.population,
        "generations_measured": generations - 1,
        "raw_mj_step_per_s": {"1": raw[1], "2": raw[2]},
        "raw_scaling": ceiling,
        "sweeps": rows,
        "worker_speedup": speedup,
        "scaling_efficiency": speedup / ceiling,
        "broadcast": put,
    }
    lines = [
        f"coevo bench sweep — {cfg.terrain}, {machine}, population {cfg.sweep.population}, "
        f"{generations - 1} measured generations, {cfg.sweep.finetune_iterations} fine-tuning iterations per candidate",
        f"raw mj_step: {raw[1]:.0f} (1 thread), {raw[2]:.0f} (2 threads) physics steps/s: ×{ceiling:.2f}",
        f"{'workers':>8}{'candidates':>12}{'s each':>9}{'per hour':>10}{'overhead':>10}",
    ]
    lines += [
        f"{r['workers']:>8}{r['candidates']:>12}{r['candidate_s']:>9.2f}{r['candidates_per_hour']:>10.0f}"
        f"{100 * r['overhead_fraction']:>9.1f}%"
        for r in rows
    ]
    lines.append(
        f"2 workers / 1 worker: ×{speedup:.2f}; scaling efficiency (over raw's ×{ceiling:.2f}): {speedup / ceiling:.2f}"
    )
    lines += [
        f"broadcast per generation, {k} optimiser: {v['mb']:.2f} MB, ray.put {v['put_ms']:.1f} ms"
        for k, v in put.items()
    ]
    return figures, "\n".join(lines)


def run_study_bench(cfg: ExperimentConfig, runs: int = 2, iterations: int = 40, seconds: float = 2.0
                    ) -> tuple[dict[str, Any], str]:  # fmt: skip
    """``coevo bench study``: the same small training runs by hand one after another, then through ``coevo study``.

    In one sitting: raw ``mj_step`` on 1 and 2 threads (the machine's 1 → 2 ceiling); ``runs`` training runs of
    ``iterations`` each (one sim thread, seeds 0, 1, …) as a study on a local Ray of as many CPUs as runs; the same
    runs by :func:`coevo.rl.train.train` in sequence. Reported: the study's speed-up over the sequence, beside the
    ceiling; the scheduling overhead, i.e. the study's wall time beyond its longest run (task start, imports,
    the driver's books) as a share of the mean run time; and Ray's start, paid once per study.
    """
    import time

    from coevo.rl.train import train
    from coevo.search import cluster
    from coevo.search.study import Study, StudyRun, run_study

    if runs < 1 or iterations < 1:
        raise InputError("--runs and --run-iterations must be >= 1")
    cfgs = [
        dataclasses.replace(
            cfg,
            sim=dataclasses.replace(cfg.sim, threads=1),
            train=dataclasses.replace(
                cfg.train,
                iterations=iterations,
                env_steps=None,
                learn_threads=1,
                seed=i,
                checkpoint_every=max(iterations, 1),
            ),
        )  # fmt: skip
        for i in range(runs)
    ]
    raw = {t: bench_raw(cfg.terrain, seconds, t).wall for t in (1, 2)}
    with tempfile.TemporaryDirectory(prefix="coevo-bench-study-") as tmp:
        # The study first: Ray's processes are forked from this one, which a few in-process training runs later
        # maps so much memory that the fork can fail with ENOMEM on a machine without swap.
        t0 = time.perf_counter()
        cluster.start(None, num_cpus=runs)
        ray_start = time.perf_counter() - t0
        study = Study("bench", 1, tuple(StudyRun(f"run{i}", "bench", {"train.seed": i}, "train", c)
                                        for i, c in enumerate(cfgs)), "")  # fmt: skip
        try:
            t0 = time.perf_counter()
            run_study(study, Path(tmp) / "study")
            studied = time.perf_counter() - t0
        finally:
            cluster.stop()
        tasks = load_table(Path(tmp) / "study", "runs")["wall_s"].tolist()
        print(f"bench study: {runs} runs as a study: {studied:.1f} s", file=sys.stderr)
        start = time.perf_counter()
        by_hand = []
        for i, c in enumerate(cfgs):
            t0 = time.perf_counter()
            train(c, Path(tmp) / "by-hand" / f"run{i}")
            by_hand.append(time.perf_counter() - t0)
            print(f"bench study: run {i + 1}/{runs} by hand: {by_hand[-1]:.1f} s", file=sys.stderr)
        sequence = time.perf_counter() - start
    ceiling = raw[2] / raw[1]
    overhead = studied - max(tasks)
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}"
    figures = {
        "machine": machine,
        "runs": runs,
        "iterations": iterations,
        "env_steps_per_run": iterations * cfg.sim.num_envs * cfg.train.steps_per_env,
        "raw_mj_step_per_s": {"1": raw[1], "2": raw[2]},
        "raw_scaling": ceiling,
        "by_hand_s": by_hand,
        "sequence_s": sequence,
        "ray_start_s": ray_start,
        "study_s": studied,
        "task_s": tasks,
        "speedup": sequence / studied,
        "speedup_with_ray_start": sequence / (studied + ray_start),
        "overhead_s": overhead,
        "overhead_fraction": overhead / (sum(tasks) / len(tasks)),
    }
    lines = [
        f"coevo bench study — {runs} training runs of {iterations} iterations ({figures['env_steps_per_run']:,} env "
        f"steps, 1 sim thread each), {machine}",
        f"raw mj_step: {raw[1]:.0f} (1 thread), {raw[2]:.0f} (2 threads) physics steps/s: ×{ceiling:.2f}",
        f"by hand, one after another: {sequence:.1f} s ({', '.join(f'{t:.1f}' for t in by_hand)})",
        f"coevo study ({runs} CPUs): {studied:.1f} s, runs {', '.join(f'{t:.1f}' for t in tasks)} s inside their tasks;"
        f" Ray's start {ray_start:.1f} s once",
        f"speed-up ×{figures['speedup']:.2f} (×{figures['speedup_with_ray_start']:.2f} with Ray's start), beside raw "
        f"mj_step's ×{ceiling:.2f}",
        f"scheduling overhead: {overhead:.1f} s beyond the longest run = {100 * figures['overhead_fraction']:.1f} % of"
        " a run's time (a fixed cost per run: its share falls as runs grow)",
    ]
    return figures, "\n".join(lines)
