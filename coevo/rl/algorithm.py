"""SDE inside rsl-rl's stock ``OnPolicyRunner``: a PPO subclass that also learns the design policy.

The runner finds it by ``cfg["algorithm"]["class_name"] = "coevo.rl.algorithm:DesignPPO"``. Control actions are
rsl-rl's PPO with GAE, unchanged; after each PPO update the design policy (:mod:`coevo.rl.design`) takes its own
episode-level PPO step, and both are saved in the same checkpoint. The design policy reaches the envs as their
:class:`coevo.sim.designs.DesignSource`, so the simulation never sees a learner.
"""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from coevo.config import from_dict
from coevo.errors import InputError
from coevo.experiment import DesignPolicyConfig
from coevo.morphology.spaces import DesignConfig, DesignSpace, make_space
from coevo.rl.design import DesignLearner

# The algorithm-section keys DesignPPO takes beyond rsl-rl's PPO (stock PPO is given the section without them).
EXTRA_KEYS = ("design", "meta", "learn_threads", "reward_scale")


class LearnerDiverged(InputError):
    """PPO's update left the controller's weights non-finite: the run stops, its last checkpoint kept."""


class DesignPPO(PPO):
    """rsl-rl PPO for the controller plus the SDE design policy (none for a 0-D space: plain PPO)."""

    def __init__(
        self,
        *args: object,
        design: dict | None = None,
        meta: dict | None = None,
        learn_threads: int = 1,
        reward_scale: float = 1.0,
        **kwargs: object,
    ) -> None:
        """``design``: {"space": DesignConfig dict, "policy": DesignPolicyConfig dict}; ``meta``: checkpoint tags.

        ``reward_scale`` multiplies the rewards PPO learns from (its critic's targets); the env's rewards, the
        reported returns and the design policy's episode returns stay the task's.
        """
        super().__init__(*args, **kwargs)
        self.reward_scale = reward_scale
        self.design_cfg = design or {"space": {"space": "fixed"}, "policy": {}}
        self.meta = meta or {}
        self.learn_threads = learn_threads
        self.space: DesignSpace | None = None
        self.designer: DesignLearner | None = None
        self.env_steps = 0
        self.wall_s = 0.0
        self.clipped = self.sampled = 0
        self.env: VecEnv | None = None

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> DesignPPO:
        """rsl-rl's construction (actor, critic, storage), then the design policy handed to the env."""
        alg = PPO.construct_algorithm(obs, env, cfg, device)
        if not isinstance(alg, DesignPPO):
            raise TypeError("DesignPPO.construct_algorithm needs algorithm.class_name to name DesignPPO")
        alg.attach(env, obs)
        return alg

    def attach(self, env: VecEnv, obs: TensorDict) -> None:
        """Build the design space and, when it has dimensions, the design policy as the env's design source."""
        self.env = env
        self.space = make_space(from_dict(DesignConfig, self.design_cfg["space"], "design"), env.muscle_names)
        if self.space.dim:
            policy_cfg = from_dict(DesignPolicyConfig, self.design_cfg["policy"], "train.design_policy")
            s0_dim = getattr(env, "start_state_dim", obs["policy"].shape[1])  # policy group (+ terrain group)
            self.designer = DesignLearner(self.space, s0_dim, env.num_envs, policy_cfg)
            env.set_design_source(self.designer)

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        """rsl-rl's step bookkeeping; also counts env steps and the excitations the env will clip."""
        actions = self.transition.actions
        self.clipped += int(((actions < 0.0) | (actions > 1.0)).sum())  # before rsl-rl clears the transition
        self.sampled += int(actions.numel())
        super().process_env_step(obs, rewards * self.reward_scale, dones, extras)  # × 1.0 is exact
        self.env_steps += int(rewards.shape[0])

    def set_learning_rate(self, rate: float) -> None:
        """The control policy's Adam rate from now on (what rsl-rl reads as ``learning_rate`` too)."""
        self.learning_rate = rate
        for group in self.optimizer.param_groups:
            group["lr"] = rate

    def take_clipped_fraction(self) -> float:
        """Share of the sampled excitations outside [0, 1] (the env clips them) since the last call."""
        fraction = self.clipped / self.sampled if self.sampled else float("nan")
        self.clipped = self.sampled = 0
        return fraction

    def update(self) -> dict[str, float]:
        """PPO's update, then the design policy's, on ``learn_threads`` torch threads (the sim is idle meanwhile)."""
        threads = torch.get_num_threads()
        torch.set_num_threads(self.learn_threads)
        try:
            try:
                losses = super().update()
            except RuntimeError:  # a later mini-batch's draw from a distribution whose weights are NaN already
                self.check_finite()
                raise
            self.check_finite()
            if self.designer is not None:
                losses.update(self.designer.update())
        finally:
            torch.set_num_threads(threads)
        return losses

    def check_finite(self) -> None:
        """Raise :class:`LearnerDiverged` when an update has left a weight of the actor or critic non-finite.

        Caught here, the run ends with one line naming it instead of torch's error at the next draw from the
        policy, and the newest checkpoint on disk is the last one made before.
        """
        bad = non_finite({"actor": self.actor, "critic": self.critic})
        if bad:
            raise LearnerDiverged(
                f"PPO's update left {len(bad)} weight tensors of the controller non-finite ({', '.join(bad[:3])}) "
                f"after {self.env_steps:,} env steps: the update diverged (e.g. the probability ratio, exp of a "
                f"log-ratio summed over every muscle, overflowed where the step is large against the noise std); "
                f"lower train.ppo.learning_rate, set train.ppo.schedule=adaptive, or check train.ppo.reward_scale. "
                f"The checkpoints made before are kept"
            )

    def design_summary(self) -> dict[str, np.ndarray]:
        """The design policy's mean latent and std now (empty for a 0-D space)."""
        if self.designer is None:
            return {"mean": np.zeros(0), "std": np.zeros(0)}
        return {
            "mean": self.designer.policy.mode().numpy().astype(float),
            "std": self.designer.policy.std.detach().numpy().astype(float),
        }

    def save(self) -> dict:
        """rsl-rl's dict (actor and critic with their normalisers, optimiser) plus the design policy and progress."""
        saved = super().save()
        saved["coevo"] = {
            "meta": self.meta,
            "env_steps": self.env_steps,
            "wall_s": self.wall_s,
            "learning_rate": self.learning_rate,
            "design": self.designer.state_dict() if self.designer is not None else None,
            "rng": _rng_state(self.env),
        }
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """Inverse of :meth:`save` (compatibility is checked before, by :func:`coevo.rl.checkpoint.load`)."""
        it = super().load(loaded_dict, load_cfg, strict)
        state = loaded_dict["coevo"]
        self.env_steps = int(state["env_steps"])
        self.wall_s = float(state["wall_s"])
        self.set_learning_rate(float(state["learning_rate"]))
        if self.designer is not None:
            self.designer.load_state_dict(state["design"])
        _set_rng_state(self.env, state["rng"])
        return it


def non_finite(modules: dict[str, torch.nn.Module]) -> list[str]:
    """The names (``<module>.<parameter>``) of the modules' parameters that hold a NaN or an infinity."""
    return [f"{m}.{n}" for m, module in modules.items() for n, p in module.named_parameters()
            if not bool(torch.isfinite(p).all())]  # fmt: skip


def _rng_state(env: VecEnv | None) -> dict:
    batch = getattr(env, "batch", None)
    terrain = [r.bit_generator.state for r in batch.rngs] if batch is not None else []
    kinds = [r.bit_generator.state for r in batch.kind_rngs] if batch is not None else []  # a mix's draws
    return {"torch": torch.get_rng_state(), "terrain": terrain, "terrain_kinds": kinds}


def _set_rng_state(env: VecEnv | None, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    batch = getattr(env, "batch", None)
    if batch is None:
        return
    for key, rngs in (("terrain", batch.rngs), ("terrain_kinds", batch.kind_rngs)):
        saved = state.get(key, [])  # checkpoints from before mixes have no kind draws
        if len(saved) == len(rngs):
            for r, s in zip(rngs, saved, strict=True):
                r.bit_generator.state = s
