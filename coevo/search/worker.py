"""A sweep worker: one VecEnv and one rsl-rl runner for the whole sweep, fine-tuning and evaluating candidates.

Plain Python (the driver wraps it as a Ray actor): nothing is rebuilt per candidate and no model is pickled; a
candidate arrives as a latent z and the shared controller as numpy arrays (with its Adam moments when
``sweep.finetune_optimizer`` is ``carried``). Every candidate of a generation starts from the same weights, optimiser
state and learning rate, so they stay comparable. The fine-tuning levers (README, "Sweep: the inner loop"): a
learning rate (``finetune_lr``) with an optional linear warm-up, critic-only iterations first, the exploration
noise frozen, a KL-adapted step. Evaluation is :func:`coevo.rl.evaluate.evaluate` on an env kept for it, with the
generation's seeds.
"""

from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
from typing import Any

import numpy as np
import torch

from coevo.config import ConfigError, from_dict
from coevo.experiment import ExperimentConfig, eval_episodes, make_env
from coevo.morphology.spaces import DesignConfig, DesignSpace
from coevo.rl.evaluate import Controller, evaluate
from coevo.rl.runner import Runner
from coevo.rl.train import host_platform, runner_config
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
    """Inverse of :func:`to_numpy` (an ``optimizer`` entry, if any, is for :func:`load_moments`)."""
    for name, m in (("actor", actor), ("critic", critic)):
        m.load_state_dict(to_tensors(weights[name]))


def moments(state_dict: dict[str, Any]) -> dict[str, np.ndarray]:
    """An Adam state dict's per-parameter state as flat numpy arrays: ``exp_avg.<i>``, ``exp_avg_sq.<i>``, ``step.<i>``.

    An optimiser's own state dict, or the one a coevo checkpoint saved (empty when it has none). Flat and named
    like a state dict, so the sweep's update rules mix moments exactly as they mix weights.
    """
    return {f"{key}.{i}": torch.as_tensor(v).detach().cpu().numpy().copy()
            for i, state in state_dict.get("state", {}).items() for key, v in state.items()}  # fmt: skip


def load_moments(optimizer: torch.optim.Optimizer, arrays: dict[str, np.ndarray] | None) -> None:
    """Inverse of :func:`moments`; None or empty: a fresh optimiser state."""
    optimizer.state.clear()
    if not arrays:
        return
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in arrays.items():
        key, index = name.rsplit(".", 1)
        state.setdefault(int(index), {})[key] = torch.as_tensor(np.array(value))
    sd = optimizer.state_dict()
    sd["state"] = state
    optimizer.load_state_dict(sd)


#: The figures of an evaluation not run (``evaluate_candidate(..., before=False)``).
_NOT_MEASURED = {"return_mean": math.nan, "env_steps": 0, "diverged": 0}


def fine_tunes_sac(algorithm: str, iterations: int) -> bool:
    """Whether ``iterations`` of the inner loop's fine-tuning, which is PPO's, would train a SAC controller."""
    return algorithm == "sac" and iterations > 0


def check_finetuning(cfg: ExperimentConfig) -> None:
    """Refuse fine-tuning a SAC controller: the inner loop is PPO's (a SAC controller is evaluated as it is)."""
    if fine_tunes_sac(cfg.train.algorithm, cfg.sweep.finetune_iterations):
        raise ConfigError(
            f"config key 'sweep.finetune_iterations': the sweep fine-tunes with PPO, and this controller is SAC's "
            f"(train.algorithm sac): set it to 0 to evaluate the controller as it is, got "
            f"{cfg.sweep.finetune_iterations}"
        )


class CandidateWorker:
    """Fine-tunes the shared controller on one candidate body after another (see the module docstring)."""

    def __init__(self, cfg: dict[str, Any], worker_id: int, space: DesignSpace) -> None:
        os.environ.pop("WORLD_SIZE", None)  # else rsl-rl turns on multi-GPU mode
        base = from_dict(ExperimentConfig, cfg)
        check_finetuning(base)
        sw = base.sweep
        threads = sw.worker_cpus
        torch.set_num_threads(threads)
        kl = sw.finetune_kl is not None
        ppo = dataclasses.replace(base.train.ppo, learning_rate=sw.finetune_lr, schedule="adaptive" if kl else "fixed",
                                  desired_kl=sw.finetune_kl if kl else base.train.ppo.desired_kl)  # fmt: skip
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
        self.episodes = eval_episodes(base)
        self.eval_env = MyoLegVecEnv(base.terrain, SimConfig(num_envs=self.episodes, threads=threads), base.task)
        self.controller = Controller(self.runner.alg.actor, base, self.space, None, "shared", 0)

    def evaluate_candidate(
        self, weights: Weights, z: np.ndarray, eval_seed: int, seed: int, before: bool = True
    ) -> dict[str, Any]:
        """Load the shared weights, evaluate, fine-tune on the body of ``z``, evaluate again; return the figures.

        ``seed`` fixes the fine-tuning's noise and terrains, so a retried candidate repeats itself. ``before=False``
        skips the first evaluation (``return_before`` is NaN): an evaluation leaves torch's generator as it found
        it (a sampled one forks it), so the fine-tuning and the figures after it are the same either way. Without
        fine-tuning (``sweep.finetune_iterations`` 0) the fitness is the evaluation before, run once.
        """
        start = time.perf_counter()
        torch.manual_seed(seed)
        self.env.reseed(seed)
        alg = self.runner.alg
        sw = self.cfg.sweep
        load_numpy(alg.actor, alg.critic, weights)
        load_moments(alg.optimizer, weights.get("optimizer") if sw.finetune_optimizer == "carried" else None)
        decoded = self.space.decode(np.asarray(z, dtype=float))
        start_figures = self._evaluate(decoded.triads, eval_seed) if before else _NOT_MEASURED
        diverged0, steps = self.env.diverged_total, 0
        if sw.finetune_iterations:
            self.env.set_designs(decoded.triads, now=True)
            steps += self._finetune()
        # No fine-tuning: the same weights, seeds and episodes would run the evaluation before again.
        evaluations = [start_figures]
        if not before or sw.finetune_iterations:
            evaluations.append(self._evaluate(decoded.triads, eval_seed))
        after = evaluations[-1]
        steps += sum(e["env_steps"] for e in evaluations)
        diverged = self.env.diverged_total - diverged0 + sum(e["diverged"] for e in evaluations)
        return {
            "fitness": after["return_mean"],
            "return_before": start_figures["return_mean"],
            "return_std": after["return_std"],
            "length_mean": after["length_mean"],
            "fell_fraction": after["fell_fraction"],
            "gait": after["gait"],
            "per_terrain": {k: v["return_mean"] for k, v in after["per_terrain"].items()},
            "diverged": int(diverged),
            "clip_l1": float(decoded.clip_l1),
            "triads": decoded.triads[self.space.groups.representatives],
            "env_steps": steps,
            "wall_s": time.perf_counter() - start,
            "node": self.node,
            "worker": self.worker_id,
            "platform": host_platform(),
            "weights": self.shared_state(),
        }

    def check(self, weights: Weights, z: np.ndarray, eval_seed: int) -> dict[str, Any]:
        """Evaluate ``weights`` as they are (no fine-tuning) on the body of ``z``: the update rule's check."""
        load_numpy(self.runner.alg.actor, self.runner.alg.critic, weights)
        decoded = self.space.decode(np.asarray(z, dtype=float))
        out = self._evaluate(decoded.triads, eval_seed)
        return {"return_mean": out["return_mean"], "env_steps": out["env_steps"]}

    def _evaluate(self, triads: np.ndarray, eval_seed: int) -> dict[str, Any]:
        """The generation's evaluation episodes on the kept env, with the env steps they took."""
        return evaluate(self.controller, triads, self.cfg.terrain, self.episodes, eval_seed, env=self.eval_env,
                        policy=self.cfg.sweep.eval_policy)  # fmt: skip

    def shared_state(self) -> Weights:
        """The controller's weights, with its Adam moments when the sweep carries them."""
        alg = self.runner.alg
        out = to_numpy(alg.actor, alg.critic)
        if self.cfg.sweep.finetune_optimizer == "carried":
            out["optimizer"] = moments(alg.optimizer.state_dict())
        return out

    def _finetune(self) -> int:
        """The candidate's PPO iterations with the sweep's levers; returns the env steps they took."""
        alg, sw = self.runner.alg, self.cfg.sweep
        # The noise parameters of any distribution (a Gaussian's std, a correlated one's scales): not the mean head.
        noise = [p for n, p in alg.actor.distribution.named_parameters() if "std" in n or "scale" in n]
        learns = [p.requires_grad for p in noise]
        total = sw.finetune_critic_iterations + sw.finetune_iterations
        alg.train_mode()
        try:
            for it in range(total):
                actor_its = it - sw.finetune_critic_iterations  # < 0: a critic-only iteration
                alg.actor.requires_grad_(actor_its >= 0)
                for p, learned in zip(noise, learns, strict=True):
                    p.requires_grad_(learned and actor_its >= 0 and sw.finetune_std == "learned")
                if it == 0 or sw.finetune_warmup:  # the KL-adapted step keeps its own rate after the start
                    ramp = min(1.0, (max(actor_its, 0) + 1) / (sw.finetune_warmup + 1))
                    alg.set_learning_rate(sw.finetune_lr * ramp)
                self.runner.learn(1)
        finally:
            alg.actor.requires_grad_(True)
            for p, learned in zip(noise, learns, strict=True):
                p.requires_grad_(learned)
        return total * self.env.num_envs * self.cfg.train.steps_per_env

    def close(self) -> None:
        """Stop the envs' thread pools (a worker run in this process, as ``coevo final`` does)."""
        self.env.close()
        self.eval_env.close()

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
