"""Exploration noise for muscle excitations: which rsl-rl distribution ``train.network.distribution`` names.

rsl-rl 5.5.1 ships three distributions that fit, chosen by ``class_name`` in the actor's ``distribution_cfg``:
``GaussianDistribution`` (state-independent std, coevo's original), ``HeteroscedasticGaussianDistribution``
(the std is a second head of the actor) and ``BetaDistribution`` over ``action_range`` (0, 1), whose samples are
excitations inside their range instead of Gaussian samples clipped at 0 and 1. rsl-rl has nothing for noise
correlated across muscles or in time, which the muscle-control literature finds decisive for over-actuated
bodies (independent noise per muscle mostly cancels between antagonists; Lattice, DEP-RL), so
:class:`CorrelatedGaussianDistribution` and :class:`LatticeDistribution` add it as ``Distribution`` subclasses,
not a fork; :class:`SigmoidGaussianDistribution` maps a Gaussian through MyoSuite's legacy muscle sigmoid (and
:class:`SquashedGaussianDistribution`, SAC's policy, through tanh first), and
:class:`SynergyGaussianDistribution` samples one excitation per group of muscles whose lengths move together
(DynSyn's representation, :mod:`coevo.morphology.synergy`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from rsl_rl.modules import BetaDistribution, GaussianDistribution, HeteroscedasticGaussianDistribution
from rsl_rl.modules.distribution import Distribution
from torch import nn
from torch.distributions import Normal

from coevo.experiment import NetworkConfig
from coevo.morphology.synergy import muscle_synergies, shipped_synergies

#: ``train.network.distribution`` → the class rsl-rl's actor builds.
CLASSES = {
    "gaussian": "rsl_rl.modules.GaussianDistribution",
    "heteroscedastic": "rsl_rl.modules.HeteroscedasticGaussianDistribution",
    "beta": "rsl_rl.modules.BetaDistribution",
    "correlated": "coevo.rl.exploration:CorrelatedGaussianDistribution",
    "lattice": "coevo.rl.exploration:LatticeDistribution",
    "sigmoid": "coevo.rl.exploration:SigmoidGaussianDistribution",
    "synergy": "coevo.rl.exploration:SynergyGaussianDistribution",
    "squashed": "coevo.rl.exploration:SquashedGaussianDistribution",
}
#: ``synergy`` with ``train.network.muscle_residual`` > 0.
RESIDUAL_SYNERGY = "coevo.rl.exploration:ResidualSynergyDistribution"


@functools.cache
def myoleg_synergies(n_groups: int) -> tuple[int, ...]:
    """The synergy group of each MyoLeg muscle (:func:`coevo.morphology.synergy.muscle_synergies`).

    The shipped table's grouping where it fits the model, else computed (once per process).
    """
    from coevo.sim.myoleg import load_model  # noqa: PLC0415 - the sim layer pulls in the env only when needed

    model = load_model()
    return tuple(shipped_synergies(model, n_groups) or muscle_synergies(model, n_groups))


def distribution_cfg(net: NetworkConfig) -> dict[str, Any]:
    """The actor's ``distribution_cfg`` for a network config."""
    cfg: dict[str, Any] = {"class_name": CLASSES[net.distribution]}
    if net.distribution == "beta":
        cfg["action_range"] = (0.0, 1.0)  # muscle excitations
        if net.beta_init_mean is not None:
            cfg.update(class_name="coevo.rl.exploration:MuscleBetaDistribution", init_mean=net.beta_init_mean)
    elif net.distribution == "heteroscedastic":
        cfg.update(init_std=net.init_noise_std, std_type="log")  # a log head cannot go negative
    elif net.distribution == "squashed":
        cfg["init_std"] = net.init_noise_std  # its log-std head is clamped as SB3's SAC clamps it
    else:
        cfg["init_std"] = net.init_noise_std
        if net.noise_std_max is not None:  # gaussian, correlated, sigmoid or synergy (checked)
            cfg["std_range"] = (1e-6, net.noise_std_max)  # rsl-rl clamps the std into this range
    if net.distribution == "synergy":
        cfg["groups"] = list(myoleg_synergies(net.muscle_groups))
        if net.muscle_residual > 0:
            cfg.update(class_name=RESIDUAL_SYNERGY, residual=net.muscle_residual)
    elif net.distribution == "lattice":
        cfg.update(
            latent_dim=net.noise_latent_dim,
            latent_share=net.noise_muscle_correlation,
            time_correlation=net.noise_time_correlation,
        )
    elif net.distribution == "correlated":
        cfg.update(
            time_correlation=net.noise_time_correlation,
            muscle_correlation=net.noise_muscle_correlation,
            synergies=net.noise_synergies,
        )
    return cfg


class MuscleBetaDistribution(BetaDistribution):
    """rsl-rl's Beta over excitations, started at a chosen mean excitation instead of about 0.5.

    rsl-rl starts every muscle near Beta(1.69, 1.69), a mean excitation of 0.5: a co-contracted, stiff body. Here the
    heads' biases start α at 1.1 (near its floor of 1, so the widest unimodal Beta of the mean) and β at
    α (1 − m) / m, so every muscle's mean excitation starts at ``init_mean`` m; the β head's weights start at zero
    as rsl-rl's do, the α head's keep their random start (muscles differ a little). Only the start changes.
    """

    ALPHA0 = 1.1

    def __init__(self, output_dim: int, action_range: tuple[float, float] = (0.0, 1.0), init_mean: float = 0.2) -> None:
        """``init_mean`` ∈ (0, 1): the mean excitation (in [0, 1], before ``action_range``) every muscle starts at."""
        super().__init__(output_dim, action_range=action_range)
        if not 0.0 < init_mean < 1.0:
            raise ValueError(f"init_mean must be in (0, 1), got {init_mean}")
        self.init_mean = float(init_mean)

    def init_mlp_weights(self, mlp: nn.Module) -> None:
        """Zero the β head (as rsl-rl) and set both heads' biases for the chosen mean."""
        super().init_mlp_weights(mlp)
        beta0 = self.ALPHA0 * (1.0 - self.init_mean) / self.init_mean

        def raw(value: float) -> float:  # softplus⁻¹(value − 1): the head's output that gives this parameter
            x = value - 1.0
            return x + math.log(-math.expm1(-x))

        with torch.no_grad():
            last = mlp[-2]
            last.bias[: self.output_dim] = raw(self.ALPHA0)
            last.bias[self.output_dim :] = raw(beta0)


class _Squash(nn.Module):
    """The excitation of a pre-activation: MyoSuite's legacy muscle mapping, as a module (for export)."""

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        return SigmoidGaussianDistribution.squash(u)


class SigmoidGaussianDistribution(GaussianDistribution):
    """A Gaussian over a pre-activation u, mapped to excitations by MyoSuite's legacy muscle sigmoid.

    ``a = 1 / (1 + exp(-GAIN (u - CENTRE)))`` with GAIN 5 and CENTRE 0.5 is what MyoSuite 1.x–2.x applied to every
    muscle action (``normalize_act``; MyoSuite 3's walk clips instead), so the published end-to-end anchors on
    ``myoLegWalk-v0`` learned through it. Here it is the policy's, not the env's: the actor emits excitations in
    (0, 1), every sampled value is a distinct excitation (none is clipped away, so noise below 0 is not wasted), and
    the env, its task and ``--in-myosuite`` see excitations as with any other distribution. The log-density is that
    of the excitation: the Gaussian at u = CENTRE + logit(a) / GAIN minus log |da/du|, a term that does not depend
    on the policy, so PPO's ratio is the Gaussian's. The entropy (the bonus) and the KL are the Gaussian's in u
    (KL is invariant under the bijection). float32 resolves a only to about u ≤ 3.8 (a = 1 − 6e-8); beyond, u is
    read as that bound, which is the same excitation.
    """

    GAIN = 5.0
    CENTRE = 0.5

    @classmethod
    def squash(cls, u: torch.Tensor) -> torch.Tensor:
        """Excitations of pre-activations."""
        return torch.sigmoid(cls.GAIN * (u - cls.CENTRE))

    @staticmethod
    def _resolved(a: torch.Tensor) -> torch.Tensor:
        """Excitations held inside what their dtype resolves, so that their logit is finite."""
        info = torch.finfo(a.dtype)
        return a.clamp(info.tiny, 1.0 - info.eps)

    @classmethod
    def unsquash(cls, a: torch.Tensor) -> torch.Tensor:
        """Pre-activations of excitations, the excitations held inside what the dtype resolves."""
        a = cls._resolved(a)
        return cls.CENTRE + (torch.log(a) - torch.log1p(-a)) / cls.GAIN

    def sample(self) -> torch.Tensor:
        """Excitations: a Gaussian draw of u, squashed."""
        return self.squash(super().sample())

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """The excitation of the mean pre-activation."""
        return self.squash(mlp_output)

    def as_deterministic_output_module(self) -> nn.Module:
        """The squash, for export."""
        return _Squash()

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """The log-density of excitations: the Gaussian's at their pre-activation, with the change of variables."""
        a = self._resolved(outputs)
        u = self.unsquash(a)
        log_jacobian = math.log(self.GAIN) + torch.log(a) + torch.log1p(-a)  # log da/du
        return self._distribution.log_prob(u).sum(dim=-1) - log_jacobian.sum(dim=-1)


class _TanhSigmoid(nn.Module):
    """The excitation of a pre-activation through tanh and the muscle sigmoid, as a module (for export)."""

    def forward(self, u: torch.Tensor) -> torch.Tensor:
        return SquashedGaussianDistribution.squash(u[..., 0, :])


class SquashedGaussianDistribution(HeteroscedasticGaussianDistribution):
    """SAC's policy as the published anchors ran it: a state-dependent Gaussian over u, then tanh, then the sigmoid.

    Stable-Baselines3's SAC squashes a Gaussian pre-activation u by tanh into an action a ∈ (−1, 1), and MyoSuite
    1.x–2.x mapped every action to an excitation by its muscle sigmoid, e = 1 / (1 + exp(−5 (a − 0.5))), so
    e ∈ (0.0006, 0.92). The actor's last layer gives u's mean and log-std (clamped to [−20, 2] as SB3 clamps it).
    SAC (:mod:`coevo.rl.sac`) learns in a, as SB3 does: :meth:`tanh_sample` draws a by the reparameterisation with
    its log-density. What the actor hands the env, what ``coevo eval`` runs and what it exports are excitations.
    """

    GAIN = SigmoidGaussianDistribution.GAIN
    CENTRE = SigmoidGaussianDistribution.CENTRE
    #: SB3's ``TanhBijector`` epsilon in log(1 − tanh(u)² + ε).
    EPS = 1e-6

    def __init__(self, output_dim: int, init_std: float = 1.0) -> None:
        """``init_std``: the std every excitation's u starts at (SB3's log-std head starts near 0: std ≈ 1)."""
        super().__init__(output_dim, init_std=init_std, std_range=(math.exp(-20.0), math.exp(2.0)), std_type="log")

    @classmethod
    def excitation(cls, a: torch.Tensor) -> torch.Tensor:
        """The excitations of actions in (−1, 1): MyoSuite's legacy muscle sigmoid."""
        return SigmoidGaussianDistribution.squash(a)

    @classmethod
    def squash(cls, u: torch.Tensor) -> torch.Tensor:
        """Excitations of pre-activations."""
        return cls.excitation(torch.tanh(u))

    def tanh_sample(self, mlp_output: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A reparameterised draw of actions a = tanh(u) and their log-density summed over the muscles (SB3's)."""
        self.update(mlp_output)
        u = self._distribution.rsample()
        a = torch.tanh(u)
        log_prob = self._distribution.log_prob(u).sum(dim=-1) - torch.log(1.0 - a.square() + self.EPS).sum(dim=-1)
        return a, log_prob

    def sample(self) -> torch.Tensor:
        """Excitations: a Gaussian draw of u, squashed."""
        return self.squash(self._distribution.sample())

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """The excitation of the mean pre-activation."""
        return self.squash(mlp_output[..., 0, :])

    def as_deterministic_output_module(self) -> nn.Module:
        """The squash of the mean, for export."""
        return _TanhSigmoid()

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """The log-density of excitations: the Gaussian's at their pre-activation, with both changes of variables."""
        eps = torch.finfo(outputs.dtype).eps
        e = SigmoidGaussianDistribution._resolved(outputs)
        a = SigmoidGaussianDistribution.unsquash(e).clamp(-1.0 + eps, 1.0 - eps)
        u = torch.atanh(a)
        log_jacobian = math.log(self.GAIN) + torch.log(e) + torch.log1p(-e) + torch.log1p(-a.square())  # log de/du
        return self._distribution.log_prob(u).sum(dim=-1) - log_jacobian.sum(dim=-1)


class _Broadcast(nn.Module):
    """Group values → muscle values (export-friendly)."""

    def __init__(self, group_of: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("group_of", group_of.clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., self.group_of]


class SynergyGaussianDistribution(GaussianDistribution):
    """A Gaussian over muscle groups: every muscle of a group gets its group's excitation (DynSyn's representation).

    The actor's MLP outputs one mean per group and the distribution holds one learned std per group, so the policy
    acts, and explores, in ``groups`` dimensions instead of one per muscle; the action handed to the env is the
    group excitation broadcast to the group's muscles, and nothing downstream (env, clipping, symmetry, evaluation)
    changes. Since an action is constant within each group, its group excitations are read back exactly from each
    group's first muscle, and PPO's log-probability, entropy and KL are the group Gaussian's. The grouping is a buffer,
    so a checkpoint carries the representation it was trained in. DynSyn's state-dependent per-muscle weights (±10 %
    around the group's excitation, late in training) are not modelled.
    """

    def __init__(self, output_dim: int, groups: Sequence[int], init_std: float = 1.0, **kwargs: Any) -> None:
        """``groups``: the group (0 … G − 1) of each of the ``output_dim`` muscles; every group non-empty."""
        ids = [int(g) for g in groups]
        if len(ids) != output_dim:
            raise ValueError(f"groups must name a group for each of the {output_dim} muscles, got {len(ids)}")
        n = max(ids) + 1
        if set(ids) != set(range(n)):
            raise ValueError(f"groups must number every group from 0 to {n - 1} with at least one muscle")
        super().__init__(n, init_std=init_std, **kwargs)
        self.output_dim = output_dim  # muscles; the Gaussian's dimension is the groups'
        self.register_buffer("group_of", torch.as_tensor(ids, dtype=torch.long))
        self.register_buffer("first_member", torch.as_tensor([ids.index(g) for g in range(n)], dtype=torch.long))

    def sample(self) -> torch.Tensor:
        """Group excitations drawn from the Gaussian, broadcast to the muscles."""
        return super().sample()[..., self.group_of]

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """The group means, broadcast to the muscles."""
        return mlp_output[..., self.group_of]

    def as_deterministic_output_module(self) -> nn.Module:
        """The broadcast, for export."""
        return _Broadcast(self.group_of)

    @property
    def input_dim(self) -> int:
        """The actor's MLP outputs one mean per group."""
        return self.first_member.numel()

    @property
    def mean(self) -> torch.Tensor:
        """Each muscle's mean excitation (its group's)."""
        return self._distribution.mean[..., self.group_of]  # type: ignore[union-attr]

    @property
    def std(self) -> torch.Tensor:
        """Each muscle's std (its group's)."""
        return self._distribution.stddev[..., self.group_of]  # type: ignore[union-attr]

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(group mean, group std): what the rollout storage keeps and the KL compares."""
        return (self._distribution.mean, self._distribution.stddev)  # type: ignore[union-attr]

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """The group Gaussian's log-density at the action's group excitations."""
        return self._distribution.log_prob(outputs[..., self.first_member]).sum(dim=-1)  # type: ignore[union-attr]


class _GroupPlusResidual(nn.Module):
    """Group means and per-muscle offsets → muscle means (export-friendly)."""

    def __init__(self, group_of: torch.Tensor, bound: float) -> None:
        super().__init__()
        self.register_buffer("group_of", group_of.clone())
        self.n_groups = int(group_of.max()) + 1
        self.bound = bound

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[..., : self.n_groups][..., self.group_of] + self.bound * torch.tanh(x[..., self.n_groups :])


class ResidualSynergyDistribution(SynergyGaussianDistribution):
    """Muscle synergies with a small per-muscle residual: each muscle may leave its group's excitation a little.

    DynSyn (He et al. 2024) lets each muscle weigh its group's excitation by a state-dependent ±10 %; here, additively,
    the actor's MLP outputs the group means and one offset per muscle, and with ``r = residual``

        a_m = μ_g(m) + r tanh(δ_m) + σ_g(m) ε_g(m) + r ε_m,    so    a ~ N(μ, P diag(σ_g²) Pᵀ + r² I)

    with ``P`` the fixed group membership. The offsets' weights start at zero, so the policy starts as the pure
    synergy one; the group stds are learned as there (and capped by ``std_range``), the muscles' own noise stays at
    ``r``, out of the entropy bonus's reach. The covariance is block-diagonal by group, each block ``r² I + σ_g² 11ᵀ``,
    so PPO's log-probability and entropy are exact in closed form (matrix determinant lemma, Sherman–Morrison). The KL
    (only the adaptive schedule reads it) is the inherited Gaussian one, between the products of the marginals that
    ``params`` hands the storage.
    """

    def __init__(
        self, output_dim: int, groups: Sequence[int], init_std: float = 1.0, residual: float = 0.1, **kwargs: Any
    ) -> None:
        """``residual`` r > 0: the bound of each muscle's mean offset and the std of its own noise."""
        super().__init__(output_dim, groups, init_std=init_std, **kwargs)
        if not residual > 0:
            raise ValueError(f"residual must be positive, got {residual}")
        self.residual = float(residual)
        self.register_buffer("group_size", torch.bincount(self.group_of).to(torch.get_default_dtype()))
        self._mean: torch.Tensor | None = None

    def update(self, mlp_output: torch.Tensor) -> None:
        """The group Gaussian from the first outputs, the muscle means with their bounded offsets."""
        super().update(mlp_output[..., : self.first_member.numel()])
        self._mean = self.deterministic_output(mlp_output)

    def init_mlp_weights(self, mlp: nn.Module) -> None:
        """The offsets start at zero: the policy starts as the pure synergy one."""
        last = [m for m in mlp.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight[self.first_member.numel() :].zero_()
            last.bias[self.first_member.numel() :].zero_()

    def _group_var(self) -> torch.Tensor:
        return self._distribution.stddev**2  # type: ignore[union-attr]

    def sample(self) -> torch.Tensor:
        """Group noise broadcast to the muscles, plus each muscle's own."""
        group_noise = self._distribution.sample() - self._distribution.mean  # type: ignore[union-attr]
        return self._mean + group_noise[..., self.group_of] + self.residual * torch.randn_like(self._mean)

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """Each muscle's mean: its group's plus its bounded offset."""
        n = self.first_member.numel()
        return mlp_output[..., :n][..., self.group_of] + self.residual * torch.tanh(mlp_output[..., n:])

    def as_deterministic_output_module(self) -> nn.Module:
        """The composition, for export."""
        return _GroupPlusResidual(self.group_of, self.residual)

    @property
    def input_dim(self) -> int:
        """The actor's MLP outputs the group means, then the muscles' offsets."""
        return self.first_member.numel() + self.output_dim

    @property
    def mean(self) -> torch.Tensor:
        """Each muscle's mean excitation."""
        return self._mean

    @property
    def std(self) -> torch.Tensor:
        """Each muscle's marginal std, √(σ_g² + r²)."""
        return (self._group_var()[..., self.group_of] + self.residual**2).sqrt().expand_as(self._mean)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(mean, marginal std) per muscle: what the rollout storage keeps."""
        return (self.mean, self.std)

    def _half_logdet(self) -> torch.Tensor:
        r2 = self.residual**2
        return 0.5 * (self.output_dim * math.log(r2) + torch.log1p(self.group_size * self._group_var() / r2).sum(-1))

    @property
    def entropy(self) -> torch.Tensor:
        """The block-diagonal Gaussian's entropy."""
        value = self._half_logdet() + 0.5 * self.output_dim * (1.0 + math.log(2 * math.pi))
        return value.expand(self._mean.shape[:-1])

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """The exact log-density: per group block, Σ⁻¹ = (I − σ_g² 11ᵀ / (r² + n_g σ_g²)) / r²."""
        r2, var = self.residual**2, self._group_var()
        x = outputs - self._mean
        sums = torch.zeros(*x.shape[:-1], self.group_size.numel(), dtype=x.dtype).index_add_(-1, self.group_of, x)
        quad = ((x**2).sum(-1) - (var / (r2 + self.group_size * var) * sums**2).sum(-1)) / r2
        return -0.5 * quad - self._half_logdet() - 0.5 * self.output_dim * math.log(2 * math.pi)


def ar1_step(x: torch.Tensor | None, shape: tuple[int, ...], rho: float) -> torch.Tensor:
    """The next value of unit-variance AR(1) noise, ``rho x + sqrt(1 - rho²) ξ``; a fresh draw for a new shape."""
    fresh = torch.randn(shape)
    if x is None or x.shape != shape:
        return fresh  # the stationary distribution
    return rho * x + math.sqrt(1.0 - rho**2) * fresh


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

    def noise(self, batch: int) -> torch.Tensor:
        """The next rollout noise ``eps`` (batch, muscles), advancing the AR(1) state."""
        self._u = ar1_step(self._u, (batch, self.output_dim), self.rho)
        self._v = ar1_step(self._v, (batch, self.synergy_matrix.shape[1]), self.rho)
        return math.sqrt(1.0 - self.c) * self._u + math.sqrt(self.c) * self._v @ self.synergy_matrix.T

    def sample(self) -> torch.Tensor:
        """Rollouts (inference mode) draw the correlated noise; the update's resampling (discarded) is plain."""
        if not torch.is_inference_mode_enabled():
            return super().sample()
        mean, std = self.mean, self.std
        return mean + std * self.noise(mean.shape[0]).to(mean.dtype)


class LatticeDistribution(Distribution):
    """Latent exploration (Lattice, Chiappa et al. 2023): noise in the actor's latent, mapped by its own last layer.

    So exploration follows the synergies the policy uses instead of random ones. The actor's MLP ends in a latent
    ``h`` of ``latent_dim`` values; this distribution holds the last layer ``W`` (the mean is ``W h + b``) and two
    learned noise scales, one per latent unit and one per muscle:

        a = W (h + σ_lat ⊙ ε_lat) + b + σ_mus ⊙ ε_mus,    so    a ~ N(W h + b, W diag(σ_lat²) Wᵀ + diag(σ_mus²))

    a full-covariance Gaussian whose covariance is state-independent: one 80 × 80 Cholesky factor per forward pass
    serves every row, and PPO's log-probability and entropy are exact. During rollouts ε_lat and ε_mus are AR(1)
    processes with coefficient ``time_correlation`` and unit variance, so the noise also drifts in time while every
    action's marginal stays exactly that Gaussian. ``latent_share`` is the part of each muscle's initial noise variance
    that comes through the latent; the muscle's initial total std is ``init_std``.
    """

    def __init__(
        self,
        output_dim: int,
        init_std: float = 0.5,
        latent_dim: int = 128,
        latent_share: float = 0.5,
        time_correlation: float = 0.0,
    ) -> None:
        """``latent_dim`` the actor's latent size, ``latent_share`` ∈ [0, 1), ``time_correlation`` ρ ∈ [0, 1)."""
        super().__init__(output_dim)
        if not 0.0 <= time_correlation < 1.0:
            raise ValueError(f"time_correlation must be in [0, 1), got {time_correlation}")
        if not 0.0 <= latent_share < 1.0:
            raise ValueError(f"latent_share must be in [0, 1), got {latent_share}")
        self.latent_dim = int(latent_dim)
        self.rho = float(time_correlation)
        self.head = nn.Linear(self.latent_dim, output_dim)
        with torch.no_grad():
            rows = (self.head.weight**2).sum(dim=1).mean()  # |W_i|² on average: the latent noise's gain per muscle
        lat = init_std * math.sqrt(latent_share / float(rows)) if latent_share > 0 else 1e-6
        self.log_std_latent = nn.Parameter(torch.full((self.latent_dim,), math.log(lat)))
        self.log_std_muscle = nn.Parameter(torch.full((output_dim,), math.log(init_std * math.sqrt(1 - latent_share))))
        self._mean: torch.Tensor | None = None
        self._tril: torch.Tensor | None = None
        self._factor: torch.Tensor | None = None
        self._half_logdet: torch.Tensor | None = None
        self._std: torch.Tensor | None = None
        self._lat: torch.Tensor | None = None
        self._mus: torch.Tensor | None = None

    def update(self, mlp_output: torch.Tensor) -> None:
        """The mean from the latent, and the covariance's Cholesky factor (one for every row)."""
        self._mean = self.head(mlp_output)
        factor = self.head.weight * self.log_std_latent.exp()  # muscles × latent
        cov = factor @ factor.T + torch.diag(self.log_std_muscle.exp() ** 2)
        self._tril = torch.linalg.cholesky(cov)
        self._half_logdet = self._tril.diagonal().log().sum()  # ½ log|Σ|, for the entropy and the log-density
        self._factor = factor
        self._std = cov.diagonal().sqrt().expand_as(self._mean)

    def sample(self) -> torch.Tensor:
        """Rollouts (inference mode) draw the time-correlated noise; elsewhere a plain draw of the same Gaussian."""
        mean = self._mean
        if not torch.is_inference_mode_enabled():
            return mean + torch.randn_like(mean) @ self._tril.T
        self._lat = ar1_step(self._lat, (mean.shape[0], self.latent_dim), self.rho)
        self._mus = ar1_step(self._mus, tuple(mean.shape), self.rho)
        return mean + self._lat.to(mean.dtype) @ self._factor.T + self._mus.to(mean.dtype) * self.log_std_muscle.exp()

    def deterministic_output(self, mlp_output: torch.Tensor) -> torch.Tensor:
        """The mean: the last layer applied to the latent."""
        return self.head(mlp_output)

    def as_deterministic_output_module(self) -> nn.Module:
        """The last layer, for export."""
        return self.head

    @property
    def input_dim(self) -> int:
        """The actor's MLP outputs the latent."""
        return self.latent_dim

    @property
    def mean(self) -> torch.Tensor:
        """The mean excitation (batch, muscles)."""
        return self._mean

    @property
    def std(self) -> torch.Tensor:
        """Each muscle's marginal std (batch, muscles)."""
        return self._std

    @property
    def entropy(self) -> torch.Tensor:
        """The Gaussian's entropy (the same for every row)."""
        value = self._half_logdet + 0.5 * self.output_dim * (1.0 + math.log(2 * math.pi))
        return value.expand(self._mean.shape[0])

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """(mean, marginal std): what the rollout storage keeps per transition."""
        return (self._mean, self._std)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """The exact log-density under the full covariance."""
        diff = (outputs - self._mean).T  # muscles × batch
        white = torch.linalg.solve_triangular(self._tril, diff, upper=False)
        return -0.5 * (white**2).sum(dim=0) - self._half_logdet - 0.5 * self.output_dim * math.log(2 * math.pi)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL between the product of the marginals (what the storage keeps): only the adaptive schedule reads it."""
        old_mean, old_std = old_params
        new_mean, new_std = new_params
        return torch.distributions.kl_divergence(Normal(old_mean, old_std), Normal(new_mean, new_std)).sum(dim=-1)


#: Gauss–Hermite nodes and weights for the sigmoid's expectation (32 nodes: exact to float32 for these widths).
_HERMITE = tuple(torch.as_tensor(x, dtype=torch.float64) for x in np.polynomial.hermite.hermgauss(32))


def clipped_gaussian_mean(mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """E[clip(x, 0, 1)] for x ~ N(mean, std²), elementwise: the excitation a clipping env applies, on average.

    E[clip(x, 0, 1)] = ∫₀¹ P(x > t) dt = 1 − std · (G(z₁) − G(z₀)), z_t = (t − mean) / std, with G the integral
    of the normal cdf, G(z) = z Φ(z) + φ(z).
    """
    normal = Normal(torch.zeros((), dtype=mean.dtype), torch.ones((), dtype=mean.dtype))

    def integral(z: torch.Tensor) -> torch.Tensor:
        return z * normal.cdf(z) + normal.log_prob(z).exp()

    return (1.0 - std * (integral((1.0 - mean) / std) - integral(-mean / std))).clamp(0.0, 1.0)


def expected_excitation(distribution: Distribution, mlp_output: torch.Tensor) -> torch.Tensor:
    """The mean excitation the env applies under the policy's noise, for the actor's MLP output (batch, muscles).

    A deterministic policy that is the noisy policy's average, unlike the mean of a Gaussian whose samples the env
    clips: with most of the mass below 0 (PPO pushes the means there and grows the std) the clipped mean leaves a
    muscle off that the noisy policy fires through the tail. Gaussian distributions (rsl-rl's, heteroscedastic,
    correlated and lattice, whose marginals these are): E[clip(x, 0, 1)]; the sigmoid and the squashed one: E[squash(u)]
    by Gauss–Hermite quadrature; Beta: its mean, which is in range already.
    """
    if isinstance(distribution, BetaDistribution):
        return distribution.deterministic_output(mlp_output)
    distribution.update(mlp_output)
    mean, std = distribution.mean, distribution.std.expand_as(distribution.mean)
    if isinstance(distribution, (SigmoidGaussianDistribution, SquashedGaussianDistribution)):
        nodes, weights = (t.to(mean.dtype) for t in _HERMITE)
        u = mean[..., None] + math.sqrt(2.0) * std[..., None] * nodes
        return (distribution.squash(u) * weights).sum(dim=-1) / math.sqrt(math.pi)
    return clipped_gaussian_mean(mean, std)
