"""Soft actor-critic inside rsl-rl's stock ``OnPolicyRunner``: ``train.algorithm: sac``.

The published anchors on walk were made with SAC, and Stable-Baselines3's SAC on coevo's env earns twice what
coevo's PPO does at 3 M env steps and walks at 4 M (README, "The learner itself"); rsl-rl 5.5.1 has PPO and
distillation only. This is SAC (Haarnoja et al. 2018, with the automatically tuned entropy coefficient) as SB3
runs it, made an rsl-rl algorithm by ``class_name`` like :class:`coevo.rl.algorithm.DesignPPO`, of which it is a
subclass: the runner's loop, the logger, the training table, checkpoints, ``--resume``, the SDE design policy
(trained by its own episode-level update after each iteration, as under PPO) and ``coevo eval`` stay as they are.

- The actor is rsl-rl's ``MLPModel`` with :class:`coevo.rl.exploration.SquashedGaussianDistribution`: u's mean and
  log-std from the MLP, a = tanh(u), the excitation MyoSuite's muscle sigmoid of a. SAC learns in a, as SB3 did
  with the anchors' MyoSuite (which applied the sigmoid itself); the env receives excitations.
- Two critics Q(s, a) with target copies (Polyak rate ``tau``), the smaller of the two in every target, and the
  entropy coefficient α tuned so that the policy's entropy tracks ``target_entropy`` (−actions by default).
  The observations reach the critics through the actor's normaliser, updated at every env step as SB3's
  ``VecNormalize`` is; the buffer keeps raw observations, normalised when sampled. rsl-rl's V critic, which the
  runner builds, is kept in the checkpoint but not trained.
- Each iteration collects ``steps_per_env`` steps of every env with the current actor, then takes
  ``updates_per_step`` × ``steps_per_env`` gradient steps (SB3 interleaves one per step of its 16 envs).
- The replay buffer is written beside each checkpoint (``replay.pt``, one file, replaced; ``train.sac.keep_replay``),
  so ``--resume`` goes on with it; without it (or when it is not the newest checkpoint's) a resumed run, like one
  started by ``train.init``, continues the networks, optimisers and α with an empty buffer.
- ``train.symmetry.augmentation``: every sampled batch is followed by its left/right mirror (:mod:`coevo.sim.mirror`:
  observations, actions a and next observations mirrored, rewards and ends as they were), so the critics and the
  actor learn from twice the rows at twice the gradient step's work. For a symmetric body the mirrored transition
  is one the env could have made; for an asymmetric one its mirrored ``design`` group names the mirrored body.
- Terminal and time-out steps alike end the bootstrap: coevo's env resets a finished episode inside ``step`` and
  does not hand back its final observation (as the SB3 reference run on this env did).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import torch
import torch.nn.functional as F
from rsl_rl.modules import MLP
from tensordict import TensorDict
from torch import nn

from coevo.config import from_dict
from coevo.errors import InputError
from coevo.experiment import SACConfig
from coevo.location import replace_atomically
from coevo.rl.algorithm import DesignPPO, LearnerDiverged, non_finite
from coevo.rl.exploration import SquashedGaussianDistribution
from coevo.sim.mirror import Mirror

#: The replay buffer's file in a run folder.
REPLAY = "replay.pt"


class ReplayBuffer:
    """Raw observations, actions, rewards and ends per env and step, in a ring; the next observation is the next row.

    Row t of env e holds what that env saw before its step t; the observation after it is row t + 1's (its reset
    observation where the step ended an episode, which the end masks), and for the newest row the one kept aside.
    Memory is one observation per transition (``torch.empty``: pages are committed as rows are written).
    """

    def __init__(self, capacity: int, num_envs: int, obs_dim: int, action_dim: int) -> None:
        """``capacity`` transitions over all envs (at least one row)."""
        self.rows = max(1, capacity // num_envs)
        self.num_envs = num_envs
        self.obs = torch.empty(self.rows, num_envs, obs_dim)
        self.actions = torch.empty(self.rows, num_envs, action_dim)
        self.rewards = torch.empty(self.rows, num_envs)
        self.ends = torch.empty(self.rows, num_envs)
        self.next_obs = torch.empty(num_envs, obs_dim)  # after the newest row
        self.newest = -1
        self.filled = 0

    def __len__(self) -> int:
        """Transitions held."""
        return self.filled * self.num_envs

    def add(self, obs: torch.Tensor, actions: torch.Tensor, rewards: torch.Tensor, ends: torch.Tensor,
            next_obs: torch.Tensor) -> None:  # fmt: skip
        """One step of every env."""
        self.newest = (self.newest + 1) % self.rows
        self.obs[self.newest] = obs
        self.actions[self.newest] = actions
        self.rewards[self.newest] = rewards
        self.ends[self.newest] = ends.float()
        self.next_obs.copy_(next_obs)
        self.filled = min(self.filled + 1, self.rows)

    def state_dict(self) -> dict[str, torch.Tensor | int]:
        """The rows written so far (0 … filled − 1: the ring fills in order before it wraps) and its place."""
        n = self.filled

        def rows(t: torch.Tensor) -> torch.Tensor:  # torch.save writes a view's whole storage: copy a partial one
            return t if n == self.rows else t[:n].clone()

        return {"obs": rows(self.obs), "actions": rows(self.actions), "rewards": rows(self.rewards),
                "ends": rows(self.ends), "next_obs": self.next_obs, "newest": self.newest, "filled": n}  # fmt: skip

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`, into a buffer of the same envs, observation and action sizes and capacity."""
        n = int(state["filled"])
        if (
            n > self.rows
            or tuple(state["obs"].shape[1:]) != tuple(self.obs.shape[1:])
            or (tuple(state["actions"].shape[1:]) != tuple(self.actions.shape[1:]))
        ):
            raise ValueError(
                f"a replay buffer of {n} rows of {tuple(state['obs'].shape[1:])} observations does not fit this one "
                f"({self.rows} rows of {tuple(self.obs.shape[1:])})"
            )
        for key in ("obs", "actions", "rewards", "ends"):
            getattr(self, key)[:n] = state[key]
        self.next_obs.copy_(state["next_obs"])
        self.newest, self.filled = int(state["newest"]), n

    def sample(self, n: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, ...]:
        """``n`` transitions drawn uniformly: observations, actions, rewards, ends, next observations."""
        flat = torch.randint(len(self), (n,), generator=generator)
        back, env = flat // self.num_envs, flat % self.num_envs
        row = (self.newest - back) % self.rows  # back 0 is the newest row
        after = (row + 1) % self.rows
        next_obs = torch.where((back == 0)[:, None], self.next_obs[env], self.obs[after, env])
        return self.obs[row, env], self.actions[row, env], self.rewards[row, env], self.ends[row, env], next_obs


class TwinQ(nn.Module):
    """Two critics Q(s, a) over the normalised observation and the action a ∈ (−1, 1)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: list[int], activation: str) -> None:
        super().__init__()
        self.q1 = MLP(obs_dim + action_dim, 1, hidden, activation)
        self.q2 = MLP(obs_dim + action_dim, 1, hidden, activation)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Both critics' values, one per row."""
        return _q_value(self.q1, obs, actions), _q_value(self.q2, obs, actions)


def _q_value(mlp: MLP, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """``mlp`` of [obs, actions], its first layer applied to the two parts apart.

    The actor's loss differentiates a critic's value by the action only; kept apart, the backward does not form the
    gradient by the 643 observation inputs (~10 % of a gradient step). Same weights as one product of the
    concatenation, equal to float rounding.
    """
    first, split = mlp[0], obs.shape[-1]
    x = F.linear(obs, first.weight[:, :split]) + F.linear(actions, first.weight[:, split:], first.bias)
    for layer in list(mlp)[1:]:
        x = layer(x)
    return x.squeeze(-1)


class DesignSAC(DesignPPO):
    """SAC for the controller plus the SDE design policy; see the module docstring."""

    def __init__(
        self,
        actor: nn.Module,
        critic: nn.Module,
        storage: object,
        sac: dict | None = None,
        q_hidden: list[int] | None = None,
        activation: str = "relu",
        mirror: bool = False,
        **kwargs: object,
    ) -> None:
        """``sac``: a :class:`coevo.experiment.SACConfig` dict; ``q_hidden``, ``activation``: the critics' MLPs.

        ``mirror``: append each batch's mirror to it (``train.symmetry.augmentation``). The rest (``design``,
        ``meta``, ``learn_threads``, ``reward_scale``, ``device``) is DesignPPO's.
        """
        self.sac = from_dict(SACConfig, sac or {}, "train.sac")
        super().__init__(actor, critic, storage, learning_rate=self.sac.learning_rate, gamma=self.sac.gamma, **kwargs)
        if not isinstance(self.actor.distribution, SquashedGaussianDistribution):
            raise InputError("train.algorithm sac acts through train.network.distribution squashed")
        self.obs_dim = int(self.actor.obs_dim)
        self.action_dim = int(self.actor.distribution.output_dim)
        self.q = TwinQ(self.obs_dim, self.action_dim, list(q_hidden or [256, 256]), activation)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(self.sac.init_entropy_coef), requires_grad=True)
        self.target_entropy = (
            -float(self.action_dim) if self.sac.target_entropy is None else float(self.sac.target_entropy)
        )
        rate = self.sac.learning_rate
        # torch's fused Adam: one kernel per step instead of a loop over tensors (the critics' step in ~0.45x the
        # time), the same update to float rounding.
        self.optimizer = torch.optim.Adam(self.actor.parameters(), lr=rate, fused=True)
        self.q_optimizer = torch.optim.Adam(self.q.parameters(), lr=rate, fused=True)
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=rate, fused=True)
        self.mirror = mirror
        self._mirror: Mirror | None = None
        self._group_sizes: list[int] = []
        self.replay: ReplayBuffer | None = None
        self._obs: torch.Tensor | None = None
        self._actions: torch.Tensor | None = None
        self.gradient_steps = 0

    def attach(self, env: object, obs: TensorDict) -> None:
        """DesignPPO's design policy, and a replay buffer for the env's batch."""
        super().attach(env, obs)
        self.replay = ReplayBuffer(self.sac.buffer_size, env.num_envs, self.obs_dim, self.action_dim)
        if self.mirror:
            self._mirror = env.mirror
            self._group_sizes = [int(obs[group].shape[-1]) for group in self.actor.obs_groups]

    def _raw(self, obs: TensorDict) -> torch.Tensor:
        return torch.cat([obs[group] for group in self.actor.obs_groups], dim=-1)

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Draw actions a = tanh(u) from the actor and hand the env their excitations."""
        raw = self._raw(obs)
        a, _ = self.actor.distribution.tanh_sample(self.actor.mlp(self.actor.obs_normalizer(raw)))
        self._obs, self._actions = raw, a
        return SquashedGaussianDistribution.excitation(a)

    def process_env_step(
        self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict[str, torch.Tensor]
    ) -> None:
        """Store the transition, update the observation statistics, count env steps."""
        self.replay.add(self._obs, self._actions, rewards * self.reward_scale, dones, self._raw(obs))
        self.actor.update_normalization(obs)
        self.sampled += int(self._actions.numel())  # excitations are never clipped: ``action_clipped`` is 0
        self.env_steps += int(rewards.shape[0])

    def compute_returns(self, obs: TensorDict) -> None:
        """Nothing to do: SAC bootstraps from its critics."""

    def update(self) -> dict[str, float]:
        """``updates_per_step`` × ``steps_per_env`` SAC gradient steps, then the design policy's update."""
        threads = torch.get_num_threads()
        torch.set_num_threads(self.learn_threads)
        try:
            losses = {"value": math.nan, "surrogate": math.nan, "entropy": math.nan}
            if len(self.replay) >= self.sac.learning_starts:
                steps = max(1, round(self.sac.updates_per_step * self.storage.num_transitions_per_env))
                sums = {k: 0.0 for k in losses}
                for _ in range(steps):
                    for k, v in self.gradient_step().items():
                        sums[k] += v
                losses = {k: v / steps for k, v in sums.items()}
            self.check_finite()
            losses["entropy_coef"] = float(self.log_alpha.detach().exp())
            if self.designer is not None:
                losses.update(self.designer.update())
        finally:
            torch.set_num_threads(threads)
        return losses

    def batch(self) -> tuple[torch.Tensor, ...]:
        """A sampled batch of raw transitions, followed by its mirror when ``mirror`` is on (see the module)."""
        obs, actions, rewards, ends, next_obs = self.replay.sample(self.sac.batch_size)
        if self._mirror is None:
            return obs, actions, rewards, ends, next_obs
        return (
            torch.cat([obs, self._mirrored(obs)]),
            torch.cat([actions, self._mirror.actions(actions)]),
            rewards.repeat(2),
            ends.repeat(2),
            torch.cat([next_obs, self._mirrored(next_obs)]),
        )

    def _mirrored(self, raw: torch.Tensor) -> torch.Tensor:
        """The mirror of raw observation rows (the actor's groups, concatenated in their order)."""
        groups = self.actor.obs_groups
        parts = dict(zip(groups, raw.split(self._group_sizes, dim=-1), strict=True))
        mirrored = self._mirror.observations(TensorDict(parts, batch_size=raw.shape[:1]))
        return torch.cat([mirrored[group] for group in groups], dim=-1)

    def gradient_step(self) -> dict[str, float]:
        """One SAC step on a sampled batch, in SB3's order: α, the critics, the actor, the target critics."""
        obs, actions, rewards, ends, next_obs = self.batch()
        norm = self.actor.obs_normalizer
        obs, next_obs = norm(obs), norm(next_obs)
        dist: SquashedGaussianDistribution = self.actor.distribution
        a_pi, log_pi = dist.tanh_sample(self.actor.mlp(obs))
        alpha_loss = -(self.log_alpha * (log_pi.detach() + self.target_entropy)).mean()
        alpha = self.log_alpha.detach().exp()  # the coefficient before this step's change, as SB3
        self.alpha_optimizer.zero_grad()
        alpha_loss.backward()
        self.alpha_optimizer.step()

        with torch.no_grad():
            a_next, log_next = dist.tanh_sample(self.actor.mlp(next_obs))
            q_next = torch.min(*self.q_target(next_obs, a_next)) - alpha * log_next
            target = rewards + (1.0 - ends) * self.sac.gamma * q_next
        q1, q2 = self.q(obs, actions)
        q_loss = 0.5 * (F.mse_loss(q1, target) + F.mse_loss(q2, target))
        self.q_optimizer.zero_grad()
        q_loss.backward()
        self.q_optimizer.step()

        # The actor's loss differentiates through the critics to a_pi only: with their weights frozen, the backward
        # skips the weight gradients SB3 computes there and discards (~10 % of a step; the same result, bit for bit).
        self.q.requires_grad_(False)
        try:
            q_pi = torch.min(*self.q(obs, a_pi))
            actor_loss = (alpha * log_pi - q_pi).mean()
            self.optimizer.zero_grad()
            actor_loss.backward()
            self.optimizer.step()
        finally:
            self.q.requires_grad_(True)

        with torch.no_grad():
            torch._foreach_lerp_(list(self.q_target.parameters()), list(self.q.parameters()), self.sac.tau)
        self.gradient_steps += 1
        return {"value": q_loss.item(), "surrogate": actor_loss.item(), "entropy": -log_pi.detach().mean().item()}

    def save_replay(self, folder: Path, iteration: int) -> None:
        """Write the replay buffer as ``folder``/``replay.pt`` for the checkpoint of ``iteration`` (if kept)."""
        if not self.sac.keep_replay:
            return
        state = {"iteration": iteration, "buffer": self.replay.state_dict()}
        replace_atomically(folder / REPLAY, lambda tmp: torch.save(state, tmp))

    def restore_replay(self, folder: Path, iteration: int) -> str:
        """Refill the replay buffer from ``folder``/``replay.pt`` when it is the checkpoint's; says what happened."""
        path = folder / REPLAY
        if not self.sac.keep_replay or not path.is_file():
            return "no replay buffer kept: it starts empty"
        try:
            state = torch.load(path, weights_only=True, map_location="cpu")
            if int(state["iteration"]) != iteration:
                return f"{path.name} is of iteration {state['iteration']}, not the checkpoint's: it starts empty"
            self.replay.load_state_dict(state["buffer"])
        except Exception as err:  # a truncated or foreign file: the run goes on, as without one
            return f"{path.name} unreadable ({type(err).__name__}: {err}): it starts empty"
        return f"replay buffer of {len(self.replay):,} transitions restored"

    def set_learning_rate(self, rate: float) -> None:
        """The Adam rate of the actor, the critics and α from now on."""
        self.learning_rate = rate
        for optimizer in (self.optimizer, self.q_optimizer, self.alpha_optimizer):
            for group in optimizer.param_groups:
                group["lr"] = rate

    def check_finite(self) -> None:
        """Raise :class:`coevo.rl.algorithm.LearnerDiverged` when an update left the actor, a critic or α non-finite."""
        bad = non_finite({"actor": self.actor, "q": self.q}) + ([] if torch.isfinite(self.log_alpha) else ["log_alpha"])
        if bad:
            raise LearnerDiverged(
                f"SAC's update left {len(bad)} weight tensors non-finite ({', '.join(bad[:3])}) after "
                f"{self.env_steps:,} env steps: lower train.sac.learning_rate. The checkpoints made before are kept"
            )

    def save(self) -> dict:
        """DesignPPO's dict (the actor's optimiser as ``optimizer_state_dict``) plus the critics, targets and α."""
        saved = super().save()
        saved["sac"] = {
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "q_optimizer": self.q_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "gradient_steps": self.gradient_steps,
        }
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        """Inverse of :meth:`save`; a PPO checkpoint has no critics of Q and cannot start a SAC run."""
        if "sac" not in loaded_dict:
            raise InputError(
                f"{loaded_dict.get('path', 'checkpoint')}: a PPO controller (no Q critics); a SAC run starts fresh or "
                f"from a SAC checkpoint"
            )
        it = super().load(loaded_dict, load_cfg, strict)
        state = loaded_dict["sac"]
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.q_optimizer.load_state_dict(state["q_optimizer"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        for optimizer in (self.optimizer, self.q_optimizer, self.alpha_optimizer):
            for group in optimizer.param_groups:  # load_state_dict restores the saved flags: a checkpoint made
                group["fused"], group["foreach"] = True, None  # before fused Adam would turn it off again
        self.gradient_steps = int(state["gradient_steps"])
        return it
