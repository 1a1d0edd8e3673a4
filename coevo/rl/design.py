"""The SDE design policy π_θ(z | s0) and its episode-level PPO update; it is the envs' :class:`DesignSource`.

One decision per episode: at each env's reset the policy samples u from a Gaussian whose mean is a small MLP of s0
and whose log-std is a learned vector, and maps it into the design space's latent box (``distribution``):

- ``tanh`` (the default): z = c + h·tanh(u) with c, h the box's centre and half-widths, a bijection onto the open
  box; the log-probability is the Gaussian's at u minus log|dz/du| (the term cancels in PPO's ratio, the stored
  action being u). Every sample is a distinct body, and the gradient at a wall is that of a real density. The
  mean's bias starts at atanh(−c/h), so the first designs are centred on z = 0, the unmodified body.
- ``clipped`` (what coevo did before; checkpoints made then load as it): z = u clipped into the box, the
  log-probability taken as the density at the clipped z. Once the mean nears a wall most samples clip to the
  same body, and the density at the wall biases the gradient; ``design_latent_clipped`` in the training table
  says how often that happens.

The space decodes z into the body (clipping Θ into the box); the env carries it for the whole episode.

Credit: the design action's reward is the episode's **undiscounted return**, the quantity the runs report and the
sweep's CMA-ES maximises, so the design policy and the outer loop optimise the same thing. Its baseline is a
**running mean** of finished returns (updated per episode with weight ``1 - baseline_decay``), taken when the
episode finishes: s0 hardly varies between episodes (the same keyframe, on walk the same ground), so a learned
V(s0) would only be a slower running mean, and a running mean tracks the controller's improvement, which makes
returns drift upward over training. Advantages are then normalised over the buffer.

The buffer holds finished episodes across iterations (an episode grows to 1000 steps, longer than a rollout).
Stale samples: each keeps the log-probability it was sampled with, so PPO's ratio corrects for the policy having
moved since and its clip stops an old sample from pushing further; episodes older than ``max_age`` iterations are
dropped, and only the newest ``buffer`` are kept. Diverged episodes are counted but never used: their return says
nothing about the body.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch
from rsl_rl.modules import MLP, EmpiricalNormalization
from torch import nn

from coevo.experiment import DesignPolicyConfig
from coevo.morphology.spaces import DesignSpace


class DesignPolicy(nn.Module):
    """π_θ(z | s0): a Gaussian over u (mean MLP(normalised s0), learned log-std) mapped into the latent box.

    Initially centred on z = 0 (the unmodified body); see the module docstring for the two mappings.
    """

    def __init__(self, obs_dim: int, space: DesignSpace, cfg: DesignPolicyConfig) -> None:
        super().__init__()
        dim, lower, upper = space.dim, space.lower, space.upper
        self.squashed = cfg.distribution == "tanh"
        # s0 is normalised with the statistics of the first batch of resets, then frozen: a normaliser that kept
        # moving would shift the policy under the stored log-probabilities.
        self.normalizer = EmpiricalNormalization(obs_dim, until=1)
        self.mlp = MLP(obs_dim, dim, list(cfg.hidden), "elu")
        self.register_buffer("lower", torch.as_tensor(lower, dtype=torch.float32))
        self.register_buffer("upper", torch.as_tensor(upper, dtype=torch.float32))
        nn.init.zeros_(self.mlp[-1].weight)
        u0 = self.to_action(torch.zeros(dim)) if self.squashed else torch.zeros(dim)
        with torch.no_grad():
            self.mlp[-1].bias.copy_(u0)
        # init_std (null: the space's BODY_STEP, the same body-level step in any space) and min_std are in latent
        # units at the start design: tanh's slope there, h·(1 − tanh²(u0)), converts them to u, so both
        # distributions start exploring the same bodies.
        # (Derived, not stored: checkpoints keep the state dict they had.)
        log_slope = torch.log(self.half * (1 - torch.tanh(u0) ** 2)) if self.squashed else torch.zeros(dim)
        self.log_std = nn.Parameter(math.log(space.latent_step(cfg.init_std)) - log_slope)
        self.min_log_std = math.log(cfg.min_std) - log_slope

    @property
    def centre(self) -> torch.Tensor:
        """(dim,) the latent box's centre (derived, not stored: checkpoints keep the state dict they had)."""
        return (self.upper + self.lower) / 2

    @property
    def half(self) -> torch.Tensor:
        """(dim,) the latent box's half-widths."""
        return (self.upper - self.lower) / 2

    def to_latent(self, u: torch.Tensor) -> torch.Tensor:
        """The latent z an action u applies (inside the box)."""
        if self.squashed:
            return self.centre + self.half * torch.tanh(u)
        return torch.maximum(torch.minimum(u, self.upper), self.lower)

    def to_action(self, z: torch.Tensor) -> torch.Tensor:
        """An action u whose latent is ``z`` (tanh: the inverse, for z strictly inside the box)."""
        if self.squashed:
            return torch.atanh(((z - self.centre) / self.half).clamp(-1 + 1e-6, 1 - 1e-6))
        return z

    @property
    def std(self) -> torch.Tensor:
        """(dim,) current standard deviation."""
        return torch.maximum(self.log_std, self.min_log_std).exp()

    def mean(self, s0: torch.Tensor) -> torch.Tensor:
        """(B, dim) the Gaussian's mean over u.

        A feature that was constant in the normaliser's batch (std 0; on walk's one reset state, every feature) is
        read as that constant: the MLP never saw it vary, so its weights for it are untrained, and its deviation
        divided by the normaliser's eps would drive them with values in the thousands (a design policy made from
        ``init`` starts, continued from random ones, gave NaN designs after one update). On the batch it froze on
        this changes nothing: there such a feature's normalised value is exactly 0 either way.
        """
        x = self.normalizer(s0)
        return self.mlp(torch.where(self.normalizer.std > 0, x, torch.zeros_like(x)))

    def log_prob(self, s0: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """(B,) log-probability of the stored actions ``u`` (clipped: the applied latents themselves)."""
        logp = torch.distributions.Normal(self.mean(s0), self.std, validate_args=False).log_prob(u).sum(-1)
        if self.squashed:  # change of variables z = c + h·tanh(u)
            logp = logp - (torch.log(self.half) + 2 * (math.log(2) - u - nn.functional.softplus(-2 * u))).sum(-1)
        return logp

    @torch.no_grad()
    def sample(self, s0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Actions u, the latents z they apply, and their log-probabilities."""
        self.normalizer.update(s0)
        raw = self.mean(s0) + self.std * torch.randn(s0.shape[0], self.lower.shape[0])
        z = self.to_latent(raw)
        u = raw if self.squashed else z  # clipped: the log-probability is taken at the clipped value
        return u, z, self.log_prob(s0, u)

    @torch.no_grad()
    def mode(self, s0: torch.Tensor | None = None) -> torch.Tensor:
        """(dim,) the design at ``s0`` (default: the mean start state): the latent of the Gaussian's mean."""
        s0 = self.normalizer.mean[None] if s0 is None else s0
        return self.to_latent(self.mean(s0)[0])


@dataclass
class _Episode:
    s0: np.ndarray
    action: np.ndarray  # u (clipped: the applied z)
    log_prob: float
    advantage: float
    iteration: int


class DesignLearner:
    """The design policy, its optimiser and episode buffer: a :class:`coevo.sim.designs.DesignSource`."""

    def __init__(self, space: DesignSpace, obs_dim: int, num_envs: int, cfg: DesignPolicyConfig) -> None:
        self.space = space
        self.cfg = cfg
        self.policy = DesignPolicy(obs_dim, space, cfg)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=cfg.learning_rate)
        self.iteration = 0
        self.baseline: float | None = None
        self.buffer: deque[_Episode] = deque(maxlen=cfg.buffer)
        # The decision of each env's running episode: s0, z, log-prob, the iteration it was drawn in.
        self._s0 = np.zeros((num_envs, obs_dim), dtype=np.float32)
        self._action = np.zeros((num_envs, space.dim), dtype=np.float32)  # u, from which z = policy.to_latent(u)
        self._logp = np.zeros(num_envs, dtype=np.float32)
        self._drawn_in = np.zeros(num_envs, dtype=np.int64)
        self._live = np.zeros(num_envs, dtype=bool)
        keys = ("designs", "clip_l1", "latent_clipped", "episodes", "diverged")
        self.stats: dict[str, float] = dict.fromkeys(keys, 0)

    # -- DesignSource ------------------------------------------------------------------------------------------
    def next_designs(self, env_ids: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """Sample a latent per env, decode it; remember the decision until its episode ends."""
        # Called from inside the runner's inference mode: leave it, so the normaliser's buffers stay normal tensors.
        with torch.inference_mode(False):
            u, z, logp = self.policy.sample(torch.as_tensor(s0, dtype=torch.float32))
        decoded = self.space.decode(z.numpy().astype(np.float64))
        self._s0[env_ids], self._action[env_ids], self._logp[env_ids] = s0, u.numpy(), logp.numpy()
        self.stats["latent_clipped"] += float(((z <= self.policy.lower) | (z >= self.policy.upper)).sum())
        self._drawn_in[env_ids] = self.iteration
        self._live[env_ids] = True
        self.stats["designs"] += len(env_ids)
        self.stats["clip_l1"] += float(decoded.clip_l1.sum())
        return decoded.triads

    def episodes_ended(
        self, env_ids: np.ndarray, returns: np.ndarray, lengths: np.ndarray, diverged: np.ndarray
    ) -> None:
        """Store each finished episode's decision with its advantage over the running-mean baseline."""
        for i, ret, div in zip(env_ids, returns, diverged, strict=True):
            if not self._live[i]:
                continue
            self._live[i] = False
            if div:
                self.stats["diverged"] += 1
                continue
            ret = float(ret)
            self.baseline = ret if self.baseline is None else self.baseline
            advantage = ret - self.baseline
            d = self.cfg.baseline_decay
            self.baseline = d * self.baseline + (1 - d) * ret
            self.buffer.append(_Episode(self._s0[i].copy(), self._action[i].copy(), float(self._logp[i]), advantage,
                                        int(self._drawn_in[i])))  # fmt: skip
            self.stats["episodes"] += 1

    # -- learning ----------------------------------------------------------------------------------------------
    def update(self) -> dict[str, float]:
        """One PPO update of the design policy over the buffer; called once per training iteration."""
        self.iteration += 1
        while self.buffer and self.buffer[0].iteration < self.iteration - self.cfg.max_age:
            self.buffer.popleft()
        out = {"design_surrogate": 0.0, "design_entropy": 0.0, "design_buffer": float(len(self.buffer))}
        if len(self.buffer) < self.cfg.min_episodes:
            return out
        s0 = torch.as_tensor(np.stack([e.s0 for e in self.buffer]))
        u = torch.as_tensor(np.stack([e.action for e in self.buffer]))
        old = torch.as_tensor([e.log_prob for e in self.buffer])
        adv = torch.as_tensor([e.advantage for e in self.buffer], dtype=torch.float32)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8) if len(adv) > 1 else adv * 0
        for _ in range(self.cfg.epochs):
            ratio = torch.exp(self.policy.log_prob(s0, u) - old)
            clipped = ratio.clamp(1 - self.cfg.clip, 1 + self.cfg.clip)
            surrogate = -torch.min(ratio * adv, clipped * adv).mean()
            entropy = 0.5 + 0.5 * math.log(2 * math.pi) + torch.maximum(self.policy.log_std, self.policy.min_log_std)
            loss = surrogate - self.cfg.entropy_coef * entropy.sum()
            self.optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(self.policy.parameters(), 1.0)
            self.optimizer.step()
        out["design_surrogate"] = float(surrogate.detach())
        out["design_entropy"] = float(entropy.sum().detach())
        return out

    def take_stats(self) -> dict[str, float]:
        """Since the last call: designs drawn, clipping (of Θ; latent coordinates on a wall), episodes, divergences."""
        s, self.stats = self.stats, dict.fromkeys(self.stats, 0)
        s["clip_l1"] = s["clip_l1"] / s["designs"] if s["designs"] else 0.0
        coords = s["designs"] * self.space.dim
        s["latent_clipped"] = s["latent_clipped"] / coords if coords else 0.0
        return s

    # -- checkpoints -------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue: policy, optimiser, baseline, iteration and the episode buffer."""
        buf = list(self.buffer)
        return {
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "iteration": self.iteration,
            "baseline": self.baseline,
            "buffer": {
                "s0": torch.as_tensor(np.stack([e.s0 for e in buf])) if buf else torch.zeros(0),
                # the actions, under the key a clipped policy's checkpoints have always used
                "z": torch.as_tensor(np.stack([e.action for e in buf])) if buf else torch.zeros(0),
                "log_prob": torch.as_tensor([e.log_prob for e in buf]),
                "advantage": torch.as_tensor([e.advantage for e in buf]),
                "iteration": torch.as_tensor([e.iteration for e in buf], dtype=torch.long),
            },
        }

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.iteration = int(state["iteration"])
        self.baseline = state["baseline"]
        b = state["buffer"]
        self.buffer.clear()
        for j in range(len(b["log_prob"])):
            self.buffer.append(_Episode(b["s0"][j].numpy(), b["z"][j].numpy(), float(b["log_prob"][j]),
                                        float(b["advantage"][j]), int(b["iteration"][j])))  # fmt: skip
        self._live[:] = False  # episodes in flight at the checkpoint are restarted
