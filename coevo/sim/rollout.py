"""Run a VecEnv under a fixed policy and collect one row per finished episode (for debugging a body or a task)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch

from coevo.errors import InputError

if TYPE_CHECKING:  # the env's module pulls in rsl-rl and tensordict (~5 s): a bad --policy is refused before
    from coevo.sim.vecenv import MyoLegVecEnv

Policy = Callable[[torch.Tensor], torch.Tensor]


def fixed_policy(spec: str, num_envs: int, num_actions: int, seed: int = 0) -> Policy:
    """A policy from its name: ``random`` (excitations ~ U(0, 1)), ``zero``, or a constant such as ``0.05``."""
    if spec == "random":
        gen = torch.Generator().manual_seed(seed)
        return lambda obs: torch.rand(num_envs, num_actions, generator=gen)
    if spec == "zero":
        spec = "0"
    try:
        value = float(spec)
    except ValueError:
        raise InputError(f"--policy: expected random, zero or a number in [0, 1], got {spec!r}") from None
    if not 0.0 <= value <= 1.0:
        raise InputError(f"--policy: a constant excitation must lie in [0, 1], got {value}")
    return lambda obs: torch.full((num_envs, num_actions), value)


def run_episodes(
    env: MyoLegVecEnv, policy: Policy, steps: int, progress: bool = False
) -> tuple[list[dict[str, float]], int]:
    """Step ``env`` ``steps`` times under ``policy``; return the finished episodes' statistics and the divergences.

    ``coevo rollout`` checks ``steps`` before it builds the env.
    """
    obs = env.get_observations()
    episodes: list[dict[str, float]] = []
    diverged = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="rollout", unit="step", mininterval=1.0)
    for _ in range(steps):
        obs, _, _, extras = env.step(policy(obs))
        log = extras["log"]
        diverged += int(log["Sim/diverged"])
        if "Episode/return" in log:
            keys = [k for k in log if k.startswith("Episode/")]
            for j in range(len(log["Episode/return"])):
                episodes.append({k.removeprefix("Episode/"): float(log[k][j]) for k in keys})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return episodes, diverged


def summarize(episodes: list[dict[str, float]]) -> dict[str, float]:
    """Mean of every episode statistic, and the episode count."""
    if not episodes:
        return {"episodes": 0}
    keys = episodes[0].keys()
    return {"episodes": len(episodes), **{k: float(np.mean([e[k] for e in episodes])) for k in keys}}
