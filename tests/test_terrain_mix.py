"""Mixed terrains in one batch, on the real MyoLeg model: seeded per-env draws, each env's ground and rules, the
terrain observation group, and runs (train, resume, eval, sweep) over a mix."""

import mujoco
import numpy as np
import pytest
import torch

from coevo.cli import main
from coevo.config import ConfigError
from coevo.experiment import load
from coevo.results import load as load_table
from coevo.sim.batch import SimBatch
from coevo.sim.myoleg import load_model
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import KINDS, even_split, heights, parse_terrain, terrain_spec
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig

pytestmark = pytest.mark.shared_ray  # one local Ray for the module's sweeps and studies (conftest)

MIX = "walk:1+rough:1+hilly:1+stair:1"


def test_a_mix_is_read_in_every_form_and_normalised():
    want = {"walk": 0.5, "stair": 0.5}
    assert parse_terrain({"stair": 2, "walk": 2}) == want
    assert parse_terrain("stair:1+walk:1") == parse_terrain("walk+stair") == want
    assert terrain_spec({"walk": 0.25, "stair": 0.75}) == "walk:0.25+stair:0.75"
    assert terrain_spec({"stair": 3, "rough": 0}) == "stair"  # a zero weight leaves its terrain out
    assert load("ppo", ["terrain={walk: 1, hilly: 3}"]).terrain == "walk:0.25+hilly:0.75"
    assert load("ppo", ["terrain=rough"]).terrain == "rough"
    assert even_split({"walk": 0.25, "rough": 0.75}, 8) == ["walk"] * 2 + ["rough"] * 6
    assert even_split(parse_terrain(MIX), 6) == ["walk", "walk", "rough", "rough", "hilly", "stair"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("moon:1+walk:1", "unknown terrain 'moon'"),
        ("walk:-1+stair:1", "the weight of 'walk' is negative"),
        ("walk:0+stair:0", "the weights sum to 0"),
        ("walk:x+stair:1", "weight 'x' of 'walk' is not a number"),
        ("{walk: true}", "terrain': expected a string or a mapping of names to a number"),
    ],
)
def test_a_bad_mix_is_a_one_line_error(spec, message, tmp_path, capsys):
    with pytest.raises(ConfigError, match=message):
        load("ppo", [f"terrain={spec}"])
    assert main(["train", "--set", f"terrain={spec}", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message.split("'")[0] in err, err
    assert not (tmp_path / "run").exists()  # refused before any work


def _draws(seed, resets=12, n=6):
    batch = SimBatch(load_model(), n, MIX, seed=seed)
    kinds = []
    for _ in range(resets):
        batch.reset(np.arange(n), 2)
        kinds.append(batch.kinds.copy())
    return np.array(kinds), batch


def test_each_env_draws_its_kind_per_reset_seeded_and_reproducible():
    a, _ = _draws(0)
    b, _ = _draws(0)
    c, _ = _draws(1)
    np.testing.assert_array_equal(a, b)
    assert (a != c).any()
    assert len(set(a.ravel())) == 4  # every kind of the mix is met
    for env in range(a.shape[1]):
        assert len(set(a[:, env])) > 1  # an env changes ground between episodes
    # Weights are followed: a mix of three parts stair to one part walk, over many draws.
    batch = SimBatch(load_model(), 1, "walk:1+stair:3", seed=5)
    drawn = []
    for _ in range(400):
        batch.reset(np.arange(1), 2)
        drawn.append(KINDS[batch.kinds[0]])
    assert 0.65 < drawn.count("stair") / 400 < 0.85 and set(drawn) == {"walk", "stair"}


def test_each_env_gets_its_kinds_height_field_geom_and_knee_rule():
    kinds, batch = _draws(3, resets=1, n=8)
    names = batch.kind_names()
    assert set(names) == set(KINDS)
    nrow, ncol = batch.hfield_shape
    for i, kind in enumerate(names):
        model = batch.model(i)
        if kind == "rough":  # drawn per reset from the env's own heights generator, as MyoSuite's rough
            field = batch.hfield(i)
            assert field.std() > 0.01 and -0.021 < field.min() and field.max() < 0.061
        else:
            np.testing.assert_array_equal(batch.hfield(i), heights(kind, None, nrow, ncol).astype(np.float32))
        z = model.geom_pos[model.geom("terrain").id][2]
        assert z == (-10.0 if kind == "walk" else 0.0)  # flat walking hides the height field, as MyoSuite
    np.testing.assert_array_equal(batch.knee_rule, [k != "walk" for k in names])


def test_the_knee_rule_applies_per_env():
    from coevo.sim.task import WalkTask

    task = WalkTask(load_model(), TaskConfig(), MIX)
    s = {"qpos": np.tile(load_model().key_qpos[2], (2, 1))}
    q = {"height": np.array([0.9, 0.9]), "feet": np.full((2, 2), 0.5)}  # above min height, knees too bent
    np.testing.assert_array_equal(task.terminated(s, q, np.array([True, False])), [True, False])


def test_the_terrain_group_gives_the_kind_and_the_ground_ahead():
    env = MyoLegVecEnv(MIX, SimConfig(num_envs=8, threads=1, seed=3))
    assert env.terrain_obs and env.terrain_dim == 4 + 8
    group = env.get_observations()["terrain"].numpy()
    names = env.batch.kind_names()
    np.testing.assert_array_equal(group[:, :4].argmax(1), [KINDS.index(k) for k in names])
    assert group[:, :4].sum(1).tolist() == [1.0] * 8
    for i, kind in enumerate(names):
        m, d = env.batch.model(i), env.batch.datas[i]
        pelvis = d.xpos[m.body("pelvis").id]
        scan = group[i, 4:]
        if kind == "walk":  # the floor, below the pelvis
            np.testing.assert_allclose(scan, -pelvis[2], atol=1e-6)
            continue
        geom = m.geom("terrain").id
        rays = [5.0 - mujoco.mj_rayHfield(m, d, geom, np.array([pelvis[0], pelvis[1] - a, 5.0]), np.array([0, 0, -1.0]))
                for a in 0.2 * np.arange(1, 9)]  # fmt: skip
        tol = 0.02 if kind == "rough" else 1e-3  # MuJoCo's surface is triangulated, the scan bilinear
        np.testing.assert_allclose(scan, np.array(rays) - pelvis[2], atol=tol)
        if kind == "stair":  # the steps ahead: flat at the start, then two steps (0.078 m each) up within 1.6 m
            assert (np.diff(scan) >= -1e-6).all() and scan[0] == scan[1]
            assert scan[-1] - scan[0] == pytest.approx(2 * 0.1 / 3.2 * 2.5, abs=1e-4)
    # One terrain gives no terrain group unless asked for.
    one = MyoLegVecEnv("stair", SimConfig(num_envs=2, threads=1))
    assert "terrain" not in one.get_observations().keys()
    asked = MyoLegVecEnv("stair", SimConfig(num_envs=2, threads=1), TaskConfig(terrain_obs=True))
    assert asked.get_observations()["terrain"][:, KINDS.index("stair")].tolist() == [1.0, 1.0]


def test_the_mirror_keeps_the_terrain_group_and_is_its_own_inverse():
    env = MyoLegVecEnv(MIX, SimConfig(num_envs=4, threads=1))
    obs = env.get_observations()
    twice = env.mirror.observations(env.mirror.observations(obs))
    for key in ("policy", "design", "terrain"):
        torch.testing.assert_close(twice[key], obs[key])
    torch.testing.assert_close(env.mirror.observations(obs)["terrain"], obs["terrain"])


def test_train_resume_and_eval_over_a_mix(small_basis_file, tmp_path):
    from test_train import TINY

    from coevo.rl import checkpoint
    from coevo.rl.evaluate import evaluate, load_controller
    from coevo.rl.train import train

    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}", f"terrain={MIX}", "train.iterations=4",
                           "sim.num_envs=8"])  # fmt: skip
    train(cfg, tmp_path / "run")
    rows = load_table(tmp_path / "run", "training")
    assert (rows.terrain == terrain_spec(MIX)).all()
    met = [k for k in KINDS if rows[f"return_{k}"].notna().any()]
    assert len(met) >= 3  # episodes on most kinds finished in 4 short iterations
    saved = checkpoint.read(tmp_path / "run")
    assert "terrain[12]" in saved["coevo"]["meta"]["obs_layout"]
    assert len(saved["coevo"]["rng"]["terrain_kinds"]) == 8  # the kind draws are saved for resume
    # Resume continues the mix (its kind draws included) to the new budget.
    assert main(["train", "--resume", str(tmp_path / "run"), "--set", "train.iterations=6"]) == 0
    assert load_table(tmp_path / "run", "training").iteration.tolist() == list(range(6))
    # Evaluation splits its episodes over the mix, and reports each terrain.
    ctl = load_controller(tmp_path / "run")
    assert ctl.design_policy is not None and ctl.design_policy.normalizer.mean.shape[0] == 403 + 12
    result = evaluate(ctl, np.ones((80, 3)), ctl.cfg.terrain, episodes=4, seed=1)
    assert [e["terrain"] for e in result["per_episode"]] == list(KINDS)
    assert set(result["per_terrain"]) == set(KINDS)
    again = evaluate(ctl, np.ones((80, 3)), ctl.cfg.terrain, episodes=4, seed=1)
    assert [e["return"] for e in again["per_episode"]] == [e["return"] for e in result["per_episode"]]
    # On one terrain the controller still gets the group it reads.
    assert evaluate(ctl, np.ones((80, 3)), "stair", episodes=1)["per_terrain"].keys() == {"stair"}
    assert main(["eval", str(tmp_path / "run"), "--terrain", "walk:1+stair:1", "--episodes", "2"]) == 0
    ev = load_table(tmp_path / "run", "evaluations")
    assert ev.terrain_kind.tolist() == ["walk", "stair"]


def test_a_sweep_over_a_mix_scores_each_body_on_every_terrain(small_basis_file, tmp_path):
    from test_sweep import TINY as SWEEP

    from coevo.search.driver import sweep

    cfg = load("ppo", [*SWEEP, f"design.basis={small_basis_file}", f"terrain={MIX}", "sweep.eval_episodes=4",
                           "sweep.generations=1", "sweep.workers=1"])  # fmt: skip
    sweep(cfg, tmp_path / "sweep")
    cand = load_table(tmp_path / "sweep", "candidates")
    per = cand[[f"return_{k}" for k in KINDS]]
    assert per.notna().all().all()  # one episode on each terrain per candidate
    np.testing.assert_allclose(cand.fitness, per.mean(axis=1))  # the split is even: fitness is their mean


def test_the_design_policy_picks_a_body_per_terrain(small_basis_file, tmp_path):
    from test_train import TINY

    from coevo.rl.evaluate import design_per_terrain, evaluate, load_controller
    from coevo.rl.train import train

    cfg = load("ppo", [*TINY, f"design.basis={small_basis_file}", f"terrain={MIX}", "train.iterations=3",
                           "sim.num_envs=8", "train.design_policy.learning_rate=0.05"])  # fmt: skip
    train(cfg, tmp_path / "run")
    ctl = load_controller(tmp_path / "run")
    bodies = design_per_terrain(ctl, list(KINDS))
    assert set(bodies) == set(KINDS) and all(b["triads"].shape == (80, 3) for b in bodies.values())
    zs = np.array([bodies[k]["z"] for k in KINDS])
    assert np.abs(zs - zs.mean(0)).max() > 0  # the terrain group reaches the design policy: bodies differ
    # Evaluated with the policy's bodies: each episode's body is the one of its start state, the same per kind
    # on the fixed grounds (rough's ground ahead, and so its body, changes with every draw).
    result = evaluate(ctl, None, ctl.cfg.terrain, episodes=4, seed=0)
    for e in result["per_episode"]:
        if e["terrain"] != "rough":
            np.testing.assert_allclose(e["z"], bodies[e["terrain"]]["z"], atol=1e-5)
    assert main(["eval", str(tmp_path / "run"), "--design", "policy", "--episodes", "4"]) == 0
    assert main(["render", str(tmp_path / "run"), "--design", "policy"]) == 2
