"""A sweep worker: one VecEnv and one rsl-rl runner for the whole sweep, fine-tuning and evaluating candidates.

Plain Python (the driver wraps it as a Ray actor): nothing is rebuilt per candidate and no model is pickled; a
candidate arrives as a latent z and the shared controller as numpy arrays. Fine-tuning uses a fixed learning
rate and a fresh optimiser state per candidate, so the candidates of a generation are comparable; evaluation is
:func:`coevo.rl.evaluate.evaluate` on an env kept for it, with the generation's seeds.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time
from typing import Any

import numpy as np
import torch

from coevo.config import from_dict
from coevo.experiment import ExperimentConfig, make_env
from coevo.morphology.spaces import DesignConfig, DesignSpace
from coevo.rl.evaluate import Controller, evaluate
from coevo.rl.runner import Runner
from coevo.rl.train import runner_config
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

Weights = dict[str, dict[str, np.ndarray]]


def to_numpy(actor: torch.nn.Module, critic: torch.nn.Module) -> Weights:
    """Actor and critic state (normalisers included) as numpy arrays: cheap to ``ray.put``."""
    return {name: {k: v.detach().cpu().numpy().copy() for k, v in m.state_dict().items()}
            for name, m in (("actor", actor), ("critic", critic))}  # fmt: skip


def to_tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """One network's numpy arrays as a state dict (copies: arrays from Ray's object store are read-only)."""
    return {k: torch.as_tensor(np.array(v)) for k, v in arrays.items()}


def load_numpy(actor: torch.nn.Module, critic: torch.nn.Module, weights: Weights) -> None:
    """Inverse of :func:`to_numpy`."""
    for name, m in (("actor", actor), ("critic", critic)):
        m.load_state_dict(to_tensors(weights[name]))


class CandidateWorker:
    """Fine-tunes the shared controller on one candidate body after another (see the module docstring)."""

    def __init__(self, cfg: dict[str, Any], worker_id: int, space: DesignSpace) -> None:
        os.environ.pop("WORLD_SIZE", None)  # else rsl-rl turns on multi-GPU mode
        base = from_dict(ExperimentConfig, cfg)
        sw = base.sweep
        threads = sw.worker_cpus
        torch.set_num_threads(threads)
        ppo = dataclasses.replace(base.train.ppo, learning_rate=sw.finetune_lr, schedule="fixed")
        self.cfg = dataclasses.replace(
            base,
            sim=dataclasses.replace(base.sim, num_envs=sw.worker_envs, threads=threads),
            train=dataclasses.replace(base.train, learn_threads=threads, ppo=ppo),
        )
        self.space = space  # from the driver: a worker's node needs no basis file
        self.worker_id = worker_id
        self.node = _node_id()
        self.env = make_env(self.cfg)
        # The body is fixed per candidate, so the runner's algorithm carries no design policy.
        fixed = dataclasses.replace(self.cfg, design=DesignConfig(space="fixed"))
        self.runner = Runner(self.env, runner_config(fixed, {}), None, lambda _: None)
        self.eval_env = MyoLegVecEnv(base.terrain, SimConfig(num_envs=sw.eval_episodes, threads=threads), base.task)
        self.controller = Controller(self.runner.alg.actor, base, self.space, None, "shared", 0)

    def evaluate_candidate(self, weights: Weights, z: np.ndarray, eval_seed: int, seed: int) -> dict[str, Any]:
        """Load the shared weights, evaluate, fine-tune on the body of ``z``, evaluate again; return the figures.

        ``seed`` fixes the fine-tuning's noise and terrains, so a retried candidate repeats itself.
        """
        start = time.perf_counter()
        torch.manual_seed(seed)
        self.env.reseed(seed)
        alg = self.runner.alg
        load_numpy(alg.actor, alg.critic, weights)
        alg.optimizer.state.clear()
        alg.learning_rate = self.cfg.sweep.finetune_lr
        for group in alg.optimizer.param_groups:
            group["lr"] = alg.learning_rate
        decoded = self.space.decode(np.asarray(z, dtype=float))
        sw = self.cfg.sweep
        before = evaluate(
            self.controller, decoded.triads, self.cfg.terrain, sw.eval_episodes, eval_seed, env=self.eval_env
        )
        diverged0, steps = self.env.diverged_total, 0
        if sw.finetune_iterations:
            self.env.set_designs(decoded.triads, now=True)
            alg.train_mode()
            self.runner.learn(sw.finetune_iterations)
            steps += sw.finetune_iterations * self.env.num_envs * self.cfg.train.steps_per_env
        after = evaluate(
            self.controller, decoded.triads, self.cfg.terrain, sw.eval_episodes, eval_seed, env=self.eval_env
        )
        steps += int(sum(e["length"] for e in before["per_episode"] + after["per_episode"]))
        diverged = self.env.diverged_total - diverged0 + before["diverged"] + after["diverged"]
        return {
            "fitness": after["return_mean"],
            "return_before": before["return_mean"],
            "return_std": after["return_std"],
            "length_mean": after["length_mean"],
            "fell_fraction": after["fell_fraction"],
            "gait": after["gait"],
            "diverged": int(diverged),
            "clip_l1": float(decoded.clip_l1),
            "triads": decoded.triads[self.space.groups.representatives],
            "env_steps": steps,
            "wall_s": time.perf_counter() - start,
            "node": self.node,
            "worker": self.worker_id,
            "weights": to_numpy(alg.actor, alg.critic),
        }

    def pid(self) -> int:
        """The worker's process id (tests kill it)."""
        return os.getpid()


def _node_id() -> str:
    try:
        import ray

        if ray.is_initialized():
            return ray.get_runtime_context().get_node_id()
    except ImportError:  # pragma: no cover - ray is a dependency
        pass
    return socket.gethostname()
