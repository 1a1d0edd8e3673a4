"""``coevo bench train``: env steps per second of the training loop beside its ceiling and the naive alternative.

Three rows, measured in one run, interleaved over rounds, each keeping its best round (this VM's speed drifts):

- **VecEnv alone** (the ceiling): our ``MyoLegVecEnv`` stepping random excitations, no learning at all;
- **coevo train**: :func:`coevo.rl.train.train` with the config given (default: the shipped one), everything
  included: design sampling, inference, learning, the training table, checkpoints;
- **naive**: rsl-rl's stock ``OnPolicyRunner`` and PPO over N MyoSuite ``gym.make`` envs stepped one after another
  in a Python loop (what a user writes without coevo), with the same networks, the same samples per iteration and
  the same torch threads. rsl-rl has no SAC: for a SAC config the learner is coevo's SAC on the fixed body (no
  design policy), in the same stock runner over the same loop, so the row measures what the env costs.

The time of each training row is split into stepping (inside ``env.step``), inference (the rest of the rollout)
and learning (the update, PPO's or SAC's gradient steps, and the design policy's).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from coevo.errors import InputError
from coevo.experiment import ExperimentConfig, make_env
from coevo.morphology.triad import MuscleParams
from coevo.results.store import load as load_table
from coevo.rl.algorithm import EXTRA_KEYS
from coevo.rl.runner import Iteration, Runner
from coevo.rl.train import design_space, runner_config, train
from coevo.sim.mirror import Mirror, myoleg_mirror


class GymLoopVecEnv(VecEnv):
    """What a user writes without coevo: N MyoSuite envs (``gym.make``) stepped in a Python loop, as a VecEnv."""

    def __init__(self, terrain: str, num_envs: int, seed: int = 0) -> None:
        import gymnasium as gym
        import myosuite  # noqa: F401  (registers the envs)

        from coevo.sim.terrain import TERRAINS

        self.envs = [gym.make(TERRAINS[terrain]) for _ in range(num_envs)]
        self.num_envs, self.num_actions = num_envs, self.envs[0].action_space.shape[0]
        self.muscle_names = MuscleParams(self.envs[0].unwrapped.model).muscle_names  # a fixed body's space needs them
        self.max_episode_length, self.device, self.cfg = 1000, "cpu", {"terrain": terrain}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long)
        self.step_seconds = 0.0
        self._design = torch.zeros(num_envs, self.num_actions * 3)  # the same network input as coevo's
        self._obs = self._group(np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(self.envs)]))

    def _group(self, obs: np.ndarray) -> TensorDict:
        policy = torch.as_tensor(obs, dtype=torch.float32)
        return TensorDict({"policy": policy, "design": self._design}, batch_size=[self.num_envs])

    @property
    def mirror(self) -> Mirror:
        """The MyoLeg mirror, for SAC's symmetry augmentation (the same observation layout as coevo's env)."""
        return myoleg_mirror()

    def get_observations(self) -> TensorDict:
        """The current observations."""
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step every env in turn; reset those that end."""
        start = time.perf_counter()
        a = actions.numpy()
        obs, rew, done, time_out = [], np.zeros(self.num_envs), np.zeros(self.num_envs, bool), []
        for i, env in enumerate(self.envs):
            o, r, term, trunc, _ = env.step(a[i])
            rew[i], done[i] = r, term or trunc
            time_out.append(trunc and not term)
            if done[i]:
                o, _ = env.reset()
            obs.append(o)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(done)] = 0
        self._obs = self._group(np.stack(obs))
        extras = {"time_outs": torch.as_tensor(time_out), "log": {}}
        self.step_seconds += time.perf_counter() - start
        return self._obs, torch.as_tensor(rew, dtype=torch.float32), torch.as_tensor(done), extras


def _ceiling(cfg: ExperimentConfig, seconds: float) -> dict[str, float]:
    env = make_env(cfg)
    n = env.num_envs
    env.step(torch.rand(n, env.num_actions))
    done, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(torch.rand(n, env.num_actions))
        done += n
    wall = time.perf_counter() - start
    env.close()
    return {"env_steps_per_s": done / wall, "step_s": wall, "inference_s": 0.0, "learn_s": 0.0, "total_s": wall}


def _split(step: float, inference: float, learn: float, total: float, env_steps: int) -> dict[str, float]:
    return {"env_steps_per_s": env_steps / total, "step_s": step, "inference_s": inference, "learn_s": learn,
            "total_s": total}  # fmt: skip


def _coevo_train(cfg: ExperimentConfig, iterations: int, folder: Path) -> dict[str, float]:
    # One warm-up iteration (first-touch allocations, normaliser start), then ``iterations`` measured.
    cfg = _with(cfg, iterations=iterations + 1, checkpoint_every=10**6)
    train(cfg, folder, stream=None)
    table = load_table(folder, "training")
    rows = table.iloc[1:]
    steps = int(rows["env_steps"].iloc[-1] - table["env_steps"].iloc[0])
    return _split(rows.step_s.sum(), rows.inference_s.sum(), rows.learn_s.sum(), rows.iteration_s.sum(), steps)


def _naive(cfg: ExperimentConfig, iterations: int, num_envs: int, folder: Path) -> dict[str, float]:
    per_iteration = cfg.sim.num_envs * cfg.train.steps_per_env
    cfg = _with(cfg, steps_per_env=max(1, per_iteration // num_envs), checkpoint_every=10**6)
    env = GymLoopVecEnv(cfg.terrain, num_envs, cfg.sim.seed)
    if cfg.train.algorithm == "sac":  # coevo's SAC (rsl-rl has none) on the fixed body: no design policy
        rcfg = runner_config(dataclasses.replace(cfg, design=dataclasses.replace(cfg.design, space="fixed")), {})
    else:
        rcfg = runner_config(cfg, {})
        rcfg["algorithm"] = {k: v for k, v in rcfg["algorithm"].items() if k not in EXTRA_KEYS}
        rcfg["algorithm"]["class_name"] = "rsl_rl.algorithms.PPO"  # stock PPO: no design policy
    times: list[tuple[float, float, float, float]] = []
    state = {"last": 0.0, "step": 0.0}

    def record(rec: Iteration) -> None:
        now = time.perf_counter()
        step = env.step_seconds - state["step"]
        times.append((step, rec.collect_s - step, rec.learn_s, now - state["last"]))
        state["last"], state["step"] = now, env.step_seconds

    # coevo's Runner subclass only for its quiet construction and per-iteration callback: the loop and the
    # algorithm are rsl-rl's own.
    runner = Runner(env, rcfg, folder, record)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    learn_threads = cfg.train.learn_threads
    try:
        state["last"], state["step"] = time.perf_counter(), env.step_seconds
        with _threads_in_update(runner, learn_threads):
            runner.learn(iterations + 1)
    finally:
        torch.set_num_threads(threads)
    t = np.array(times[1:]).sum(axis=0)
    return _split(*t, iterations * num_envs * cfg.train.steps_per_env)


@contextlib.contextmanager
def _threads_in_update(runner: Runner, threads: int) -> Any:
    # The same torch threads as coevo's update, so the comparison is about the environment, not thread settings.
    update = runner.alg.update

    def threaded() -> dict[str, float]:
        old = torch.get_num_threads()
        torch.set_num_threads(threads)
        try:
            return update()
        finally:
            torch.set_num_threads(old)

    runner.alg.update = threaded
    try:
        yield
    finally:
        runner.alg.update = update


def _with(cfg: ExperimentConfig, **train: Any) -> ExperimentConfig:
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, **train))


def run_train_bench(
    cfg: ExperimentConfig, iterations: int = 4, rounds: int = 2, naive_envs: int = 16
) -> tuple[dict[str, Any], str]:
    """Measure the three rows (see the module docstring); return (figures, printable table)."""
    if iterations < 1 or rounds < 1 or naive_envs < 1:
        raise InputError("--iterations, --rounds and --naive-envs must be >= 1")
    design_space(cfg)  # basis and space errors before any work
    best: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="coevo-bench-train-") as tmp:
        for r in range(rounds):
            with contextlib.redirect_stdout(io.StringIO()):
                coevo = _coevo_train(cfg, iterations, Path(tmp) / f"coevo-{r}")
            plan = {
                "coevo train": coevo,
                "VecEnv alone": _ceiling(cfg, coevo["total_s"]),
                "naive": _naive(cfg, iterations, naive_envs, Path(tmp) / f"naive-{r}"),
            }
            for name, row in plan.items():
                if row["env_steps_per_s"] > best.get(name, {"env_steps_per_s": 0.0})["env_steps_per_s"]:
                    best[name] = row
                print(f"bench round {r + 1}/{rounds}: {name}: {row['env_steps_per_s']:.0f} env steps/s",
                      file=sys.stderr, flush=True)  # fmt: skip
    ceiling, ours, naive = best["VecEnv alone"], best["coevo train"], best["naive"]
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {platform.processor() or platform.system()}"
    net = "x".join(map(str, cfg.train.network.actor_hidden))
    labels = {
        "VecEnv alone": f"VecEnv alone, random actions ({cfg.sim.num_envs} envs, {cfg.sim.threads} threads)",
        "coevo train": f"coevo train ({cfg.sim.num_envs} envs, actor {net}, incl. learning)",
        "naive": f"naive: stock runner{' + SAC' if cfg.train.algorithm == 'sac' else ''}, {naive_envs} MyoSuite "
        "envs in a loop",
    }
    figures = {
        "machine": machine,
        "terrain": cfg.terrain,
        "algorithm": cfg.train.algorithm,
        "envs": cfg.sim.num_envs,
        "threads": cfg.sim.threads,
        "actor_hidden": list(cfg.train.network.actor_hidden),
        "samples_per_iteration": cfg.sim.num_envs * cfg.train.steps_per_env,
        "iterations": iterations,
        "rounds": rounds,
        "rows": {name: {**row, "label": labels[name]} for name, row in best.items()},
        "ratios": {
            "train_over_vecenv": ours["env_steps_per_s"] / ceiling["env_steps_per_s"],
            "train_over_naive": ours["env_steps_per_s"] / naive["env_steps_per_s"],
        },
    }
    lines = [
        f"coevo bench train — {cfg.terrain}, {machine}, best of {rounds} rounds × {iterations} iterations, "
        f"{figures['samples_per_iteration']} samples per iteration",
        f"{'what':<58}{'env steps/s':>12}{'stepping':>10}{'inference':>10}{'learning':>10}",
    ]
    for name in ("VecEnv alone", "coevo train", "naive"):
        row = best[name]
        total = row["total_s"]
        lines.append(
            f"{labels[name]:<58}{row['env_steps_per_s']:>12.0f}{100 * row['step_s'] / total:>9.0f}%"
            f"{100 * row['inference_s'] / total:>9.0f}%{100 * row['learn_s'] / total:>9.0f}%"
        )
    lines.append(
        f"coevo train / VecEnv alone: {figures['ratios']['train_over_vecenv']:.2f} (target >= 0.75); "
        f"coevo train / naive: {figures['ratios']['train_over_naive']:.2f} (target >= 2.5)"
    )
    return figures, "\n".join(lines)
