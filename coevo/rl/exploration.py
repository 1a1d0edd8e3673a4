"""Exploration noise for muscle excitations: which rsl-rl distribution ``train.network.distribution`` names.

rsl-rl 5.5.1 ships three distributions that fit, chosen by ``class_name`` in the actor's ``distribution_cfg``:
``GaussianDistribution`` (state-independent std, coevo's original), ``HeteroscedasticGaussianDistribution``
(the std is a second head of the actor) and ``BetaDistribution`` over ``action_range`` (0, 1), whose samples are
excitations inside their range instead of Gaussian samples clipped at 0 and 1. rsl-rl has nothing for noise
correlated across muscles or in time, which the muscle-control literature finds decisive for over-actuated
bodies (independent noise per muscle mostly cancels between antagonists; Lattice, DEP-RL), so
:class:`CorrelatedGaussianDistribution` adds it as a ``Distribution`` subclass, not a fork.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from rsl_rl.modules import GaussianDistribution

from coevo.experiment import NetworkConfig

#: ``train.network.distribution`` → the class rsl-rl's actor builds.
CLASSES = {
    "gaussian": "rsl_rl.modules.GaussianDistribution",
    "heteroscedastic": "rsl_rl.modules.HeteroscedasticGaussianDistribution",
    "beta": "rsl_rl.modules.BetaDistribution",
    "correlated": "coevo.rl.exploration:CorrelatedGaussianDistribution",
}


def distribution_cfg(net: NetworkConfig) -> dict[str, Any]:
    """The actor's ``distribution_cfg`` for a network config."""
    cfg: dict[str, Any] = {"class_name": CLASSES[net.distribution]}
    if net.distribution == "beta":
        cfg["action_range"] = (0.0, 1.0)  # muscle excitations
    elif net.distribution == "heteroscedastic":
        cfg.update(init_std=net.init_noise_std, std_type="log")  # a log head cannot go negative
    else:
        cfg["init_std"] = net.init_noise_std
        if net.noise_std_max is not None:
            cfg["std_range"] = (1e-6, net.noise_std_max)  # rsl-rl clamps the std into this range
    if net.distribution == "correlated":
        cfg.update(
            time_correlation=net.noise_time_correlation,
            muscle_correlation=net.noise_muscle_correlation,
            synergies=net.noise_synergies,
        )
    return cfg


class CorrelatedGaussianDistribution(GaussianDistribution):
    """A Gaussian policy whose rollout noise is correlated across muscles and in time, with exact marginals.

    The action is ``mean + std * eps`` as in :class:`GaussianDistribution`, but during rollouts ``eps`` is

        eps_t = sqrt(1 - c) * u_t + sqrt(c) * W v_t,    u_t, v_t AR(1): x_t = ρ x_{t-1} + sqrt(1 - ρ²) ξ_t

    with ``W`` (muscles × synergies) a fixed random matrix of unit-norm rows, so each muscle's noise is N(0, 1) at
    every step (the policy's marginal is exactly the Gaussian PPO's log-probability uses) while a share ``c`` of it
    is shared with other muscles through the synergies and the whole noise drifts with correlation ``ρ`` per step.
    As in colored-noise exploration, the likelihood ratio is that of the marginal; ``c = ρ = 0`` is the plain
    Gaussian. The noise state lives per env row and is redrawn when the batch changes shape.
    """

    def __init__(
        self,
        output_dim: int,
        init_std: float = 1.0,
        time_correlation: float = 0.0,
        muscle_correlation: float = 0.0,
        synergies: int = 8,
        seed: int = 0,
        **kwargs: Any,
    ) -> None:
        """``time_correlation`` ρ ∈ [0, 1), ``muscle_correlation`` c ∈ [0, 1], ``synergies`` the columns of W."""
        super().__init__(output_dim, init_std=init_std, **kwargs)
        if not 0.0 <= time_correlation < 1.0:
            raise ValueError(f"time_correlation must be in [0, 1), got {time_correlation}")
        if not 0.0 <= muscle_correlation <= 1.0:
            raise ValueError(f"muscle_correlation must be in [0, 1], got {muscle_correlation}")
        self.rho = float(time_correlation)
        self.c = float(muscle_correlation)
        w = torch.randn(output_dim, synergies, generator=torch.Generator().manual_seed(seed))
        # A buffer, so a checkpoint carries the synergies it explored with.
        self.register_buffer("synergy_matrix", w / w.norm(dim=1, keepdim=True))
        self._u: torch.Tensor | None = None
        self._v: torch.Tensor | None = None

    def _step(self, x: torch.Tensor | None, shape: tuple[int, ...]) -> torch.Tensor:
        fresh = torch.randn(shape)
        if x is None or x.shape != shape:
            return fresh  # the stationary distribution
        return self.rho * x + math.sqrt(1.0 - self.rho**2) * fresh

    def noise(self, batch: int) -> torch.Tensor:
        """The next rollout noise ``eps`` (batch, muscles), advancing the AR(1) state."""
        self._u = self._step(self._u, (batch, self.output_dim))
        self._v = self._step(self._v, (batch, self.synergy_matrix.shape[1]))
        return math.sqrt(1.0 - self.c) * self._u + math.sqrt(self.c) * self._v @ self.synergy_matrix.T

    def sample(self) -> torch.Tensor:
        """Rollouts (inference mode) draw the correlated noise; the update's resampling (discarded) is plain."""
        if not torch.is_inference_mode_enabled():
            return super().sample()
        mean, std = self.mean, self.std
        return mean + std * self.noise(mean.shape[0]).to(mean.dtype)
