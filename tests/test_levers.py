"""The learning levers: action distributions, correlated noise and the MyoLeg mirror, on the real model and runner."""

import json
import math
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pandas as pd
import pytest
import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import BetaDistribution, GaussianDistribution, HeteroscedasticGaussianDistribution
from tensordict import TensorDict
from test_train import TINY as TRAIN_TINY

from coevo.cli import main
from coevo.errors import InputError
from coevo.experiment import load
from coevo.morphology.synergy import SHIPPED as SYNERGIES
from coevo.morphology.synergy import muscle_synergies, shipped_synergies, synergy_table, write_shipped_synergies
from coevo.results import store
from coevo.rl import checkpoint
from coevo.rl.evaluate import evaluate, load_controller
from coevo.rl.exploration import (
    CorrelatedGaussianDistribution,
    LatticeDistribution,
    ResidualSynergyDistribution,
    SigmoidGaussianDistribution,
    SynergyGaussianDistribution,
    clipped_gaussian_mean,
    distribution_cfg,
    expected_excitation,
    myoleg_synergies,
)
from coevo.rl.train import train
from coevo.sim.assist import AssistConfig
from coevo.sim.mirror import augment, myoleg_mirror
from coevo.sim.myoleg import load_model
from coevo.sim.task import TaskConfig, WalkTask
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

# test_train's tiny budget, checkpointing every iteration and with one hidden layer.
TINY = [*TRAIN_TINY, "train.checkpoint_every=1", "train.network.actor_hidden=[32]", "train.network.critic_hidden=[32]"]
OLD_RUN = Path(__file__).parent / "data" / "gaussian-before-levers"


def _gather(d: mujoco.MjData) -> dict[str, np.ndarray]:
    names = ("qpos", "qvel", "xipos", "cvel", "xpos", "xquat", "actuator_length", "actuator_velocity")
    state = {n: getattr(d, n)[None].copy() for n in names}
    state.update(actuator_force=d.actuator_force[None].copy(), act=d.act[None].copy())
    return state


@pytest.fixture(scope="module")
def walked():
    """A MyoLeg state off its keyframe: 40 control steps of random excitation from the reset pose."""
    m = load_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 2)
    rng = np.random.default_rng(3)
    for _ in range(40):
        d.ctrl[:] = rng.uniform(0, 1, m.nu)
        mujoco.mj_step(m, d, 10)
    mujoco.mj_forward(m, d)  # positions of the state reached, not of the last step's start
    return m, d


# -- the mirror --------------------------------------------------------------------------------------------------


def test_mirroring_twice_is_the_identity(walked):
    m, d = walked
    mirror = myoleg_mirror()
    task = WalkTask(m, TaskConfig(), "walk")
    obs = torch.as_tensor(task.observe(_gather(d), np.array([13]))[0])
    assert torch.equal(mirror.policy(mirror.policy(obs)), obs)
    assert not torch.allclose(mirror.policy(obs), obs)  # it does something
    a = torch.rand(5, m.nu)
    assert torch.equal(mirror.actions(mirror.actions(a)), a)
    design = torch.rand(5, m.nu * 3)
    assert torch.equal(mirror.design(mirror.design(design)), design)
    qpos, qvel = mirror.state(*mirror.state(d.qpos, d.qvel))
    np.testing.assert_allclose(qpos, d.qpos, atol=1e-12)
    np.testing.assert_allclose(qvel, d.qvel, atol=1e-12)


def test_the_mirror_swaps_left_and_right(muscle_names):
    mirror = myoleg_mirror()
    for i, name in enumerate(muscle_names):
        other = muscle_names[mirror.muscles[i]]
        assert other[:-2] == name[:-2] and {other[-2:], name[-2:]} == {"_r", "_l"}
    # A body with a stronger right leg mirrors to one with a stronger left leg.
    triads = np.ones((len(muscle_names), 3))
    triads[[n.endswith("_r") for n in muscle_names], 0] = 1.4
    mirrored = mirror.design(torch.as_tensor(triads.reshape(-1))).reshape(-1, 3).numpy()
    assert (mirrored[[n.endswith("_l") for n in muscle_names], 0] == 1.4).all()
    assert (mirrored[[n.endswith("_r") for n in muscle_names], 0] == 1.0).all()


def test_the_state_of_a_mirrored_simulation_is_the_mirror_of_the_state(walked):
    """Observing the mirrored state (qpos, qvel, activations, half a gait period later) gives the mirrored obs.

    Joint states and activations agree exactly, positions to float rounding; forces to a fraction of a percent.
    """
    m, d = walked
    mirror = myoleg_mirror()
    task = WalkTask(m, TaskConfig(), "walk")
    steps = np.array([13])
    obs = task.observe(_gather(d), steps)[0]
    twin = mujoco.MjData(m)
    twin.qpos[:], twin.qvel[:] = mirror.state(d.qpos, d.qvel)
    twin.act[:] = d.act[mirror.muscles]
    mujoco.mj_forward(m, twin)
    twin_obs = task.observe(_gather(twin), mirror.phase_steps(steps))[0]
    expected = mirror.policy(torch.as_tensor(obs)).numpy()
    at = task.layout
    for key in ("qpos_without_xy", "qvel", "phase_var", "act"):
        np.testing.assert_array_equal(twin_obs[0, at[key]], expected[0, at[key]], err_msg=key)
    for key in ("com_vel", "torso_angle", "feet_heights", "height", "feet_rel_positions", "muscle_length"):
        np.testing.assert_allclose(twin_obs[0, at[key]], expected[0, at[key]], atol=1e-5, err_msg=key)
    force = at["muscle_force"]
    np.testing.assert_allclose(twin_obs[0, force], expected[0, force], atol=0.05 * np.abs(expected[0, force]).max())
    # And the reward, which MyoSuite defines symmetrically, is the mirror's too.
    q, q_twin = task.observe(_gather(d), steps)[1], task.observe(_gather(twin), mirror.phase_steps(steps))[1]
    done = np.zeros(1, bool)
    r = task.reward(task.reward_terms(_gather(d), q, done))
    r_twin = task.reward(task.reward_terms(_gather(twin), q_twin, done))
    np.testing.assert_allclose(r_twin, r, atol=5e-3)  # the keyframe faces -y to 0.05°: the balance term sees that


def test_a_mirrored_simulation_stays_the_mirror_under_mirrored_excitations(walked):
    m, d = walked
    mirror = myoleg_mirror()
    a, b = mujoco.MjData(m), mujoco.MjData(m)
    a.qpos[:], a.qvel[:], a.act[:] = d.qpos, d.qvel, d.act
    b.qpos[:], b.qvel[:] = mirror.state(d.qpos, d.qvel)
    b.act[:] = d.act[mirror.muscles]
    rng = np.random.default_rng(0)
    for _ in range(5):
        a.ctrl[:] = rng.uniform(0, 1, m.nu)
        b.ctrl[:] = a.ctrl[mirror.muscles]
        mujoco.mj_step(m, a, 10)
        mujoco.mj_step(m, b, 10)
    qpos, _ = mirror.state(a.qpos, a.qvel)
    np.testing.assert_allclose(b.qpos[7:], qpos[7:], atol=0.02)  # joint angles (rad), after 50 ms
    np.testing.assert_allclose(b.act, a.act[mirror.muscles], atol=1e-9)


def test_augment_appends_the_mirrored_batch():
    mirror = myoleg_mirror()
    obs = TensorDict({"policy": torch.rand(6, 403), "design": torch.rand(6, 240)}, batch_size=[6])
    actions = torch.rand(6, 80)
    out_obs, out_act = augment(None, obs, actions)
    assert out_obs.batch_size[0] == 12 and out_act.shape == (12, 80)
    assert torch.equal(out_obs["policy"][:6], obs["policy"])
    assert torch.equal(out_obs["policy"][6:], mirror.policy(obs["policy"]))
    assert torch.equal(out_act[6:], mirror.actions(actions))
    assert augment(None, None, actions)[0] is None and augment(None, obs, None)[1] is None


# -- distributions -----------------------------------------------------------------------------------------------


def test_correlated_noise_has_unit_marginals_and_the_asked_correlations():
    torch.manual_seed(0)
    dist = CorrelatedGaussianDistribution(80, init_std=1.0, time_correlation=0.9, muscle_correlation=0.6, synergies=4)
    with torch.inference_mode():
        eps = torch.stack([dist.noise(64) for _ in range(400)])  # (time, env, muscle)
    assert abs(float(eps.std()) - 1.0) < 0.05
    lag = float((eps[1:] * eps[:-1]).mean() / (eps**2).mean())
    assert abs(lag - 0.9) < 0.03
    flat = eps.reshape(-1, 80)
    corr = torch.corrcoef(flat.T)
    off = corr[~torch.eye(80, dtype=bool)].abs().mean()
    assert off > 0.2  # muscles share noise through 4 synergies
    white = CorrelatedGaussianDistribution(80, init_std=1.0)
    with torch.inference_mode():
        w = torch.stack([white.noise(64) for _ in range(200)])
    assert abs(float((w[1:] * w[:-1]).mean())) < 0.02
    assert torch.corrcoef(w.reshape(-1, 80).T)[~torch.eye(80, dtype=bool)].abs().mean() < 0.05


def test_lattice_is_the_gaussian_its_log_probability_says_and_drifts_in_time():
    torch.manual_seed(0)
    lattice = LatticeDistribution(80, init_std=0.5, latent_dim=32, latent_share=0.5, time_correlation=0.9)
    latent = torch.randn(6, 32)
    lattice.update(latent)
    cov = (lattice._tril @ lattice._tril.T).detach()
    exact = torch.distributions.MultivariateNormal(lattice.mean, covariance_matrix=cov)
    x = lattice.sample()
    torch.testing.assert_close(lattice.log_prob(x), exact.log_prob(x), atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(lattice.entropy, exact.entropy(), atol=1e-4, rtol=1e-5)
    torch.testing.assert_close(lattice.std[0], cov.diagonal().sqrt())
    # Each muscle starts at init_std; the latent's share makes the muscles' noise correlated.
    torch.testing.assert_close(lattice.std[0], torch.full((80,), 0.5), atol=0.1, rtol=0)
    corr = cov / torch.outer(cov.diagonal().sqrt(), cov.diagonal().sqrt())
    assert corr[~torch.eye(80, dtype=bool)].abs().mean() > 0.05
    # Rollouts (inference mode): the same marginal Gaussian, with lag-1 correlation rho.
    with torch.inference_mode():
        lattice.update(torch.zeros(1000, 32))
        draws = torch.stack([lattice.sample() for _ in range(60)]) - lattice.mean
    assert abs(float((draws[1:] * draws[:-1]).mean() / (draws**2).mean()) - 0.9) < 0.02
    empirical = draws.reshape(-1, 80).T.cov()
    assert float((empirical - cov).abs().max()) < 0.1 * float(cov.diagonal().mean())


def test_sigmoid_excitations_have_the_density_of_a_squashed_gaussian():
    from torch.distributions import AffineTransform, Normal, SigmoidTransform, TransformedDistribution

    torch.manual_seed(0)
    dist = SigmoidGaussianDistribution(80, init_std=0.5)
    mean = torch.randn(16, 80)
    dist.update(mean)
    a = dist.sample()
    assert a.min() >= 0.0 and a.max() <= 1.0 and a.dtype == torch.float32
    # MyoSuite's legacy mapping a = sigmoid(5 (u - 0.5)), u ~ N(mean, std): torch's own change of variables agrees.
    g, c = SigmoidGaussianDistribution.GAIN, SigmoidGaussianDistribution.CENTRE
    ref = TransformedDistribution(Normal(mean, dist.std), [AffineTransform(-g * c, g), SigmoidTransform()])
    torch.testing.assert_close(dist.log_prob(a), ref.log_prob(a).sum(dim=-1), atol=1e-3, rtol=1e-5)
    torch.testing.assert_close(dist.deterministic_output(mean), 1.0 / (1.0 + torch.exp(-5.0 * (mean - 0.5))))
    inside = mean.clamp(-3.0, 3.0)  # float32 resolves excitations up to u ≈ 3.8 (a = 1 - 6e-8)
    torch.testing.assert_close(SigmoidGaussianDistribution.unsquash(dist.deterministic_output(inside)), inside,
                               atol=2e-3, rtol=1e-4)  # fmt: skip
    # Excitations float32 rounds to 0 or 1 have a finite density (read at the bound), so PPO's ratio stays finite.
    assert torch.isfinite(dist.log_prob(torch.cat([torch.zeros(8, 80), torch.ones(8, 80)]))).all()


def test_synergies_tie_muscles_whose_lengths_move_together_and_mirror_left_onto_right(muscle_names):
    groups = np.array(myoleg_synergies(40))
    assert sorted(set(groups.tolist())) == list(range(40))
    index = {n: i for i, n in enumerate(muscle_names)}
    group = {n: groups[i] for n, i in index.items()}
    # Mirrored: a left muscle is in its right partner's group, 20 on.
    assert all(group[n[:-2] + "_l"] == group[n] + 20 for n in muscle_names if n.endswith("_r"))
    # Anatomy the lengths find: the vasti move together, and apart from their antagonists the hamstrings.
    assert group["vaslat_r"] == group["vasmed_r"] == group["vasint_r"]
    assert group["gaslat_r"] == group["gasmed_r"]
    assert group["bflh_r"] != group["vaslat_r"] and group["tibant_r"] != group["soleus_r"]
    # One group per muscle at 80; an odd count is refused.
    assert sorted(muscle_synergies(load_model(), 80, samples=500)) == list(range(80))
    with pytest.raises(InputError, match="even number"):
        muscle_synergies(load_model(), 7, samples=500)


def test_the_shipped_synergies_are_the_groupings_myolegs_lengths_give_and_only_serve_that_model(tmp_path):
    model = load_model()
    # The writer, from one sampling on this machine, gives the shipped file byte for byte: every even group count.
    made = json.loads(write_shipped_synergies(model, tmp_path / "table.json").read_text())
    assert (tmp_path / "table.json").read_bytes() == SYNERGIES.read_bytes()
    assert sorted(map(int, made["groups"])) == list(range(2, 81, 2))
    assert all(shipped_synergies(model, int(n)) == groups for n, groups in made["groups"].items())
    assert myoleg_synergies(40) == tuple(made["groups"]["40"])  # what every synergy actor gets
    assert synergy_table(model, samples=500)[40] == muscle_synergies(model, 40, samples=500)  # one cut, as computed
    # Made otherwise (sampling settings, timestep, muscles): not this table's, so computed instead.
    assert shipped_synergies(model, 40, seed=1) is None and shipped_synergies(model, 40, samples=500) is None
    model.opt.timestep *= 2
    assert shipped_synergies(model, 40) is None


def test_synergy_actions_are_constant_within_groups_and_have_the_group_gaussians_density(muscle_names):
    torch.manual_seed(0)
    groups = torch.as_tensor(myoleg_synergies(40))
    dist = SynergyGaussianDistribution(80, groups=groups.tolist(), init_std=0.7)
    assert dist.input_dim == 40
    mean = torch.randn(16, 40)
    dist.update(mean)
    a = dist.sample()
    assert a.shape == (16, 80)
    for g in range(40):  # every muscle of a group gets the group's excitation
        members = a[:, groups == g]
        assert torch.equal(members, members[:, :1].expand_as(members))
    first = [int(torch.nonzero(groups == g)[0]) for g in range(40)]
    group_normal = torch.distributions.Normal(mean, 0.7)
    torch.testing.assert_close(dist.log_prob(a), group_normal.log_prob(a[:, first]).sum(-1))
    torch.testing.assert_close(dist.entropy, group_normal.entropy().sum(-1))
    assert torch.equal(dist.deterministic_output(mean), mean[:, groups]) and torch.equal(dist.mean, mean[:, groups])
    # A mirrored action is still one of the representation's (rsl-rl's symmetry extension mirrors stored actions).
    mirrored = myoleg_mirror().actions(a)
    for g in range(40):
        members = mirrored[:, groups == g]
        assert torch.equal(members, members[:, :1].expand_as(members))
    # With a group per muscle it is rsl-rl's Gaussian.
    own = SynergyGaussianDistribution(80, groups=list(range(80)), init_std=0.7)
    plain = GaussianDistribution(80, init_std=0.7)
    x = torch.randn(16, 80)
    own.update(x)
    plain.update(x)
    torch.testing.assert_close(own.log_prob(x + 0.3), plain.log_prob(x + 0.3))
    with pytest.raises(ValueError, match="every group"):
        SynergyGaussianDistribution(80, groups=[0] * 40 + [2] * 40)


def test_the_synergy_residual_is_the_block_gaussian_and_starts_as_the_pure_synergy_policy():
    torch.manual_seed(0)
    groups = torch.as_tensor(myoleg_synergies(40))
    dist = ResidualSynergyDistribution(80, groups=groups.tolist(), init_std=0.6, residual=0.1).double()
    assert dist.input_dim == 40 + 80
    group_std = torch.linspace(0.2, 0.9, 40, dtype=torch.float64)  # a different std per group
    with torch.no_grad():
        dist.std_param.copy_(group_std)
    out = torch.randn(8, 120, dtype=torch.float64)
    dist.update(out)
    mean = out[:, :40][:, groups] + 0.1 * torch.tanh(out[:, 40:])
    member = torch.nn.functional.one_hot(groups, 40).to(torch.float64)  # P: muscles × groups
    cov = member @ torch.diag(group_std**2) @ member.T + 0.01 * torch.eye(80, dtype=torch.float64)
    exact = torch.distributions.MultivariateNormal(mean, covariance_matrix=cov)
    a = dist.sample()
    torch.testing.assert_close(dist.log_prob(a), exact.log_prob(a))
    torch.testing.assert_close(dist.entropy, exact.entropy())
    torch.testing.assert_close(dist.std, cov.diagonal().sqrt().expand(8, 80))
    assert torch.equal(dist.deterministic_output(out), mean) and torch.equal(dist.mean, mean)
    # Draws have that covariance: muscles of a group share their group's noise, and leave it by the residual only.
    dist.update(torch.zeros(20_000, 120, dtype=torch.float64))
    draws = dist.sample()
    torch.testing.assert_close(torch.cov(draws.T), cov, atol=0.02, rtol=0.0)
    # In an actor, the offsets start at zero: the mean is the pure synergy policy's.
    net = load("ppo", ["train.network.distribution=synergy", "train.network.muscle_residual=0.1"]).train.network
    obs = TensorDict({"policy": torch.randn(4, 12)}, batch_size=[4])
    actor = MLPModel(obs, {"actor": ["policy"]}, "actor", 80, [16], distribution_cfg=distribution_cfg(net))
    assert isinstance(actor.distribution, ResidualSynergyDistribution)
    raw = actor.mlp(obs["policy"])
    assert torch.equal(raw[:, 40:], torch.zeros(4, 80))
    assert torch.equal(actor(obs), raw[:, :40][:, groups])
    with pytest.raises(ValueError, match="positive"):
        ResidualSynergyDistribution(80, groups=groups.tolist(), residual=0.0)


@pytest.mark.parametrize(
    "make",
    [
        lambda: GaussianDistribution(80, init_std=1.4),
        lambda: SynergyGaussianDistribution(80, groups=[i // 2 for i in range(80)], init_std=1.2),
        lambda: ResidualSynergyDistribution(80, groups=[i // 2 for i in range(80)], init_std=1.2, residual=0.2),
        lambda: HeteroscedasticGaussianDistribution(80, init_std=0.8, std_type="log"),
        lambda: SigmoidGaussianDistribution(80, init_std=0.6),
        lambda: LatticeDistribution(80, init_std=0.9, latent_dim=32, latent_share=0.5),
        lambda: BetaDistribution(80, action_range=(0.0, 1.0)),
    ],
    ids=["Gaussian", "SynergyGaussian", "ResidualSynergy", "Heteroscedastic", "SigmoidGaussian", "Lattice", "Beta"],
)
def test_the_expected_excitation_is_the_mean_of_what_the_env_applies(make):
    # Built after the seed: a lattice's random projection would otherwise hang on what the collection ran before.
    torch.manual_seed(0)
    dist = make()
    mlp_output = torch.randn(6, *np.atleast_1d(dist.input_dim))
    expected = expected_excitation(dist, mlp_output).detach()
    assert expected.shape == (6, 80) and expected.min() >= 0.0 and expected.max() <= 1.0
    dist.update(mlp_output)
    draws = torch.stack([dist.sample() for _ in range(20_000)]).clamp(0.0, 1.0).detach()  # the env clips
    # Each of the 480 means within 5 of its own standard errors (all of them by chance: p ~ 3e-4), plus 1e-4 for a
    # muscle whose draws never left a bound (a zero standard error, while its exact mean is a hair off the bound); a
    # bias of the size a wrong std gives (~0.05) is ~15 standard errors.
    error = (expected - draws.mean(dim=0)).abs()
    standard_error = draws.std(dim=0) / math.sqrt(len(draws))
    assert (error <= 5.0 * standard_error + 1e-4).all(), f"worst: {(error / (standard_error + 1e-9)).max():.1f} se"
    # It is the noisy policy's average, not its clipped mean (which switches most of a wide Gaussian's muscles off).
    if isinstance(dist, (GaussianDistribution, LatticeDistribution)) and not isinstance(
        dist, SigmoidGaussianDistribution
    ):
        assert (expected - dist.deterministic_output(mlp_output).clamp(0.0, 1.0)).abs().max() > 0.1


def test_the_clipped_gaussian_mean_tends_to_the_clipped_mean_as_the_noise_vanishes():
    mean = torch.linspace(-1.0, 2.0, 31, dtype=torch.float64)
    narrow = clipped_gaussian_mean(mean, torch.full_like(mean, 1e-6))
    torch.testing.assert_close(narrow, mean.clamp(0.0, 1.0), atol=1e-6, rtol=0.0)  # at 0 and 1 it is std·φ(0) off
    wide = clipped_gaussian_mean(mean, torch.full_like(mean, 1.0))
    assert (wide.diff() > 0).all()  # monotone in the mean
    assert torch.isclose(clipped_gaussian_mean(torch.tensor(0.5), torch.tensor(3.0)), torch.tensor(0.5))  # symmetric


@pytest.mark.parametrize(
    "levers",
    [
        ["train.network.distribution=gaussian"],
        ["train.network.distribution=heteroscedastic"],
        ["train.network.distribution=beta"],
        ["train.network.distribution=beta", "train.network.beta_init_mean=0.2"],
        ["train.network.distribution=correlated", "train.network.noise_time_correlation=0.8",
         "train.network.noise_muscle_correlation=0.5"],
        ["train.network.distribution=lattice", "train.network.noise_latent_dim=16"],
        ["train.network.distribution=sigmoid"],
        ["train.network.distribution=synergy", "train.symmetry.augmentation=true"],
        ["train.network.distribution=synergy", "train.network.muscle_residual=0.1"],
        ["train.symmetry.augmentation=true", "train.symmetry.mirror_loss=0.5"],
    ],
    ids=[
        "gaussian", "heteroscedastic", "beta", "beta_low", "correlated", "lattice", "sigmoid", "synergy",
        "synergy_residual", "symmetry",
    ],
)  # fmt: skip
def test_each_lever_trains_checkpoints_and_resumes(levers, small_basis_file, tmp_path):
    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}", *levers])
    run = tmp_path / "run"
    train(cfg, run)
    first = checkpoint.read(run)
    assert first["iter"] == 1
    more = load("ppo", [*TINY, f"design.basis={small_basis_file}", *levers, "train.iterations=3"])
    out = train(more, run, resume=True)
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    assert rows["iteration"].tolist() == [0, 1, 2] and out["env_steps"] == 3 * 4 * 8
    assert np.isfinite(rows["return_mean"].dropna()).all()
    if "symmetry" in levers[0]:
        assert rows["loss_symmetry"].notna().all()
    controller = load_controller(run)
    result = evaluate(controller, controller.space.decode(controller.default_z()).triads, "walk", episodes=2)
    assert result["episodes"] == 2


def test_beta_and_sigmoid_samples_stay_in_range_and_reach_the_envs_unclipped(tmp_path):
    gauss = load("ppo+fixed", [*TINY, "train.network.distribution=gaussian", "train.iterations=1"])
    train(gauss, tmp_path / "gauss")
    # The Gaussian's initial noise (std 0.5 around means near 0): about half the excitations fall outside [0, 1].
    assert pd.read_parquet(tmp_path / "gauss" / "training")["action_clipped"].iloc[0] > 0.3
    env = MyoLegVecEnv("walk", SimConfig(num_envs=8, threads=1))
    for name in ("beta", "sigmoid"):
        cfg = load("ppo+fixed", [*TINY, f"train.network.distribution={name}", "train.iterations=2"])
        train(cfg, tmp_path / name)
        rows = pd.read_parquet(tmp_path / name / "training")
        assert (rows["action_clipped"] == 0).all()
        actor = load_controller(tmp_path / name).actor
        actor.distribution.update(actor.mlp(actor.get_latent(env.get_observations())))
        samples = actor.distribution.sample()
        assert samples.min() >= 0.0 and samples.max() <= 1.0
        np.testing.assert_array_equal(env._check_actions(samples), samples.numpy().astype(np.float64))
    env.close()


def test_a_beta_started_low_starts_every_muscle_at_that_mean_excitation(tmp_path):
    # rsl-rl's Beta starts every muscle near 0.5; beta_init_mean moves that start and nothing else.
    means = {}
    for over in ([], ["train.network.beta_init_mean=0.15"]):
        cfg = load("ppo+fixed", [*TINY, "train.network.distribution=beta", "train.iterations=1", *over])
        run = tmp_path / str(len(over))
        train(cfg, run)
        assert (pd.read_parquet(run / "training")["action_clipped"] == 0).all()
        env = MyoLegVecEnv("walk", SimConfig(num_envs=8, threads=1))
        actor = load_controller(run).actor
        torch.manual_seed(0)
        with torch.no_grad():
            actor.distribution.update(actor.mlp(actor.get_latent(env.get_observations())))
            draws = torch.stack([actor.distribution.sample() for _ in range(200)])
        env.close()
        assert draws.min() >= 0.0 and draws.max() <= 1.0
        means[len(over)] = (float(actor.distribution.mean.mean()), float(draws.mean()))
    assert abs(means[0][0] - 0.5) < 0.1  # rsl-rl's own start
    assert abs(means[1][0] - 0.15) < 0.03 and abs(means[1][1] - 0.15) < 0.03  # one update moves it little
    assert type(load_controller(tmp_path / "1").actor.distribution).__name__ == "MuscleBetaDistribution"


def test_the_noise_std_cap_holds_while_the_entropy_bonus_pushes_the_std_up(tmp_path):
    # A strong entropy bonus grows every muscle's std; the cap (rsl-rl's std_range) stops it at noise_std_max.
    push = [*TINY, "train.iterations=3", "train.network.init_noise_std=0.3", "train.ppo.entropy_coef=1.0"]
    train(load("ppo+fixed", push), tmp_path / "free")
    train(load("ppo+fixed", [*push, "train.network.noise_std_max=0.3"]), tmp_path / "capped")
    free = pd.read_parquet(tmp_path / "free" / "training")["action_std"]
    capped = pd.read_parquet(tmp_path / "capped" / "training")["action_std"]
    assert free.iloc[-1] > 0.3 + 1e-4
    assert (capped <= 0.3 + 1e-7).all()
    std = load_controller(tmp_path / "capped").actor.distribution
    assert std.std_range[1] == 0.3


def test_the_reward_scale_reaches_the_critic_but_not_the_reported_returns(tmp_path):
    # Same seeds, so the first rollout (episodes of 10 steps) is the same: its returns are reported in the task's
    # units either way, while the critic (initialised near 0) fits targets scaled by 0.1: a value loss ~0.01× as large.
    runs = {}
    for scale in (1.0, 0.1):
        over = [*TINY, "train.iterations=1", "train.steps_per_env=16", f"train.ppo.reward_scale={scale}"]
        train(load("ppo+fixed", over), tmp_path / str(scale))
        runs[scale] = pd.read_parquet(tmp_path / str(scale) / "training").iloc[0]
    assert runs[0.1]["return_mean"] == runs[1.0]["return_mean"]
    assert runs[0.1]["loss_value"] < 0.05 * runs[1.0]["loss_value"]


def test_an_update_that_diverges_stops_the_run_with_one_line_naming_it(tmp_path, capsys):
    # Rewards scaled past float32's range overflow the value loss: PPO's first update leaves NaN weights, which
    # without the check surface as torch's "normal expects all elements of std >= 0.0" at the next draw.
    over = [*TINY, "train.iterations=3", "train.ppo.reward_scale=1e38"]
    args = ["train", "--config", "ppo+fixed", "--out", str(tmp_path / "run")]
    assert main([*args, *(x for kv in over for x in ("--set", kv))]) == 2
    err = capsys.readouterr().err
    assert "coevo train: error: PPO's update left" in err and "non-finite (actor." in err
    assert len(err.strip().splitlines()) == 1


def test_gaussian_checkpoints_made_before_the_levers_still_load(tmp_path, capsys):
    run = tmp_path / "old"
    shutil.copytree(OLD_RUN, run)
    controller = load_controller(run)
    assert controller.cfg.train.network.distribution == "gaussian"
    assert type(controller.actor.distribution).__name__ == "GaussianDistribution"
    assert main(["eval", str(run), "--episodes", "2", "--json"]) == 0
    assert '"return_mean"' in capsys.readouterr().out


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("train.network.distribution=lattix", "train.network.distribution"),
        ("train.network.noise_time_correlation=1.0", "train.network.noise_time_correlation"),
        ("train.network.noise_muscle_correlation=-0.1", "train.network.noise_muscle_correlation"),
        ("train.symmetry.mirror_loss=-1", "train.symmetry.mirror_loss"),
        ("train.symmetry.augmentation=sometimes", "train.symmetry.augmentation"),
        ("train.network.noise_std_max=0.1", "train.network.noise_std_max"),
        ("train.ppo.reward_scale=0", "train.ppo.reward_scale"),
        ("train.network.distribution=beta train.network.noise_std_max=1", "train.network.noise_std_max"),
        ("train.network.distribution=lattice train.network.noise_muscle_correlation=1", "noise_muscle_corr"),
        ("train.network.beta_init_mean=0.2", "train.network.beta_init_mean"),
        ("train.network.distribution=sigmoid train.network.beta_init_mean=0.2", "train.network.beta_init_mean"),
        ("train.network.distribution=sigmoi", "train.network.distribution"),
        ("train.network.distribution=beta train.network.beta_init_mean=1", "train.network.beta_init_mean"),
        ("train.assist.until=0", "train.assist.until"),
        ("train.ppo.schedule=cosine", "train.ppo.schedule"),
        ("train.network.distribution=synergy train.network.muscle_groups=7", "train.network.muscle_groups"),
        ("train.network.muscle_groups=81", "train.network.muscle_groups"),
        ("train.network.distribution=gaussian train.network.muscle_residual=0.1", "train.network.muscle_residual"),
        ("train.assist.strength=-1", "train.assist.strength"),
    ],
)
def test_a_bad_lever_value_is_a_one_line_error(override, message, capsys):
    budget = ["--set", "train.iterations=1", "--set", "sim.num_envs=2"]  # a value that is not refused fails fast
    assert main(["train", "--config", "ppo+fixed", *budget, *(a for o in override.split() for a in ("--set", o))]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


# -- the balance-assistance curriculum ----------------------------------------------------------------------------


def _excited(strength: float, first: float | None = None) -> tuple[float, float, np.ndarray, np.ndarray]:
    """30 control steps of weak random excitation: the pelvis's largest lateral offset and trunk tilt (degrees)."""
    env = MyoLegVecEnv("walk", SimConfig(num_envs=2, threads=1))
    if first is not None:
        env.set_assist(AssistConfig(), first)
    env.set_assist(AssistConfig(), strength)
    rng = np.random.default_rng(0)
    lateral, tilt = 0.0, 0.0
    for _ in range(30):
        env.step(torch.as_tensor(rng.uniform(0, 0.3, (2, env.num_actions)), dtype=torch.float32))
        for d in env.batch.datas:
            lateral = max(lateral, abs(d.qpos[0]))
            tilt = max(tilt, float(np.degrees(np.arccos(np.clip(d.xmat[1][8], -1, 1)))))
    qpos = np.array([d.qpos.copy() for d in env.batch.datas])
    wrench = np.array([d.xfrc_applied.copy() for d in env.batch.datas])
    env.close()
    return lateral, tilt, qpos, wrench


def test_the_assistant_holds_the_pelvis_to_its_line_and_the_trunk_upright():
    free_lateral, free_tilt, free_qpos, free_wrench = _excited(0.0)
    lateral, tilt, _, wrench = _excited(1.0)
    assert lateral < 0.6 * free_lateral and tilt < 0.6 * free_tilt
    assert np.abs(wrench).max() > 0 and not free_wrench.any()
    # Switched off before the first step, it leaves no force behind: the simulation is the unassisted one, bit for bit.
    _, _, qpos, wrench = _excited(0.0, first=1.0)
    np.testing.assert_array_equal(qpos, free_qpos)
    assert not wrench.any()


def test_the_assistance_fades_over_its_share_of_the_run_and_a_resumed_run_keeps_the_schedule(tmp_path):
    over = [*TINY, "train.iterations=4", "train.assist.strength=1", "train.assist.until=1"]
    run = tmp_path / "run"
    train(load("ppo+fixed", over), run)
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    assert rows["assist"].tolist() == [1.0, 0.75, 0.5, 0.25]
    for path in checkpoint.checkpoints(run)[-2:]:  # as if it had stopped after iteration 1
        path.unlink()
    train(load("ppo+fixed", over), run, resume=True)
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    assert rows["iteration"].tolist() == [0, 1, 2, 3] and rows["assist"].tolist() == [1.0, 0.75, 0.5, 0.25]
    train(load("ppo+fixed", [*TINY, "train.iterations=1"]), tmp_path / "plain")  # the default: no assistance
    assert (pd.read_parquet(tmp_path / "plain" / "training")["assist"] == 0).all()


def test_a_linear_learning_rate_falls_over_the_run_and_a_resumed_run_keeps_it(tmp_path):
    over = [*TINY, "train.iterations=4", "train.ppo.schedule=linear", "train.ppo.learning_rate=0.001"]
    run = tmp_path / "run"
    train(load("ppo+fixed", over), run)
    falling = [1e-3, 7.5e-4, 5e-4, 2.5e-4]
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    np.testing.assert_allclose(rows["learning_rate"], falling, rtol=1e-6)
    saved = checkpoint.read(checkpoint.checkpoints(run)[-3])  # after iteration 1: Adam set for iteration 2
    assert saved["iter"] == 1 and saved["optimizer_state_dict"]["param_groups"][0]["lr"] == pytest.approx(5e-4)
    for path in checkpoint.checkpoints(run)[-2:]:  # as if it had stopped after iteration 1
        path.unlink()
    train(load("ppo+fixed", over), run, resume=True)
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    assert rows["iteration"].tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(rows["learning_rate"], falling, rtol=1e-6)
    # Started from a controller, the schedule is the new run's: it starts again at its own rate.
    train(load("ppo+fixed", [*over, f"train.init={run}", "train.iterations=2"]), tmp_path / "next")
    rows = pd.read_parquet(tmp_path / "next" / "training").sort_values("iteration")
    np.testing.assert_allclose(rows["learning_rate"], [1e-3, 5e-4], rtol=1e-6)


# -- the shipped controllers ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "method"),
    [("sde", "sde"), ("sde-ppo", "sde"), ("fixed", "fixed"), ("sde-gaussian", "sde"), ("fixed-gaussian", "fixed"),
     ("sde-sac", "sde"), ("fixed-sac", "fixed")],
)  # fmt: skip
def test_shipped_controllers_load_by_name_with_their_own_basis(name, method, capsys, tmp_path, monkeypatch):
    from coevo.rl.shipped import manifest, shipped_controllers

    monkeypatch.chdir(tmp_path)  # results/ of this test
    package_files = sorted(shipped_controllers()[name].rglob("*"))

    assert name in shipped_controllers()
    controller = load_controller(name)
    made_by = {"sde": "default", "sde-ppo": "ppo", "fixed": "ppo+fixed"}  # the config whose sweep picks it
    if name in made_by:
        assert controller.cfg.train.network == load(made_by[name]).train.network
    elif name.endswith("-sac"):  # SAC's policy distilled into coevo's actor: its excitation mapping and layers
        assert (controller.cfg.train.network.distribution, controller.cfg.train.network.activation) == (
            "sigmoid",
            "relu",
        )
    else:  # the controllers shipped before synergies became the default
        assert controller.cfg.train.network.distribution == "gaussian"
    if controller.space.dim:
        assert controller.cfg.design.basis.endswith(f"models/{name}/basis.npz")
    assert manifest(name)["method"] == method
    assert main(["eval", name, "--episodes", "1", "--json"]) == 0
    assert '"return_mean"' in capsys.readouterr().out
    # The evaluation is recorded in the user's results, never inside the package.
    assert sorted(shipped_controllers()[name].rglob("*")) == package_files
    assert len(list((tmp_path / "results" / "shipped" / name / "evaluations").glob("*.parquet"))) == 1


@pytest.mark.parametrize("name", ["sde-sac", "fixed-sac"])
def test_the_distilled_controllers_walk_on_the_unmodified_body(name):
    # Issue 13's "It walks", from MyoSuite's init on walk: the episodes reach the 1000-step time-out without a fall,
    # faster than 0.8 m/s with legs crossed at most a tenth of the time. (The PPO-trained controllers all fall.) One
    # episode: on walk the mean policy runs the same episode whatever the seed (test_sweep's "evaluated once"), so 8
    # would be this one 8 times over, at 8 times the cost.
    controller = load_controller(name)
    result = evaluate(controller, controller.space.decode(np.zeros(controller.space.dim)).triads, "walk", episodes=1)
    assert result["length_mean"] == 1000 and result["fell_fraction"] == 0
    assert result["gait"]["speed"] >= 0.8 and result["gait"]["crossed_fraction"] <= 0.1
    assert result["return_mean"] > 1e4


def test_a_final_from_a_shipped_controller_records_it_by_name(tmp_path):
    """The finals table names a shipped start controller as --controller takes it, not by this install's path."""
    from coevo.rl.shipped import controller_name, shipped_controllers

    assert main(["final", "unmodified", "--controller", "fixed", "--iterations", "1", "--episodes", "1",
                 "--out", str(tmp_path / "f"), "--set", "sweep.worker_envs=2", "--set", "train.steps_per_env=8",
                 "--set", "task.max_episode_steps=20", "--config", "ppo+fixed"]) == 0  # fmt: skip
    assert store.load(tmp_path / "f", "finals").controller.tolist() == ["fixed"]
    # Any other checkpoint keeps its path, as given.
    copy = tmp_path / "mine" / "model_976.pt"
    copy.parent.mkdir()
    copy.write_bytes((shipped_controllers()["fixed"] / "model_976.pt").read_bytes())
    assert controller_name(copy) == str(copy)


def test_a_final_of_the_start_controllers_own_body_is_the_start_body_not_a_design_policy(tmp_path):
    """``coevo final sde-ppo --controller sde-ppo`` is the no-search reference; another controller on it is not."""
    from coevo.analysis.comparison import with_entrants

    tiny = ["--iterations", "1", "--episodes", "1", "--set", "sweep.worker_envs=2", "--set", "train.steps_per_env=8",
            "--set", "task.max_episode_steps=20", "--out", str(tmp_path / "f"), "--config", "ppo"]  # fmt: skip
    assert main(["final", "sde-ppo", "--controller", "sde-ppo", *tiny]) == 0
    # `start` names the same body through the start controller, whichever it is: the same row, to the digit.
    assert main(["final", "start", "--controller", "sde-ppo", "--label", "by-name", *tiny]) == 0
    # The same body fine-tuned from another start controller: a design policy's body, not the start's own.
    gaussian = ["--set", "train.network.distribution=gaussian", "--set", "train.design_policy.distribution=clipped"]
    assert main(["final", "sde-ppo", "--controller", "sde-gaussian", "--seed", "1", *tiny, *gaussian]) == 0
    rows = with_entrants(store.load(tmp_path / "f", "finals"))
    named, finals = rows[rows.entrant == "by-name"].iloc[0], rows[rows.entrant != "by-name"].sort_values("seed")
    assert finals.kind.tolist() == ["start", "train"] and finals.entrant.tolist() == ["start-sde", "train-sde"]
    assert finals.entrant_name.tolist() == ["start body", "design policy"]
    own = finals.iloc[0]
    assert (named.kind, named.source, named.entrant_name) == ("start", "sde-ppo", "start body")
    assert named.z.tolist() == own.z.tolist()
    assert (named.return_before, named.return_mean) == (own.return_before, own.return_mean)
    # The shipped fixed controller's own body is a reference of its own, not more seeds of sde's start body.
    assert main(["final", "start", "--controller", "fixed", *tiny, "--config", "ppo+fixed"]) == 0
    names = with_entrants(store.load(tmp_path / "f", "finals")).set_index("entrant").entrant_name
    assert (names["start-fixed"], names["start-sde"]) == ("start body (fixed)", "start body")


def test_a_sweep_fine_tunes_the_shipped_controller_that_fits_its_config():
    from coevo.rl.shipped import fitting_controller, shipped_controllers
    from coevo.rl.train import design_space, run_meta

    sde = shipped_controllers()["sde-ppo"]
    cfg = load("ppo", [f"design.basis={sde / 'basis.npz'}"])
    assert fitting_controller(run_meta(cfg, design_space(cfg))) == sde
    fixed = load("ppo+fixed")
    assert fitting_controller(run_meta(fixed, design_space(fixed))) == shipped_controllers()["fixed"]
    other_net = load("ppo+fixed", ["train.network.actor_hidden=[64]"])
    assert fitting_controller(run_meta(other_net, design_space(other_net))) is None
    # The networks decide between controllers of one method: a Gaussian config gets the Gaussian one.
    gaussian = load("ppo", [f"design.basis={sde / 'basis.npz'}", "train.network.distribution=gaussian"])
    assert fitting_controller(run_meta(gaussian, design_space(gaussian))) == shipped_controllers()["sde-gaussian"]
    walking = load("walking", [f"design.basis={sde / 'basis.npz'}"])  # the distilled controllers' networks
    assert fitting_controller(run_meta(walking, design_space(walking))) == shipped_controllers()["sde-sac"]
    direct = load("ppo+direct")
    assert fitting_controller(run_meta(direct, design_space(direct))) is None  # no direct controller shipped
    # The default (SAC) gets SAC's own sde; its fixed body has no SAC controller shipped yet (PPO's does not fit).
    default = load("default", [f"design.basis={sde / 'basis.npz'}"])
    assert fitting_controller(run_meta(default, design_space(default))) == shipped_controllers()["sde"]
    assert fitting_controller(run_meta(load("fixed"), design_space(load("fixed")))) is None


def test_a_basis_rebuilt_on_another_cpu_is_named_as_why_the_shipped_controller_does_not_fit(tmp_path):
    from coevo.morphology.spectral import SpectralBasis
    from coevo.rl.shipped import misfit, shipped_controllers
    from coevo.rl.train import design_space, run_meta

    sde = shipped_controllers()["sde-ppo"]
    cfg = load("ppo", [f"design.basis={sde / 'basis.npz'}"])
    assert misfit(run_meta(cfg, design_space(cfg))) is None  # the shipped basis: sde-ppo fits
    # The same basis but for the last bits of its vectors, as `coevo basis` gives it on another CPU.
    basis = SpectralBasis.load(sde / "basis.npz")
    basis.vectors[:, -1] = np.nextafter(basis.vectors[:, -1], 2.0)
    basis.save(tmp_path / "basis.npz")
    rebuilt = load("ppo", [f"design.basis={tmp_path / 'basis.npz'}"])
    reason = misfit(run_meta(rebuilt, design_space(rebuilt)))
    assert reason is not None and "the shipped sde" in reason and "another basis" in reason
    assert "copied from the shipped controllers" in reason and "\n" not in reason
    other_net = load("ppo+fixed", ["train.network.actor_hidden=[64]"])
    assert misfit(run_meta(other_net, design_space(other_net))) is None  # no controller of these networks


def test_an_unknown_controller_name_is_a_one_line_error(capsys):
    assert main(["eval", "walker9000"]) == 2
    err = capsys.readouterr().err.strip()
    assert "walker9000" in err and "shipped controllers" in err and "\n" not in err


def test_ship_copies_a_runs_checkpoint_basis_and_manifest(small_basis_file, tmp_path):
    from coevo.rl.shipped import own_basis, ship

    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}"])
    train(cfg, tmp_path / "run")
    folder = ship(tmp_path / "run", "tiny", into=tmp_path / "models")
    assert [p.name for p in checkpoint.checkpoints(folder)] == ["model_1.pt"]
    assert own_basis(folder).read_bytes() == small_basis_file.read_bytes()
    facts = json.loads((folder / "manifest.json").read_text())
    assert facts["method"] == "sde" and facts["env_steps"] == 2 * 4 * 8 and facts["iteration"] == 1
    assert facts["init"] is None and facts["total_env_steps"] == facts["env_steps"]
    # A run continued from that controller (train.init) counts its env steps too.
    more = load("ppo", [*TINY, f"design.basis={small_basis_file}", f"train.init={folder}"])
    train(more, tmp_path / "more")
    facts = json.loads((ship(tmp_path / "more", "more", into=tmp_path / "models") / "manifest.json").read_text())
    assert facts["init"] == str(folder) and facts["init_env_steps"] == 64 and facts["total_env_steps"] == 128
    # Read with its own basis even where the config's path means nothing.
    controller = load_controller(folder)
    assert controller.cfg.design.basis == str(folder / "basis.npz")


def test_coevo_basis_rebuilds_the_shipped_basis_and_a_missing_one_is_the_shipped_file(tmp_path, capsys):
    """`make sweep` and `coevo train` on a fresh clone get the basis the shipped sde controller was trained with."""
    from coevo.morphology.spectral import SpectralBasis
    from coevo.rl.basis import ensure_basis
    from coevo.rl.shipped import shipped_controllers

    shipped = shipped_controllers()["sde"] / "basis.npz"
    # Recomputed: the same sampling bit for bit; the PCA to LAPACK's rounding, which differs between CPUs.
    assert main(["basis", "--out", str(tmp_path / "a")]) == 0
    # Where this CPU's rounding made another file, coevo basis says the shipped controllers will not fit it.
    differs = (tmp_path / "a" / "basis.npz").read_bytes() != shipped.read_bytes()
    assert ("differs from the shipped controllers' basis" in capsys.readouterr().err) == differs
    rebuilt, ours = SpectralBasis.load(tmp_path / "a" / "basis.npz"), SpectralBasis.load(shipped)
    assert rebuilt.settings == ours.settings
    np.testing.assert_array_equal(rebuilt.mean, ours.mean)
    np.testing.assert_allclose(rebuilt.vectors, ours.vectors, atol=1e-6)
    # Missing where make sweep (--if-missing) or a config reads it: the shipped file, so its SHA-256 fits.
    assert main(["basis", "--out", str(tmp_path / "b"), "--if-missing"]) == 0
    assert (tmp_path / "b" / "basis.npz").read_bytes() == shipped.read_bytes()
    assert "copying the shipped controllers' basis" in capsys.readouterr().err
    ensure_basis(load("ppo", [f"design.basis={tmp_path / 'c' / 'basis.npz'}"]))
    assert (tmp_path / "c" / "basis.npz").read_bytes() == shipped.read_bytes()


def test_bench_learn_reads_finished_runs_and_refuses_another_configs_folder(tmp_path, capsys):
    from coevo.config import ConfigError
    from coevo.rl.learn_bench import Entrant, at_wall, run_learn_bench

    a = load("ppo+fixed", TINY)
    budget = 2 * 4 * 8  # two iterations
    figures, text = run_learn_bench([Entrant("a", a)], budget, tmp_path, stream=None)
    rows = pd.read_parquet(tmp_path / "a" / "training")
    assert figures["entrants"][0]["env_steps"] == budget and "best at" in text
    # Alone, the quickest entrant is itself: at its own wall time it had made its whole budget.
    (entrant,) = figures["entrants"]
    assert figures["equal_wall_s"] == entrant["wall_s"] == rows["wall_s"].max()
    assert entrant["at_equal_wall"]["env_steps"] == budget
    assert entrant["at_equal_wall"]["return"] == entrant["marks"][-1]["return"]
    # At an earlier wall time: the env steps made by then, the window ending there (every episode times out at 10
    # steps, so the second iteration ends some and the first may not); before the first iteration, nothing.
    first, last = rows.sort_values("iteration").iloc[[0, -1]].itertuples()
    early = at_wall(rows, float(first.wall_s), 4 * budget)  # a window of 5 % of 4x the budget: one iteration
    assert early["env_steps"] == first.env_steps == budget // 2
    assert last.episodes > 0 and at_wall(rows, float(last.wall_s), 4 * budget)["return"] == last.return_mean
    assert at_wall(rows, 0.5 * float(first.wall_s), budget)["env_steps"] == 0
    again, _ = run_learn_bench([Entrant("a", a)], budget, tmp_path, stream=None)  # read, not trained again
    assert pd.read_parquet(tmp_path / "a" / "training").equals(rows)
    assert json.dumps(again["entrants"][0]["marks"]) == json.dumps(figures["entrants"][0]["marks"])  # NaN-safe
    other = load("ppo+fixed", [*TINY, "train.ppo.learning_rate=0.01"])
    with pytest.raises(ConfigError, match="another config"):
        run_learn_bench([Entrant("a", other)], budget, tmp_path, stream=None)
    assert main(["bench", "learn", "--env-steps", "0"]) == 2
