"""``coevo bench sim``: physics steps per second of raw ``mj_step``, MyoSuite's env and our VecEnv, in one run.

All runs use random excitations held for a control step (10 physics steps) and reset fallen bodies to
MyoSuite's initial keyframe, so all of them see the same kind of states (falling bodies with contacts).
Raw ``mj_step``, our VecEnv and ``mujoco.batch`` simulate the same random in-box bodies (a body's parameters
change the cost of a step by a few per cent); MyoSuite's env has its own, unmodified body.
"""

from __future__ import annotations

import copy
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import mujoco
import numpy as np
import torch

from coevo.errors import InputError
from coevo.morphology.triad import LOWER, UPPER, MuscleParams
from coevo.sim.myoleg import load_model
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import TERRAINS, apply_terrain, check_terrain, parse_terrain, terrain_spec
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig


class Rate(NamedTuple):
    """Physics steps per wall-clock second and per CPU second of this process (all its threads)."""

    wall: float
    cpu: float


def _timed(step: Callable[[], int], seconds: float) -> Rate:
    """Run ``step`` (returning physics steps done) for ``seconds`` after a short warm-up.

    Steps per CPU second (all threads of the process together) is the per-core rate: with several threads it
    shows what each core delivers, where the wall-clock rate shows the total.
    """
    warm = time.perf_counter() + min(0.3, seconds / 5)
    while time.perf_counter() < warm:
        step()
    done, start, cpu = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        done += step()
    return Rate(done / (time.perf_counter() - start), done / max(time.process_time() - cpu, 1e-9))


def random_designs(num_envs: int, n_muscles: int, seed: int = 0) -> np.ndarray:
    """The bodies every benchmark row simulates: a uniform random design in the box per env."""
    return np.random.default_rng(seed).uniform(LOWER, UPPER, size=(num_envs, n_muscles, 3))


def bench_raw(terrain: str, seconds: float, threads: int = 1, num_envs: int = 16, frame_skip: int = 10) -> Rate:
    """Raw ``mj_step`` over the same random bodies, split over ``threads``: the physical limit of that many cores."""
    cfg = TaskConfig()
    key = cfg.reset_keyframe
    base = load_model()
    params = MuscleParams(base)
    sims = []
    for i, triads in enumerate(random_designs(num_envs, base.nu)):
        model = copy.copy(base)
        params.apply(model, triads)
        apply_terrain(model, terrain, np.random.default_rng(i))
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, key)
        sims.append((model, data, np.random.default_rng(i)))
    chunks = [sims[c[0] : c[-1] + 1] for c in np.array_split(np.arange(num_envs), threads) if len(c)]

    def advance(chunk: list[tuple[mujoco.MjModel, mujoco.MjData, np.random.Generator]]) -> None:
        for model, data, rng in chunk:
            data.ctrl[:] = rng.uniform(0, 1, model.nu)
            mujoco.mj_step(model, data, frame_skip)
            # The VecEnv's termination (COM height, root tilt), so both spend their time in the same states.
            quat = data.qpos[3:7]
            if data.subtree_com[0, 2] < cfg.min_height or abs(1 - 2 * (quat[2] ** 2 + quat[3] ** 2)) > cfg.max_rot:
                mujoco.mj_resetDataKeyframe(model, data, key)

    if len(chunks) == 1:
        return _timed(lambda: advance(chunks[0]) or num_envs * frame_skip, seconds)
    with ThreadPoolExecutor(len(chunks)) as pool:
        return _timed(lambda: len(list(pool.map(advance, chunks))) and num_envs * frame_skip, seconds)


def bench_myosuite(terrain: str, seconds: float) -> Rate:
    """MyoSuite's own ``env.step`` (gym.make, with its wrappers)."""
    import gymnasium as gym
    import myosuite  # noqa: F401  (registers the envs)

    env = gym.make(TERRAINS[terrain])
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    frame_skip = env.unwrapped.frame_skip if hasattr(env.unwrapped, "frame_skip") else 10

    def step() -> int:
        _, _, term, trunc, _ = env.step(rng.uniform(0, 1, 80).astype(np.float32))
        if term or trunc:
            env.reset()
        return frame_skip

    rate = _timed(step, seconds)
    env.close()
    return rate


def bench_vecenv(terrain: str, num_envs: int, threads: int, seconds: float) -> Rate:
    """Our VecEnv with a random design per env, random actions, observations and rewards included."""
    env = MyoLegVecEnv(terrain, SimConfig(num_envs=num_envs, threads=threads))
    env.set_designs(random_designs(num_envs, env.num_actions), now=True)
    frame_skip = env.task_cfg.frame_skip

    def step() -> int:
        env.step(torch.rand(num_envs, env.num_actions))
        return num_envs * frame_skip

    rate = _timed(step, seconds)
    env.close()
    return rate


def bench_mujoco_batch(terrain: str, num_envs: int, threads: int, seconds: float) -> Rate:
    """The candidate we did not choose: ``mujoco.batch.Batch`` with per-sim parameter rows (physics only)."""
    from mujoco import batch as mjbatch

    model = load_model()
    rng = np.random.default_rng(0)
    apply_terrain(model, terrain, rng)
    b = mjbatch.Batch(model, nsim=num_envs, nthread=threads)
    gain, bias = MuscleParams(model).rows(random_designs(num_envs, model.nu))
    b.expand("actuator_gainprm")[:] = gain
    b.expand("actuator_biasprm")[:] = bias
    key = TaskConfig().reset_keyframe
    b.reset(keyframe=key)
    ctrl, qpos = b.bind("ctrl"), b.bind("qpos")

    def step() -> int:
        ctrl[:] = rng.uniform(0, 1, (num_envs, model.nu))
        b.step(nstep=10, stage=mujoco.mjtStage.mjSTAGE_VEL)
        fallen = np.flatnonzero(qpos[:, 2] < 0.9)  # root height, close to the COM criterion
        if len(fallen):
            b.reset(ids=fallen, keyframe=key)
        return num_envs * 10

    return _timed(step, seconds)


def run_sim_bench(
    envs: Sequence[int] = (1, 16, 64),
    threads: Sequence[int] = (1, 2),
    seconds: float = 2.0,
    task: str = "walk",
    rounds: int = 3,
    mix: str = "walk:1+rough:1+hilly:1+stair:1",
) -> tuple[dict, str]:
    """Measure every row, return (figures, printable table).

    Every row is measured ``rounds`` times, interleaved, and keeps its best: the run least disturbed by whatever
    else the machine is doing. The mixed-terrain rows run the VecEnv (16 envs, the most threads) on each terrain of
    ``mix`` alone and on the mix itself (its terrain observation group on), for the cost of mixing against the
    slowest of its terrains.
    """
    check_terrain(task)
    mix_parts = list(parse_terrain(mix))
    if any(n < 1 for n in envs) or any(t < 1 for t in threads) or seconds <= 0 or rounds < 1:
        raise InputError("--envs, --threads and --rounds must be >= 1 and --seconds > 0")
    torch.set_num_threads(1)
    plan: list[tuple[str, int, int, Callable[[], Rate]]] = [
        *[("raw mj_step (same bodies)", 16, t, lambda t=t: bench_raw(task, seconds, t)) for t in threads],
        ("MyoSuite env.step", 1, 1, lambda: bench_myosuite(task, seconds)),
        *[("coevo VecEnv", n, t, lambda n=n, t=t: bench_vecenv(task, n, t, seconds)) for n in envs for t in threads],
        *[
            ("mujoco.batch.Batch (physics only)", 16, t, lambda t=t: bench_mujoco_batch(task, 16, t, seconds))
            for t in threads
        ],
        *[
            (f"coevo VecEnv on {k}", 16, max(threads), lambda k=k: bench_vecenv(k, 16, max(threads), seconds))
            for k in (mix_parts if len(mix_parts) > 1 else [])
        ],  # fmt: skip
        *(
            [("coevo VecEnv on the mix", 16, max(threads), lambda: bench_vecenv(mix, 16, max(threads), seconds))]
            if len(mix_parts) > 1
            else []
        ),  # fmt: skip
    ]
    best: dict[tuple[str, int, int], Rate] = {}
    for r in range(rounds):
        for what, n, t, run in plan:
            rate = run()
            old = best.get((what, n, t), Rate(0.0, 0.0))
            best[(what, n, t)] = Rate(max(rate.wall, old.wall), max(rate.cpu, old.cpu))
            print(
                f"bench round {r + 1}/{rounds}: {what}, {n} envs, {t} threads: {rate.wall:.0f} physics steps/s, "
                f"{rate.cpu:.0f} per CPU second",
                file=sys.stderr,
                flush=True,
            )
    rows = [(what, n, t, best[(what, n, t)]) for what, n, t, _ in plan]
    raws = {t: best[("raw mj_step (same bodies)", 16, t)] for t in threads}
    raw = raws[min(threads)]
    myo = best[("MyoSuite env.step", 1, 1)]
    ours = {(n, t): best[("coevo VecEnv", n, t)] for n in envs for t in threads}
    t1, t2 = min(threads), max(threads)
    # The targets' ratios, for every batch size N (keys of the JSON are N as strings).
    ratios = {
        str(n): {
            "vecenv_1thread_over_raw": ours[(n, t1)].wall / raw.wall,
            "vecenv_per_cpu_over_raw": ours[(n, t2)].cpu / raw.cpu,
            "vecenv_over_raw_same_threads": ours[(n, t2)].wall / raws[t2].wall,
            "vecenv_1thread_over_myosuite": ours[(n, t1)].wall / myo.wall,
            "vecenv_over_myosuite": ours[(n, t2)].wall / myo.wall,
            "vecenv_threads_speedup": ours[(n, t2)].wall / ours[(n, t1)].wall,
        }
        for n in envs
    }
    mixing = None
    if len(mix_parts) > 1:
        alone = {k: best[(f"coevo VecEnv on {k}", 16, max(threads))].wall for k in mix_parts}
        slowest = min(alone, key=alone.get)
        mixed = best[("coevo VecEnv on the mix", 16, max(threads))].wall
        mixing = {"mix": terrain_spec(mix), "slowest": slowest, "mix_over_slowest": mixed / alone[slowest]}
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}"
    figures = {
        "mixing": mixing,
        "task": task,
        "machine": machine,
        "seconds": seconds,
        "rounds": rounds,
        "rows": [
            {"what": w, "envs": n, "threads": t, "physics_steps_per_s": r.wall, "physics_steps_per_cpu_s": r.cpu}
            for w, n, t, r in rows
        ],
        "ratios": ratios,
    }
    lines = [
        f"coevo bench sim — task {task}, {machine}, best of {rounds} × {seconds:g} s per row, physics steps",
        f"{'what':<38}{'envs':>6}{'threads':>9}{'per s':>10}{'× raw':>7}{'per CPU s':>11}{'× raw':>7}",
    ]
    lines += [
        f"{w:<38}{n:>6}{t:>9}{r.wall:>10.0f}{r.wall / raw.wall:>7.2f}{r.cpu:>11.0f}{r.cpu / raw.cpu:>7.2f}"
        for w, n, t, r in rows
    ]
    lines.append(
        f"VecEnv ratios: {t1} thread / raw; per CPU s at {t2} threads / raw; {t2} threads / raw at {t2}; "
        f"/ MyoSuite at {t1} and {t2} threads; {t1}→{t2} threads"
    )
    for n, r in ratios.items():
        lines.append(
            f"  N={n:>3}: {r['vecenv_1thread_over_raw']:.2f}; {r['vecenv_per_cpu_over_raw']:.2f}; "
            f"{r['vecenv_over_raw_same_threads']:.2f}; {r['vecenv_1thread_over_myosuite']:.2f} and "
            f"{r['vecenv_over_myosuite']:.2f}; ×{r['vecenv_threads_speedup']:.2f}"
        )
    if mixing is not None:
        lines.append(
            f"mixed terrains ({mixing['mix']}): {mixing['mix_over_slowest']:.3f} × the slowest alone "
            f"({mixing['slowest']}), 16 envs, {max(threads)} threads"
        )
    return figures, "\n".join(lines)
