"""coevo train / eval on tiny real budgets: real MyoLeg, real rsl-rl runner, real Parquet files."""

import json
import math

import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest
import torch

from coevo.cli import main
from coevo.config import ConfigError
from coevo.experiment import DesignPolicyConfig, load, method_name
from coevo.morphology.spectral import BasisConfig, compute_basis
from coevo.morphology.triad import LOWER, UPPER
from coevo.results import store
from coevo.rl import checkpoint
from coevo.rl.checkpoint import CheckpointError
from coevo.rl.design import DesignLearner
from coevo.rl.evaluate import evaluate, evaluate_in_myosuite, load_controller
from coevo.rl.train import resume_config, train
from coevo.sim.myoleg import load_model
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

# Episodes of at most 10 steps end inside each 8-step rollout, so design updates happen from the first iterations.
TINY = [
    "sim.num_envs=4",
    "sim.threads=1",
    "task.max_episode_steps=10",
    "train.steps_per_env=8",
    "train.iterations=2",
    "train.checkpoint_every=2",
    "train.network.actor_hidden=[32,32]",
    "train.network.critic_hidden=[32,32]",
    "train.ppo.epochs=1",
    "train.ppo.mini_batches=2",
    "train.design_policy.hidden=[16]",
    "train.design_policy.min_episodes=1",
]


@pytest.fixture(scope="session")
def asym_basis_file(tmp_path_factory):
    basis = compute_basis(load_model(), BasisConfig(samples=1000, seed=4, symmetric=False), "x", progress=False)
    return basis.save(tmp_path_factory.mktemp("basis-asym") / "basis.npz")


def tiny(name, basis, *more):
    return load(name, [*TINY, f"design.basis={basis}", *more])


@pytest.fixture(scope="module")
def sde_run(small_basis_file, tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "sde"
    result = train(tiny("ppo", small_basis_file, "train.iterations=3"), run, stream=None)
    return run, result


@pytest.mark.parametrize(
    ("name", "extra", "method", "dim"),
    [
        ("default", [], "sde", 15),
        ("fixed", [], "fixed", 0),
        ("direct", [], "direct", 240),
        ("sigma_only", [], "sigma_only", 5),
        ("nu_only", [], "nu_only", 5),
        ("kappa_only", [], "kappa_only", 5),
        ("no_symmetry", [], "no_symmetry", 15),
        ("default", ["design.k=3"], "sde-k3", 9),
        ("default", ["terrain=rough"], "sde", 15),
    ],
)
def test_every_shipped_method_trains_and_writes_rows_and_a_checkpoint(
    name, extra, method, dim, small_basis_file, asym_basis_file, tmp_path
):
    basis = asym_basis_file if name == "no_symmetry" else small_basis_file
    cfg = tiny(name, basis, *extra)
    assert method_name(cfg) == method
    result = train(cfg, tmp_path / "run", stream=None)
    rows = store.load(tmp_path / "run", "training")
    assert rows["iteration"].tolist() == [0, 1]
    assert (rows["method"] == method).all() and (rows["terrain"] == cfg.terrain).all()
    assert rows["env_steps"].tolist() == [32, 64]
    assert rows["design_mean"].map(len).eq(dim).all() and rows["design_std"].map(len).eq(dim).all()
    assert rows["episodes"].sum() > 0 and np.isfinite(rows["return_mean"].dropna()).all()
    ckpt = checkpoint.read(result["checkpoint"])
    assert ckpt["iter"] == 1 and ckpt["coevo"]["env_steps"] == 64
    assert (ckpt["coevo"]["design"] is None) == (dim == 0)
    assert len(result["design"]["z"]) == dim and len(result["design"]["groups"]) in (40, 80)
    assert json.loads((tmp_path / "run" / "learned_design.json").read_text())["dim"] == dim


def test_checkpoint_holds_everything_to_continue(sde_run):
    run, _ = sde_run
    ckpt = checkpoint.read(run)
    assert ckpt["path"].endswith("model_2.pt")
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict", "iter"} <= set(ckpt)
    assert any("obs_normalizer" in k for k in ckpt["actor_state_dict"])
    state = ckpt["coevo"]
    assert {"policy", "optimizer", "iteration", "baseline", "buffer"} <= set(state["design"])
    assert state["design"]["iteration"] == 3 and len(state["design"]["buffer"]["log_prob"]) > 0
    assert isinstance(state["rng"]["torch"], torch.Tensor) and len(state["rng"]["terrain"]) == 4
    meta = state["meta"]
    assert meta["basis_sha256"] == checkpoint.file_sha256(meta["config"]["design"]["basis"])
    assert meta["design_space"]["dim"] == 15 and meta["obs_layout"].startswith("policy[qpos_without_xy:33,")


def test_interrupted_run_resumed_matches_an_uninterrupted_one(small_basis_file, tmp_path):
    whole = tmp_path / "whole"
    train(tiny("ppo", small_basis_file, "train.iterations=6"), whole, stream=None)
    cut = tmp_path / "cut"
    train(tiny("ppo", small_basis_file, "train.iterations=4"), cut, stream=None)
    # The process "died" after iteration 3's row was written but before its checkpoint: only model_2 remains.
    (cut / "model_3.pt").unlink()
    assert store.load(cut, "training")["iteration"].tolist() == [0, 1, 2, 3]
    saved = checkpoint.read(cut)
    assert saved["iter"] == 2
    assert main(["train", "--resume", str(cut), "--set", "train.iterations=6"]) == 0
    a, b = store.load(whole, "training"), store.load(cut, "training")
    assert b["iteration"].tolist() == a["iteration"].tolist() == [0, 1, 2, 3, 4, 5]  # nothing written twice
    assert list(a.columns) == list(b.columns)
    assert b["env_steps"].tolist() == a["env_steps"].tolist()
    assert (b["config_hash"] == a["config_hash"][0]).all()
    assert b["wall_s"].is_monotonic_increasing
    final = checkpoint.read(cut)
    assert final["iter"] == 5 and final["coevo"]["design"]["iteration"] == 6


def test_resume_keeps_the_runs_config(sde_run):
    run, _ = sde_run
    with pytest.raises(ConfigError, match="train.ppo.epochs"):
        resume_config(run, ["train.ppo.epochs=3"])
    assert resume_config(run, ["train.iterations=9"]).train.iterations == 9


def test_a_second_train_into_a_run_folder_is_refused(sde_run, small_basis_file):
    run, _ = sde_run
    with pytest.raises(ConfigError, match="--resume"):
        train(tiny("ppo", small_basis_file), run, stream=None)


def test_design_samples_decode_in_box_and_reach_only_the_envs_that_reset(small_basis_file, muscle_names):
    from coevo.morphology.spaces import make_space

    space = make_space(tiny("ppo", small_basis_file).design, muscle_names)
    learner = DesignLearner(space, 403, 3, DesignPolicyConfig(init_std=3.0))  # wide: many samples hit the bounds
    given = {}

    class Recording:
        def next_designs(self, ids, s0):
            triads = learner.next_designs(ids, s0)
            for i, t in zip(ids, triads, strict=True):
                given[int(i)] = t
            return triads

        def episodes_ended(self, *args):
            learner.episodes_ended(*args)

    env = MyoLegVecEnv("walk", SimConfig(num_envs=3))
    env.set_design_source(Recording())
    assert sorted(given) == [0, 1, 2]
    np.testing.assert_array_equal(env.designs, np.stack([given[i] for i in range(3)]))
    partial = 0
    g = torch.Generator().manual_seed(0)
    for _ in range(150):
        before = env.designs
        given.clear()
        _, _, dones, _ = env.step(torch.rand(3, 80, generator=g))  # random excitation: bodies fall at their own times
        reset = set(np.flatnonzero(dones.numpy()).tolist())
        assert set(given) == reset
        after = env.designs
        for i in range(3):
            np.testing.assert_array_equal(after[i], given[i] if i in reset else before[i])
        assert np.all(after >= LOWER) and np.all(after <= UPPER)
        partial += 0 < len(reset) < 3
    assert partial >= 2  # steps where some envs reset and the others kept their bodies
    z = learner.policy.to_latent(torch.as_tensor(learner._action)).numpy()
    assert np.all(z >= space.lower - 1e-6) and np.all(z <= space.upper + 1e-6)
    assert learner.stats["clip_l1"] > 0  # wide samples were clipped into the box, and counted
    env.close()


def test_env_with_a_design_source_equals_one_given_the_same_bodies():
    rng = np.random.default_rng(0)
    triads = rng.uniform(LOWER, UPPER, (2, 80, 3))

    class Fixed:
        def next_designs(self, ids, s0):
            assert s0.shape == (len(ids), 403)
            return triads[ids]

        def episodes_ended(self, *args):
            pass

    a = MyoLegVecEnv("rough", SimConfig(num_envs=2, seed=3), designs=triads)
    a.reset()
    b = MyoLegVecEnv("rough", SimConfig(num_envs=2, seed=3))
    b.set_design_source(Fixed())
    g = torch.Generator().manual_seed(0)
    for _ in range(80):
        act = torch.rand(2, 80, generator=g)
        (oa, ra, da, _), (ob, rb, db, _) = a.step(act), b.step(act)
        assert torch.equal(oa["policy"], ob["policy"]) and torch.equal(ra, rb) and torch.equal(da, db)


@pytest.mark.parametrize("distribution", ["tanh", "clipped"])
def test_design_update_moves_the_mean_towards_higher_return(small_basis_file, muscle_names, distribution):
    # A return known in closed form, handed through the learner's own interface: the best design is z*.
    from coevo.morphology.spaces import make_space

    torch.manual_seed(0)
    space = make_space(tiny("ppo", small_basis_file).design, muscle_names)
    # (At 3e-2 the tanh policy overshoots into a wall, where tanh is flat and its samples stop carrying a signal.)
    cfg = DesignPolicyConfig(learning_rate=1e-2, min_episodes=8, distribution=distribution)
    learner = DesignLearner(space, 403, 32, cfg)
    target = np.linspace(-0.4, 0.4, space.dim)
    ids = np.arange(32)
    s0 = np.zeros((32, 403), dtype=np.float32)
    start = np.linalg.norm(learner.policy.mode().numpy() - target)
    for _ in range(60):
        learner.next_designs(ids, s0)
        applied = learner.policy.to_latent(torch.as_tensor(learner._action)).numpy()
        returns = -np.sum((applied - target) ** 2, axis=1)
        learner.episodes_ended(ids, returns, np.full(32, 10), np.zeros(32, bool))
        learner.update()
    end = np.linalg.norm(learner.policy.mode().numpy() - target)
    assert end < 0.3 * start, (start, end)


def test_the_tanh_design_policy_stays_inside_the_box_with_the_density_of_its_samples(small_basis_file, muscle_names):
    from torch.distributions import AffineTransform, Normal, TanhTransform, TransformedDistribution

    from coevo.morphology.spaces import make_space

    torch.manual_seed(0)
    space = make_space(tiny("ppo", small_basis_file).design, muscle_names)
    s0 = np.zeros((512, 403), dtype=np.float32)
    squashed = DesignLearner(space, 403, 512, DesignPolicyConfig(init_std=1.0, distribution="tanh"))
    policy = squashed.policy
    assert torch.allclose(policy.mode(), torch.zeros(space.dim), atol=1e-5)  # it starts at the unmodified body
    squashed.next_designs(np.arange(512), s0)
    u = torch.as_tensor(squashed._action)
    z = policy.to_latent(u)
    assert ((z > policy.lower) & (z < policy.upper)).all() and squashed.take_stats()["latent_clipped"] == 0
    ref = TransformedDistribution(Normal(policy.mean(torch.as_tensor(s0)), policy.std),
                                  [TanhTransform(), AffineTransform(policy.centre, policy.half)])  # fmt: skip
    inner = (torch.tanh(u).abs() < 0.99).all(-1)  # where torch's own inverse (atanh of z) is accurate
    assert inner.sum() > 10
    got = policy.log_prob(torch.as_tensor(s0), u)
    assert torch.allclose(got[inner], ref.log_prob(z).sum(-1)[inner], atol=1e-3)
    # init_std is in latent units at the start design, as for the clipped Gaussian: both explore the same bodies.
    default = DesignLearner(space, 403, 512, DesignPolicyConfig(distribution="tanh"))
    default.next_designs(np.arange(512), s0)
    spread = default.policy.to_latent(torch.as_tensor(default._action)).std(0)
    assert torch.allclose(spread, torch.full_like(spread, 0.3), rtol=0.2)
    # A wide clipped Gaussian puts a share of every coordinate on a wall.
    clipped = DesignLearner(space, 403, 512, DesignPolicyConfig(init_std=2.0, distribution="clipped"))
    clipped.next_designs(np.arange(512), s0)
    assert 0.05 < clipped.take_stats()["latent_clipped"] < 0.9


def test_a_checkpoint_made_before_the_choice_keeps_its_clipped_design_policy(sde_run):
    from coevo.experiment import stored_config

    run, _ = sde_run
    meta = checkpoint.read(run)["coevo"]["meta"]
    policy = dict(meta["config"]["train"]["design_policy"])
    policy.pop("distribution")
    old = {**meta["config"], "train": {**meta["config"]["train"], "design_policy": policy}}
    assert stored_config(old).train.design_policy.distribution == "clipped"


def test_a_config_stored_before_a_key_existed_reads_as_it_meant_then():
    from coevo.experiment import upgrade_stored

    # A run stored before coevo's SAC, the levers and the design policy's choice: PPO, Gaussian, clipped, whatever
    # the defaults become; what the config states is kept, and a section it lacks is not made up.
    old = {"terrain": "walk", "train": {"seed": 3, "network": {"activation": "elu"}, "design_policy": {}}}
    up = upgrade_stored(old)
    assert up["train"]["algorithm"] == "ppo" and up["train"]["seed"] == 3
    assert up["train"]["network"] == {"activation": "elu", "distribution": "gaussian"}
    assert up["train"]["design_policy"] == {"distribution": "clipped"}
    assert "algorithm" not in old["train"]  # the stored tree itself is left as it was
    stated = {"train": {"algorithm": "sac", "network": {"distribution": "squashed"}}}
    assert upgrade_stored(stated)["train"]["algorithm"] == "sac"
    assert upgrade_stored(stated)["train"]["network"]["distribution"] == "squashed"
    assert "train" not in upgrade_stored({"terrain": "walk"})


def test_diverged_episodes_never_reach_the_design_update(small_basis_file, muscle_names):
    from coevo.morphology.spaces import make_space

    space = make_space(tiny("ppo", small_basis_file).design, muscle_names)
    learner = DesignLearner(space, 403, 4, DesignPolicyConfig())
    learner.next_designs(np.arange(4), np.zeros((4, 403), dtype=np.float32))
    learner.episodes_ended(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]), np.full(4, 5), np.array([0, 1, 0, 1], bool))
    assert len(learner.buffer) == 2 and learner.stats["diverged"] == 2


def test_eval_and_in_myosuite_agree(sde_run):
    run, _ = sde_run
    ctl = load_controller(run)
    triads = ctl.space.decode(ctl.default_z()).triads
    for terrain in ("walk", "rough"):
        ours = evaluate(ctl, triads, terrain, episodes=2, seed=3)
        ref = evaluate_in_myosuite(ctl, triads, terrain, episodes=2, seed=3)
        assert [e["length"] for e in ours["per_episode"]] == [e["length"] for e in ref["per_episode"]]
        for a, b in zip(ours["per_episode"], ref["per_episode"], strict=True):
            assert a["return"] == pytest.approx(b["return"], rel=1e-6, abs=1e-6)


def test_eval_and_in_myosuite_agree_from_random_starts(sde_run):
    run, _ = sde_run
    ctl = load_controller(run)
    ctl = ctl.with_random_start()
    triads = ctl.space.decode(ctl.default_z()).triads
    ours = evaluate(ctl, triads, "walk", episodes=3, seed=5)
    ref = evaluate_in_myosuite(ctl, triads, "walk", episodes=3, seed=5)
    assert [e["length"] for e in ours["per_episode"]] == [e["length"] for e in ref["per_episode"]]
    for a, b in zip(ours["per_episode"], ref["per_episode"], strict=True):
        assert a["return"] == pytest.approx(b["return"], rel=1e-6, abs=1e-6)
    assert len({round(e["return"], 6) for e in ours["per_episode"]}) == 3  # three starts, three episodes


def test_a_sampled_evaluation_repeats_with_its_seed_and_leaves_torch_generator_alone(sde_run):
    run, _ = sde_run
    ctl = load_controller(run)
    triads = ctl.space.decode(ctl.default_z()).triads
    mean = evaluate(ctl, triads, "walk", episodes=2, seed=0)
    torch.manual_seed(123)
    a = evaluate(ctl, triads, "walk", episodes=2, seed=0, policy="sampled", noise_seed=7)
    after = torch.rand(3)
    torch.manual_seed(123)
    assert torch.equal(torch.rand(3), after)  # the evaluation drew from a fork of torch's generator
    b = evaluate(ctl, triads, "walk", episodes=2, seed=0, policy="sampled", noise_seed=7)
    other = evaluate(ctl, triads, "walk", episodes=2, seed=0, policy="sampled", noise_seed=8)
    returns = [[e["return"] for e in r["per_episode"]] for r in (mean, a, b, other)]
    assert returns[1] == returns[2]  # the same noise seed, the same episodes
    assert returns[1] != returns[0] and returns[1] != returns[3]
    assert returns[0][0] == pytest.approx(returns[0][1], rel=1e-6)  # the mean: one start, one episode
    assert returns[1][0] != pytest.approx(returns[1][1], rel=1e-3)  # the noise makes them differ


def test_the_expected_excitation_policy_is_deterministic_and_myosuite_agrees(sde_run, capsys):
    run, _ = sde_run
    ctl = load_controller(run)
    triads = ctl.space.decode(ctl.default_z()).triads
    mean = evaluate(ctl, triads, "walk", episodes=2, seed=0)
    expected = evaluate(ctl, triads, "walk", episodes=2, seed=0, policy="expected")
    returns = [e["return"] for e in expected["per_episode"]]
    assert returns[0] == pytest.approx(returns[1], rel=1e-6)  # no noise: one start, one episode
    assert returns[0] != pytest.approx(mean["per_episode"][0]["return"], rel=1e-6)  # another policy than the mean
    ref = evaluate_in_myosuite(ctl, triads, "walk", episodes=1, seed=0, policy="expected")
    assert ref["per_episode"][0]["length"] == expected["per_episode"][0]["length"]
    assert ref["per_episode"][0]["return"] == pytest.approx(returns[0], rel=1e-6, abs=1e-6)
    assert main(["eval", str(run), "--episodes", "1", "--json", "--policy", "expected"]) == 0
    assert json.loads(capsys.readouterr().out)["return_mean"] == pytest.approx(returns[0], rel=1e-6)
    assert (pd.read_parquet(run / "evaluations")["policy"] == "expected").sum() == 1


def test_eval_cli(sde_run, capsys):
    run, _ = sde_run
    assert main(["eval", str(run), "--episodes", "2", "--json", "--terrain", "hilly"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["episodes"] == 2 and out["terrain"] == "hilly" and out["design"] == "design policy mean"
    assert math.isfinite(out["return_mean"]) and out["iteration"] == 2
    assert main(["eval", str(run), "--episodes", "1", "--json", "--z", ",".join(["0"] * 15)]) == 0
    assert json.loads(capsys.readouterr().out)["design"] == "--z"
    # --random-start: MyoSuite's 'random' reset, recorded as such in the evaluations table.
    assert main(["eval", str(run), "--episodes", "3", "--json", "--random-start"]) == 0
    episodes = json.loads(capsys.readouterr().out)["per_episode"]
    assert len({round(e["return"], 6) for e in episodes}) == 3
    table = pd.read_parquet(run / "evaluations")
    assert set(table["start"]) == {"init", "random"} and (table["start"] == "random").sum() == 3
    assert main(["eval", str(run), "--episodes", "2", "--json", "--policy", "sampled", "--seed", "4"]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == "sampled"
    assert (pd.read_parquet(run / "evaluations")["policy"] == "sampled").sum() == 2
    zeros = ",".join(["0"] * 15)
    assert main(["eval", str(run), "--episodes", "2", "--policy", "sampled", "--in-myosuite", "--z", zeros]) == 2
    assert "--policy sampled" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["eval", str(run), "--episodes", "1", "--policy", "noisy"])
    assert "invalid choice: 'noisy'" in capsys.readouterr().err


def test_train_cli_progress_and_json(small_basis_file, tmp_path, capsys):
    args = ["train", "--out", str(tmp_path / "r"), "--json", "--set", f"design.basis={small_basis_file}"]
    assert main(args + [f"--set={s}" for s in TINY]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert result["iterations"] == 2 and result["env_steps"] == 64 and len(result["design"]["z"]) == 15
    lines = [x for x in captured.err.splitlines() if x.startswith("[sde walk] it ")]
    assert [x.split()[3] for x in lines] == ["1/2", "2/2"]
    assert all("design |z|" in x and "ETA" in x and "/s" in x for x in lines)
    assert list(tmp_path.joinpath("r").glob("events.out.tfevents.*"))  # rsl-rl's TensorBoard logger


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "train.ppo.epochs=0"], "train.ppo.epochs"),
        (["--set", "train.bogus=1"], "train.bogus"),
        (["--set", "train.network.activation=sigmoid"], "train.network.activation"),
        (["--set", "train.experiment=a/b"], "train.experiment"),
        (["--set", "design.basis={corrupted}"], "basis"),
    ],
)
def test_bad_train_config_is_a_clear_error(args, message, tmp_path, capsys):
    corrupted = tmp_path / "basis.npz"
    corrupted.write_bytes(b"not a basis")
    args = [a.format(corrupted=corrupted) for a in args]
    assert main(["train", "--out", str(tmp_path / "r"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()  # refused before any work


def test_corrupted_and_foreign_checkpoints_are_clear_errors(sde_run, tmp_path, capsys):
    run, _ = sde_run
    good = checkpoint.checkpoints(run)[-1].read_bytes()
    truncated = tmp_path / "model_1.pt"
    truncated.write_bytes(good[: len(good) // 2])
    assert main(["eval", str(truncated)]) == 2
    assert "truncated or corrupted" in capsys.readouterr().err
    foreign = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError, match="not a coevo training checkpoint"):
        checkpoint.read(foreign)
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        checkpoint.read(tmp_path / "empty")


def test_checkpoint_made_with_another_basis_is_refused(small_basis_file, tmp_path, capsys):
    basis = tmp_path / "basis.npz"
    basis.write_bytes(small_basis_file.read_bytes())
    run = tmp_path / "run"
    train(tiny("ppo", basis), run, stream=None)
    other = compute_basis(load_model(), BasisConfig(samples=600, seed=9), "x", progress=False)
    other.save(basis)  # the file the run points at now holds another basis
    # The run carries the basis it was made with: eval uses that copy; resuming with the changed file is refused.
    assert main(["eval", str(run), "--episodes", "1"]) == 0
    with pytest.raises(ConfigError, match="differs from the basis this run was made with"):
        train(resume_config(run), run, resume=True, stream=None)
    (run / "basis.npz").unlink()  # without its copy, the checkpoint's SHA-256 still catches the changed file
    assert main(["eval", str(run)]) == 2
    assert "another basis" in capsys.readouterr().err
    with pytest.raises(CheckpointError, match="another basis"):
        train(resume_config(run), run, resume=True, stream=None)


def test_checkpoint_of_another_design_space_is_refused(sde_run):
    run, _ = sde_run
    meta = checkpoint.read(run)["coevo"]["meta"]
    other = {**meta, "design_space": {**meta["design_space"], "dim": 240, "space": "direct"}}
    with pytest.raises(CheckpointError, match="another design space"):
        checkpoint.check_compatible(meta, other)
    with pytest.raises(CheckpointError, match="another observation layout"):
        checkpoint.check_compatible(meta, {**meta, "obs_layout": "policy[qpos:35] design[240]"})


def test_training_table_reads_with_plain_pandas_and_pyarrow(sde_run):
    run, _ = sde_run
    ours = store.load(run, "training")
    plain = pd.read_parquet(run / "training")
    assert plain["iteration"].tolist() == ours["iteration"].tolist() == [0, 1, 2]
    assert ds.dataset(run / "training").to_table().num_rows == 3
    assert set(ours.columns) == set(store.TABLES["training"][1].names)


def test_bench_train_json(small_basis_file, capsys):
    sets = [f"--set={s}" for s in [*TINY, f"design.basis={small_basis_file}"]]
    assert main(["bench", "train", "--iterations", "1", "--rounds", "1", "--naive-envs", "2", "--json", *sets]) == 0
    figures = json.loads(capsys.readouterr().out)
    rows = figures["rows"]
    assert set(rows) == {"VecEnv alone", "coevo train", "naive"}
    for row in rows.values():
        assert row["env_steps_per_s"] > 0
        assert row["step_s"] + row["inference_s"] + row["learn_s"] <= row["total_s"] * 1.01
    assert rows["coevo train"]["learn_s"] > 0 and rows["naive"]["learn_s"] > 0 and rows["VecEnv alone"]["learn_s"] == 0
    ratios = figures["ratios"]
    assert ratios["train_over_vecenv"] == pytest.approx(
        rows["coevo train"]["env_steps_per_s"] / rows["VecEnv alone"]["env_steps_per_s"]
    )


def test_bench_eval_json(sde_run, capsys):
    run, _ = sde_run
    assert main(["bench", "eval", "--controller", str(run), "--episodes", "2", "--rounds", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    rows = figures["rows"]
    assert set(rows) == {f"coevo eval --policy {p}" for p in ("mean", "expected", "sampled")} | {
        "MyoSuite's env (--in-myosuite, mean)"
    }
    assert all(r["env_steps_per_s"] > 0 and r["env_steps"] >= 2 for r in rows.values())
    mean = rows["coevo eval --policy mean"]
    assert figures["over_mean"]["coevo eval --policy mean"] == 1.0
    # MyoSuite's env ran the same episodes as coevo's with the mean policy.
    assert rows["MyoSuite's env (--in-myosuite, mean)"]["env_steps"] == mean["env_steps"]
    assert rows["MyoSuite's env (--in-myosuite, mean)"]["return_mean"] == pytest.approx(mean["return_mean"], rel=1e-6)
    assert main(["bench", "eval", "--controller", str(run), "--episodes", "0"]) == 2  # a one-line error


def test_learning_curves_plot(sde_run, tmp_path):
    from coevo.results.figures import learning_curves

    path = learning_curves(store.load(sde_run[0], "training"), tmp_path / "curves.png")
    assert path.read_bytes()[:4] == b"\x89PNG" and path.stat().st_size > 10_000


def test_runs_stored_by_an_earlier_coevo_still_load(sde_run, tmp_path):
    # Before train.learn_threads became an integer, null meant "as many as sim.threads"; such runs must still load.
    import shutil

    import torch
    import yaml

    from coevo.rl.evaluate import load_controller
    from coevo.rl.train import resume_config

    run, _ = sde_run
    old = tmp_path / "old"
    shutil.copytree(run, old)
    ckpt = sorted(old.glob("model_*.pt"))[-1]
    data = torch.load(ckpt, weights_only=True)
    data["coevo"]["meta"]["config"]["train"]["learn_threads"] = None
    torch.save(data, ckpt)
    conf = yaml.safe_load((old / "config.yaml").read_text())
    conf["train"]["learn_threads"] = None
    (old / "config.yaml").write_text(yaml.safe_dump(conf))
    threads = conf["sim"]["threads"]
    assert load_controller(ckpt).cfg.train.learn_threads == threads
    assert resume_config(old).train.learn_threads == threads
    # A new config still may not say null: the key is an integer now.
    with pytest.raises(ConfigError, match="train.learn_threads"):
        load("ppo", ["train.learn_threads=null"])


def test_a_missing_basis_is_built_where_the_config_reads_it(tmp_path, capsys):
    """A fresh clone trains every shipped config: no_symmetry's own (asymmetric) basis is made on demand."""
    basis = tmp_path / "basis-asym" / "basis.npz"
    args = ["train", "--config", "ppo+no_symmetry", "--out", str(tmp_path / "r"), "--set", f"design.basis={basis}",
            "--set", "basis.samples=300", *[f"--set={s}" for s in TINY], "--set", "train.iterations=1"]  # fmt: skip
    assert main(args) == 0
    assert "not found: building it" in capsys.readouterr().err
    from coevo.morphology.spectral import SpectralBasis

    assert not SpectralBasis.load(basis).symmetric  # the config's basis section, not the default's
    built = basis.read_bytes()
    assert main([*args[:4], str(tmp_path / "r2"), *args[5:]]) == 0
    assert basis.read_bytes() == built  # an existing basis is never replaced


def test_train_init_starts_a_new_run_from_a_controller(small_basis_file, tmp_path):
    train(tiny("ppo", small_basis_file), tmp_path / "a")
    a = checkpoint.read(tmp_path / "a")
    # One iteration at a negligible learning rate: what it ends with is what it started from.
    frozen = ["train.iterations=1", "train.ppo.learning_rate=1e-12", "train.ppo.schedule=fixed",
              "train.design_policy.learning_rate=1e-12"]  # fmt: skip
    train(tiny("ppo", small_basis_file, *frozen, f"train.init={tmp_path / 'a'}", "train.seed=3"), tmp_path / "b")
    b = checkpoint.read(tmp_path / "b")
    for key in ("actor_state_dict", "critic_state_dict"):
        for name, value in a[key].items():
            if "normalizer" not in name:  # the normalisers keep counting the new run's observations
                torch.testing.assert_close(b[key][name], value, msg=name)
    np.testing.assert_allclose(
        json.loads((tmp_path / "b" / "learned_design.json").read_text())["z"],
        json.loads((tmp_path / "a" / "learned_design.json").read_text())["z"],
        atol=1e-6,
    )
    # Its own counters: one iteration of 4 envs x 8 steps, iteration 0 first.
    assert b["coevo"]["env_steps"] == 32 and b["iter"] == 0
    assert store.load(tmp_path / "b", "training").iteration.tolist() == [0]
    # A controller made otherwise is refused before any work, naming what differs.
    with pytest.raises(ConfigError, match="train.design_policy.distribution is 'tanh'"):
        train(tiny("ppo", small_basis_file, "train.design_policy.distribution=clipped",
                   f"train.init={tmp_path / 'a'}"), tmp_path / "c")  # fmt: skip
    with pytest.raises(CheckpointError, match="another design space"):
        train(tiny("ppo+fixed", small_basis_file, f"train.init={tmp_path / 'a'}"), tmp_path / "d")


#: A run continuing the sde controller shipped before synergies became the default, in the settings it was made with.
GAUSSIAN_SDE = [
    "train.init=sde-gaussian", "train.network.distribution=gaussian", "train.design_policy.distribution=clipped"
]  # fmt: skip


def test_train_init_takes_a_controller_made_before_newer_network_keys(tmp_path):
    """The Gaussian sde checkpoint shipped before synergies predates keys such as noise_latent_dim: they read as their
    defaults, not as a difference from this run's networks."""
    from coevo.rl.shipped import shipped_controllers

    cfg = load("ppo", ["sim.num_envs=4", "sim.threads=1", "task.max_episode_steps=10", "train.steps_per_env=8",
                           "train.iterations=1", *GAUSSIAN_SDE,
                           f"design.basis={shipped_controllers()['sde-gaussian'] / 'basis.npz'}"])  # fmt: skip
    out = train(cfg, tmp_path / "s")
    assert out["env_steps"] == 32


def test_the_walking_config_continues_the_walking_controller_at_the_kl_adaptive_rate(tmp_path):
    """``coevo train --config walking`` starts from the shipped sde-sac (its weights and design policy), and its rate
    is rsl-rl's adaptive one: moved off the configured 3e-4 by the first update's KL."""
    from coevo.rl.shipped import shipped_controllers

    shipped = shipped_controllers()["sde-sac"]
    cfg = load("walking", ["sim.num_envs=4", "sim.threads=1", "task.max_episode_steps=10", "train.steps_per_env=8",
                           "train.iterations=2", f"design.basis={shipped / 'basis.npz'}"])  # fmt: skip
    out = train(cfg, tmp_path / "w")
    assert out["env_steps"] == 64
    ours, start = checkpoint.read(tmp_path / "w"), checkpoint.read(shipped)
    assert ours["coevo"]["meta"]["config"]["train"]["init"] == "sde-sac"
    for name, value in start["actor_state_dict"].items():  # 4 Adam steps of at most 3e-4 from its weights
        if "normalizer" not in name:
            torch.testing.assert_close(ours["actor_state_dict"][name], value, atol=1e-2, rtol=0, msg=name)
    table = store.load(tmp_path / "w", "training").sort_values("iteration")
    assert table.learning_rate.iloc[-1] != pytest.approx(cfg.train.ppo.learning_rate)


def test_train_init_may_cap_the_noise_of_a_controller_made_without_a_cap(tmp_path):
    """noise_std_max holds no weights, so a run started from the shipped Gaussian sde (made uncapped, its learned std
    ~1.4) may set it: the learned std comes over as it was and the policy's noise is read through the cap."""
    from coevo.rl.shipped import shipped_controllers

    shipped = checkpoint.read(shipped_controllers()["sde-gaussian"] / "model_976.pt")["actor_state_dict"]
    learned = next(v for k, v in shipped.items() if k.endswith("std_param"))
    assert float(learned.mean()) > 1.0  # the premise: uncapped, the shipped noise grew past the cap used here
    cfg = load("ppo", ["sim.num_envs=4", "sim.threads=1", "task.max_episode_steps=10", "train.steps_per_env=8",
                           "train.iterations=2", *GAUSSIAN_SDE, "train.network.noise_std_max=1.0",
                           f"design.basis={shipped_controllers()['sde-gaussian'] / 'basis.npz'}"])  # fmt: skip
    train(cfg, tmp_path / "s")
    table = store.load(tmp_path / "s", "training")
    assert (table.action_std <= 1.0 + 1e-6).all()
    assert table.action_std.iloc[0] == pytest.approx(1.0, abs=0.02)  # every learned std (1.10-1.57), capped


def test_a_design_policy_made_from_one_start_continues_from_random_starts(tmp_path):
    """The shipped sde design policy saw one start state (walk's init reset), so its normaliser froze with a std of 0
    in every feature; continued from MyoSuite's random starts it must read the features it never saw vary as their
    frozen values (its mean body), not divide their jitter by the normaliser's eps into NaN designs."""
    from coevo.rl.shipped import shipped_controllers

    cfg = load("ppo", ["sim.num_envs=8", "sim.threads=1", "task.max_episode_steps=10", "train.steps_per_env=8",
                           "train.iterations=3", "train.init=sde-ppo",
                           "train.design_policy.min_episodes=1", "task.random_start=true",
                           f"design.basis={shipped_controllers()['sde'] / 'basis.npz'}"])  # fmt: skip
    train(cfg, tmp_path / "s")
    table = store.load(tmp_path / "s", "training")
    assert table.design_episodes.sum() > 0  # the design policy was updated on episodes from random starts
    assert np.isfinite(np.stack(table.design_mean)).all() and np.isfinite(np.stack(table.design_std)).all()
    assert np.isfinite(json.loads((tmp_path / "s" / "learned_design.json").read_text())["z"]).all()
