"""coevo's soft actor-critic (``train.algorithm: sac``): its policy, replay buffer, update and runs, on tiny budgets."""

import io
import math

import numpy as np
import pandas as pd
import pytest
import torch
import torch.nn.functional as F
from test_train import TINY

from coevo.config import ConfigError
from coevo.experiment import load, make_env
from coevo.rl import checkpoint
from coevo.rl.evaluate import evaluate, load_controller
from coevo.rl.exploration import SquashedGaussianDistribution, expected_excitation
from coevo.rl.runner import Runner
from coevo.rl.sac import ReplayBuffer, TwinQ
from coevo.rl.train import design_space, run_meta, runner_config, train

pytestmark = pytest.mark.shared_ray  # one local Ray for the module's sweeps and studies (conftest)

# Small networks and a buffer that fills in the first iteration (4 envs x 8 steps), so every iteration learns.
SAC = ["train.sac.batch_size=16", "train.sac.learning_starts=16", "train.sac.buffer_size=64"]


def test_squashed_excitations_have_the_density_of_tanh_then_the_muscle_sigmoid():
    from torch.distributions import AffineTransform, Normal, SigmoidTransform, TanhTransform, TransformedDistribution

    torch.manual_seed(0)
    dist = SquashedGaussianDistribution(80, init_std=0.7)
    mlp_output = torch.stack([torch.randn(16, 80), torch.randn(16, 80).clamp(-1.0, 1.0) - 0.5], dim=-2)
    dist.update(mlp_output)
    mean, std = mlp_output[..., 0, :], mlp_output[..., 1, :].exp()
    torch.testing.assert_close(dist.std, std)
    e = dist.sample()
    lo, hi = 1.0 / (1.0 + math.exp(7.5)), 1.0 / (1.0 + math.exp(-2.5))  # tanh's ±1 through the sigmoid
    assert e.min() > lo - 1e-7 and e.max() < hi + 1e-7
    g, c = SquashedGaussianDistribution.GAIN, SquashedGaussianDistribution.CENTRE
    ref = TransformedDistribution(Normal(mean, std), [TanhTransform(), AffineTransform(-g * c, g), SigmoidTransform()])
    inside = e.clamp(lo + 1e-4, hi - 1e-4)  # float32 resolves tanh's inverse only away from ±1
    torch.testing.assert_close(dist.log_prob(inside), ref.log_prob(inside).sum(dim=-1), atol=2e-2, rtol=1e-4)
    torch.testing.assert_close(dist.deterministic_output(mlp_output), torch.sigmoid(g * (torch.tanh(mean) - c)))
    # SAC's own draw: actions a = tanh(u) with SB3's log-density, u the reparameterised draw (same seed, same u).
    torch.manual_seed(1)
    a, log_prob = dist.tanh_sample(mlp_output)
    torch.manual_seed(1)
    u = Normal(mean, std).rsample()
    torch.testing.assert_close(a, torch.tanh(u))
    exact = Normal(mean, std).log_prob(u).sum(-1) - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
    torch.testing.assert_close(log_prob, exact, atol=0.1, rtol=1e-4)  # SB3's 1e-6 inside log(1 - a²) aside
    # The gradient reaches the mean and the log-std through the draw (the reparameterisation SAC's actor loss needs).
    out = mlp_output.clone().requires_grad_(True)
    a, log_prob = dist.tanh_sample(out)
    (a.sum() + log_prob.sum()).backward()
    assert out.grad[..., 0, :].abs().sum() > 0 and out.grad[..., 1, :].abs().sum() > 0


def test_the_expected_excitation_of_the_squashed_policy_is_the_mean_of_its_draws():
    torch.manual_seed(0)
    dist = SquashedGaussianDistribution(80, init_std=0.8)
    mlp_output = torch.stack([torch.randn(6, 80), 0.3 * torch.randn(6, 80) - 0.7], dim=-2)  # std 0.2-1
    expected = expected_excitation(dist, mlp_output)
    dist.update(mlp_output)
    draws = torch.stack([dist.sample() for _ in range(20_000)])
    error = (expected - draws.mean(dim=0)).abs()
    assert (error <= 5.0 * draws.std(dim=0) / math.sqrt(len(draws)) + 1e-4).all()


def test_the_replay_buffer_pairs_each_transition_with_the_observation_after_it():
    buffer = ReplayBuffer(capacity=12, num_envs=3, obs_dim=2, action_dim=1)  # 4 rows of 3 envs
    for t in range(7):  # wraps: rows hold steps 3..6
        obs = torch.tensor([[10.0 * t + e, -1.0] for e in range(3)])
        buffer.add(obs, torch.full((3, 1), float(t)), torch.full((3,), float(t)), torch.zeros(3), obs + 10.0)
    assert len(buffer) == 12
    obs, actions, rewards, ends, next_obs = buffer.sample(500, torch.Generator().manual_seed(0))
    step = actions[:, 0]
    assert set(step.tolist()) == {3.0, 4.0, 5.0, 6.0}  # the oldest steps were overwritten
    torch.testing.assert_close(rewards, step)
    torch.testing.assert_close(obs[:, 0] // 10, step)  # the env's own row
    torch.testing.assert_close(next_obs[:, 0], obs[:, 0] + 10.0)  # the same env, one step on
    assert (ends == 0).all()


def test_the_twin_critics_value_the_observation_and_action_side_by_side_and_differentiate_by_the_action():
    torch.manual_seed(0)
    q = TwinQ(obs_dim=7, action_dim=3, hidden=[16, 16], activation="relu")
    obs, actions = torch.randn(5, 7), torch.randn(5, 3, requires_grad=True)
    q1, q2 = q(obs, actions)
    joined = torch.cat([obs, actions], dim=-1)
    torch.testing.assert_close(q1, q.q1(joined).squeeze(-1))  # the first layer's two parts are its columns, in order
    torch.testing.assert_close(q2, q.q2(joined).squeeze(-1))
    (grad,) = torch.autograd.grad(q1.sum(), actions)
    (want,) = torch.autograd.grad(q.q1(joined).sum(), actions)
    torch.testing.assert_close(grad, want)


@pytest.fixture
def sac_runner():
    cfg = load("sac", [*TINY, *SAC, "design.space=fixed"])
    env = make_env(cfg)
    runner = Runner(env, runner_config(cfg, run_meta(cfg, design_space(cfg))), None, lambda rec: None)
    yield runner
    env.close()


def test_a_sac_step_learns_the_critics_and_moves_their_targets_by_tau(sac_runner):
    alg, env = sac_runner.alg, sac_runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(8):
            e = alg.act(obs)
            assert e.min() > 0.0 and e.max() < 0.93  # excitations, as the squashed policy gives them
            obs, rewards, dones, extras = env.step(e)
            alg.process_env_step(obs, rewards, dones, extras)
    assert len(alg.replay) == 32 and alg.env_steps == 32
    before = [p.detach().clone() for p in alg.q.parameters()]
    target_before = [p.detach().clone() for p in alg.q_target.parameters()]
    log_alpha = float(alg.log_alpha.detach())
    computed = []  # one entry per gradient computed for a critic weight
    hooks = [p.register_hook(lambda g, i=i: computed.append(i)) for i, p in enumerate(alg.q.parameters())]
    losses = alg.gradient_step()
    for hook in hooks:
        hook.remove()
    # The critics' weights take their own loss's gradient once; the actor's loss reaches a_pi through them, not them.
    assert sorted(computed) == list(range(len(before)))
    assert all(p.requires_grad for p in alg.q.parameters())
    assert all(math.isfinite(v) for v in losses.values())
    tau = alg.sac.tau
    for t_old, new, t_new in zip(target_before, alg.q.parameters(), alg.q_target.parameters(), strict=True):
        torch.testing.assert_close(t_new, (1.0 - tau) * t_old + tau * new.detach())
    assert any(not torch.equal(o, n) for o, n in zip(before, alg.q.parameters(), strict=True))
    # The policy's entropy starts far above -80 (std 1 before tanh), so α is tuned down.
    assert float(alg.log_alpha.detach()) < log_alpha
    # Repeated steps on a buffer that does not change fit the critics to their targets.
    first = losses["value"]
    for _ in range(60):
        last = alg.gradient_step()["value"]
    assert last < first


def test_sacs_optimisers_stay_fused_adam_when_loaded_from_a_checkpoint_saved_without(sac_runner):
    alg = sac_runner.alg
    optimizers = (alg.optimizer, alg.q_optimizer, alg.alpha_optimizer)
    assert all(group["fused"] for o in optimizers for group in o.param_groups)
    saved = alg.save()
    for state in (saved["optimizer_state_dict"], saved["sac"]["q_optimizer"], saved["sac"]["alpha_optimizer"]):
        for group in state["param_groups"]:
            group["fused"] = None  # as a checkpoint made before fused Adam stored it
    alg.load(saved, None, True)
    assert all(group["fused"] and not group["foreach"] for o in optimizers for group in o.param_groups)


def test_sac_with_symmetry_augmentation_learns_from_each_batch_followed_by_its_mirror(small_basis_file):
    cfg = load("sac", [*TINY, *SAC, f"design.basis={small_basis_file}", "train.symmetry.augmentation=true"])
    env = make_env(cfg)
    try:
        alg = Runner(env, runner_config(cfg, run_meta(cfg, design_space(cfg))), None, lambda rec: None).alg
        obs = env.get_observations()
        assert alg.actor.obs_groups == ["policy", "design"]  # both groups are mirrored, each its own way
        with torch.inference_mode():
            for _ in range(8):
                obs, rewards, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rewards, dones, extras)
        torch.manual_seed(3)
        plain = alg.replay.sample(alg.sac.batch_size)
        torch.manual_seed(3)
        doubled = alg.batch()
        n, mirror = alg.sac.batch_size, env.mirror
        split = obs["policy"].shape[-1]

        def mirrored(raw):
            return torch.cat([mirror.policy(raw[:, :split]), mirror.design(raw[:, split:])], dim=-1)

        assert all(len(t) == 2 * n for t in doubled)
        for got, want in zip(doubled, plain, strict=True):
            torch.testing.assert_close(got[:n], want)
        torch.testing.assert_close(doubled[0][n:], mirrored(plain[0]))
        torch.testing.assert_close(doubled[1][n:], mirror.actions(plain[1]))
        torch.testing.assert_close(doubled[2][n:], plain[2])
        torch.testing.assert_close(doubled[3][n:], plain[3])
        torch.testing.assert_close(doubled[4][n:], mirrored(plain[4]))
        assert not torch.equal(doubled[0][n:], plain[0])  # the bodies' states are not their own mirrors
        torch.testing.assert_close(alg._mirrored(doubled[0][n:]), plain[0])  # mirrored twice: the batch again
        assert all(math.isfinite(v) for v in alg.gradient_step().values())
    finally:
        env.close()


def test_sac_trains_checkpoints_resumes_and_evaluates(small_basis_file, tmp_path):
    run = tmp_path / "run"
    cfg = load("sac", [*TINY, *SAC, f"design.basis={small_basis_file}"])  # SDE: the design policy beside SAC
    out = train(cfg, run)
    first = checkpoint.read(run)
    assert first["iter"] == 1 and first["sac"]["gradient_steps"] == 2 * 8
    saved = torch.load(run / "replay.pt", weights_only=True)
    assert saved["iteration"] == 1 and saved["buffer"]["filled"] == 16  # 2 iterations x 8 steps: full at 64 / 4 envs
    more = load("sac", [*TINY, *SAC, f"design.basis={small_basis_file}", "train.iterations=3"])
    told = io.StringIO()
    out = train(more, run, resume=True, stream=told)
    assert "replay buffer of 64 transitions restored" in told.getvalue()
    rows = pd.read_parquet(run / "training").sort_values("iteration")
    assert rows["iteration"].tolist() == [0, 1, 2] and out["env_steps"] == 3 * 4 * 8
    assert (rows["action_clipped"] == 0).all() and np.isfinite(rows["loss_value"]).all()
    assert checkpoint.read(run)["sac"]["gradient_steps"] == 3 * 8  # the counters went on from the checkpoint
    assert len(rows["design_mean"].iloc[-1]) == 15  # the spectral latent's design policy learned beside SAC
    controller = load_controller(run)
    for policy in ("mean", "sampled", "expected"):
        result = evaluate(controller, controller.space.decode(controller.default_z()).triads, "walk", episodes=2,
                          policy=policy)  # fmt: skip
        assert result["episodes"] == 2 and math.isfinite(result["return_mean"])


def test_a_sac_config_is_checked_before_any_work():
    with pytest.raises(ConfigError, match="squashed"):
        load("sac", ["train.network.distribution=synergy"])
    with pytest.raises(ConfigError, match="squashed"):
        load("ppo", ["train.network.distribution=squashed"])
    with pytest.raises(ConfigError, match="mirror_loss"):
        load("sac", ["train.symmetry.mirror_loss=0.5"])
    with pytest.raises(ConfigError, match="batch_size"):
        load("sac", ["train.sac.batch_size=0"])


def test_a_sweep_scores_bodies_with_a_sac_controller_as_it_is_and_refuses_to_fine_tune_it(
    small_basis_file, tmp_path, monkeypatch
):
    from coevo.results import load as load_table
    from coevo.search.driver import sweep

    base = [*TINY, *SAC, f"design.basis={small_basis_file}"]
    train(load("sac", base), tmp_path / "sac")
    short = [*base, f"sweep.controller={tmp_path / 'sac'}", "sweep.generations=1", "sweep.population=3",
             "sweep.workers=1", "sweep.eval_episodes=2", "sweep.worker_envs=4"]  # fmt: skip
    # PPO's sweep settings (5 fine-tuning iterations) with a SAC controller: the controller's learner counts.
    with pytest.raises(ConfigError, match="finetune_iterations"):
        sweep(load("ppo", short), tmp_path / "refused")
    # Without a controller the SAC controller it would pretrain is refused before it trains.
    with pytest.raises(ConfigError, match="finetune_iterations"):
        sweep(load("sac", [*base, "sweep.finetune_iterations=2"]), tmp_path / "unborn")
    assert not (tmp_path / "unborn" / "controller").exists()
    sweep(load("sac", short), tmp_path / "w")  # the default's SAC: scored as it is
    c = load_table(tmp_path / "w", "candidates")
    assert len(c) == 3 and np.isfinite(c.fitness).all() and c.fitness.tolist() == c.return_before.tolist()
    assert (c.return_std > 0).all()  # its policy sampled (the default's): a body's two episodes differ
    # coevo final scores a SAC start controller as it is too, and refuses to fine-tune it.
    from coevo.search.final import final

    row = final(load("sac", short), "start", tmp_path / "fin", episodes=1, controller=str(tmp_path / "sac"))
    assert row["finetune_iterations"] == 0 and np.isfinite(row["return_mean"])
    with pytest.raises(ConfigError, match="--iterations 2: the start controller .* is SAC's"):
        final(load("sac", short), "start", tmp_path / "fin", 2, episodes=1, controller=str(tmp_path / "sac"))
    # Shipped, a SAC run is the controller its config's sweep picks by default, and PPO's config does not fit it.
    from coevo.rl import shipped

    folder = shipped.ship(tmp_path / "sac", "sde", into=tmp_path / "models")
    monkeypatch.setattr(shipped, "shipped_controllers", lambda: {"sde": folder})
    cfg, ppo = load("sac", base), load("ppo", base)
    assert shipped.fitting_controller(run_meta(cfg, design_space(cfg))) == folder
    assert shipped.fitting_controller(run_meta(ppo, design_space(ppo))) is None


def test_bench_train_measures_sacs_loop_against_sac_over_myosuites_envs_in_a_loop(small_basis_file):
    from coevo.rl.bench import run_train_bench

    # SDE's design policy and the mirror in coevo's loop; SAC with the mirror on the fixed body over the gym loop.
    cfg = load("sac", [*TINY, *SAC, f"design.basis={small_basis_file}", "train.symmetry.augmentation=true"])
    figures, text = run_train_bench(cfg, iterations=1, rounds=1, naive_envs=2)
    rows = figures["rows"]
    assert figures["algorithm"] == "sac" and "stock runner + SAC, 2 MyoSuite envs" in text
    for name in ("coevo train", "naive"):  # every measured iteration took SAC's gradient steps
        assert rows[name]["learn_s"] > 0 and rows[name]["env_steps_per_s"] > 0, name
    assert rows["VecEnv alone"]["learn_s"] == 0


def test_a_replay_buffer_not_of_the_newest_checkpoint_or_not_kept_is_not_restored(tmp_path):
    base = [*TINY, *SAC, "design.space=fixed", "train.iterations=1", "train.checkpoint_every=1"]
    train(load("sac", base), tmp_path / "run")
    state = torch.load(tmp_path / "run" / "replay.pt", weights_only=True)
    state["iteration"] = 7
    torch.save(state, tmp_path / "run" / "replay.pt")
    told = io.StringIO()
    train(load("sac", [*base, "train.iterations=2"]), tmp_path / "run", resume=True, stream=told)
    assert "replay.pt is of iteration 7, not the checkpoint's: it starts empty" in told.getvalue()
    # The file holds the rows written, not the whole capacity (a partial buffer is copied out of its storage).
    train(load("sac", [*base, "train.sac.buffer_size=4000"]), tmp_path / "partial")
    partial = torch.load(tmp_path / "partial" / "replay.pt", weights_only=True)["buffer"]
    assert partial["filled"] == 8 and partial["obs"].untyped_storage().nbytes() == partial["obs"].nbytes
    train(load("sac", [*base, "train.sac.keep_replay=false"]), tmp_path / "off")
    assert not (tmp_path / "off" / "replay.pt").exists() and checkpoint.checkpoints(tmp_path / "off")


def test_a_critic_left_non_finite_stops_the_run_with_one_line_naming_it(sac_runner):
    from coevo.rl.algorithm import LearnerDiverged

    alg = sac_runner.alg
    alg.check_finite()  # a fresh learner is finite
    with torch.no_grad():
        next(alg.q.q2.parameters())[0, 0] = float("nan")
    with pytest.raises(LearnerDiverged, match=r"SAC's update left 1 weight tensors non-finite \(q\.q2\."):
        alg.check_finite()
