import pytest
import yaml

from coevo.config import ConfigError, flatten, to_dict
from coevo.experiment import ExperimentConfig, config_label, default_config_path, load, make_env


def test_default_file_matches_code_defaults_and_states_every_key():
    assert to_dict(load(default_config_path())) == to_dict(ExperimentConfig())
    # The README says default.yaml holds every key: a key left out would read as its default unseen.
    stated = flatten(yaml.safe_load(default_config_path().read_text()))
    assert sorted(set(flatten(to_dict(ExperimentConfig()))) - set(stated)) == []


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("basis.sampels=10", "unknown config key 'basis.sampels'"),
        ("terrain=moon", "config key 'terrain': unknown terrain 'moon'"),
        ("basis.samples=ten", "config key 'basis.samples': expected an integer"),
        ("basis.hold_time=0", "config key 'basis.hold_time': must be > 0.0"),
        ("basis.symmetric=3", "config key 'basis.symmetric': expected true/false"),
        ("design.space=random", "config key 'design.space': expected one of"),
        ("design.params=[sigma,sigma]", "config key 'design.params': repeated"),
        ("design.k=0", "config key 'design.k': must be >= 1"),
        ("nokey", "expected key=value"),
    ],
)
def test_bad_values_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load(overrides=[override])


def test_yaml_file_errors(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("basis:\n  samples: 500\ndesign:\n  params: [nu]\n")
    cfg = load(f)
    assert cfg.basis.samples == 500 and cfg.design.params == ("nu",)
    f.write_text("basis: [1, 2]\n")
    with pytest.raises(ConfigError, match="config key 'basis': expected a mapping"):
        load(f)
    f.write_text("basis: {samples: 1\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load(f)
    with pytest.raises(ConfigError, match="not found"):
        load(tmp_path / "missing.yaml")


def test_a_config_of_layers_lays_each_over_the_ones_before(tmp_path, monkeypatch):
    # fixed states the design space, ppo the learner: together both, and the later layer wins a key both state.
    both = load("fixed+ppo")
    assert (both.design.space, both.train.algorithm, both.sim.num_envs) == ("fixed", "ppo", 64)
    assert load("fixed+direct").design.space == "direct" and load("direct+fixed").design.space == "fixed"
    mirror = tmp_path / "mirror.yaml"
    mirror.write_text("train:\n  symmetry:\n    augmentation: true\n")
    layered = load(f"sac+{mirror}", ["train.seed=3"])
    assert layered.train.symmetry.augmentation and layered.train.algorithm == "sac" and layered.train.seed == 3
    assert config_label(f"fixed+sac+{mirror}") == "fixed+sac+mirror"
    # A file whose own name holds a + is that file, not layers.
    odd = tmp_path / "a+b.yaml"
    odd.write_text("design:\n  space: direct\n")
    assert load(odd).design.space == "direct" and config_label(odd) == "a+b"
    with pytest.raises(ConfigError, match="config 'fixed\\+': an empty part"):
        load("fixed+")
    with pytest.raises(ConfigError, match="config file not found: nope"):
        load("fixed+nope")


def test_a_config_file_lays_its_keys_over_the_base_it_names(tmp_path):
    # base: a shipped name or a file beside it, itself perhaps with a base; its keys under the file's own.
    (tmp_path / "short.yaml").write_text("base: ppo\ntask:\n  max_episode_steps: 30\n")
    (tmp_path / "mine.yaml").write_text("base: short.yaml\nsim:\n  num_envs: 8\n")
    cfg = load(tmp_path / "mine.yaml")
    assert (cfg.train.algorithm, cfg.task.max_episode_steps, cfg.sim.num_envs) == ("ppo", 30, 8)
    assert config_label(tmp_path / "mine.yaml") == "mine"  # the label names what was asked for
    assert load(f"{tmp_path / 'mine.yaml'}+sac").train.algorithm == "sac"
    assert load("legacy").train.algorithm == "ppo" and load("legacy").train.network.distribution == "gaussian"
    (tmp_path / "loop.yaml").write_text("base: mine.yaml\n")
    (tmp_path / "short.yaml").write_text("base: loop.yaml\n")
    with pytest.raises(ConfigError, match="base chain comes back to it"):
        load(tmp_path / "mine.yaml")
    (tmp_path / "bad.yaml").write_text("base: [ppo]\n")
    with pytest.raises(ConfigError, match="base must name a config"):
        load(tmp_path / "bad.yaml")
    (tmp_path / "gone.yaml").write_text("base: nowhere\n")
    with pytest.raises(ConfigError, match="config file not found: nowhere"):
        load(tmp_path / "gone.yaml")


def test_env_from_config():
    env = make_env(
        load(overrides=["terrain=stair", "sim.num_envs=3", "task.max_episode_steps=7", "task.reward.act_mag=-1.0"])
    )
    assert env.num_envs == 3 and env.max_episode_length == 7 and env.task.terrain == "stair"
    assert env.task_cfg.reward.act_mag == -1.0
    env.close()


def test_shipped_configs_load_and_build_their_design_spaces(small_basis_file, muscle_names, tmp_path, model):
    from coevo.experiment import changes, shipped_configs
    from coevo.morphology.spaces import make_space
    from coevo.morphology.spectral import compute_basis

    names = set(shipped_configs())
    assert {"default", "fixed", "direct", "sigma_only", "nu_only", "kappa_only", "no_symmetry"} <= names
    expected = {"default": 15, "fixed": 0, "direct": 240, "sigma_only": 5, "nu_only": 5, "kappa_only": 5}
    for name, dim in expected.items():
        cfg = load(name, [f"design.basis={small_basis_file}"] if name not in ("fixed", "direct") else [])
        assert make_space(cfg.design, muscle_names).dim == dim, name
    assert changes("random_starts") == {"task.random_start": True, "sweep.eval_policy": "expected",
                                        "sweep.eval_seeds": "fixed"}  # fmt: skip
    assert changes("walking") == {"sim.num_envs": 64, "train.steps_per_env": 48, "train.algorithm": "ppo",
                                  "train.init": "sde-sac", "train.network.distribution": "sigmoid",
                                  "train.network.init_noise_std": 0.1, "train.ppo.schedule": "adaptive",
                                  "sweep.eval_episodes": 8}  # fmt: skip
    # ppo states what PPO's learner changes from the default's SAC, and sac repeats the default.
    assert changes("ppo") == {"sim.num_envs": 64, "train.steps_per_env": 48, "train.algorithm": "ppo",
                              "train.network.activation": "elu", "train.network.distribution": "synergy",
                              "train.network.init_noise_std": 0.5, "sweep.finetune_iterations": 5,
                              "sweep.eval_policy": "mean"}  # fmt: skip
    assert changes("sac") == {}
    cfg = load("no_symmetry")
    assert cfg.basis.symmetric is False and cfg.design.basis != load().design.basis
    asym = compute_basis(model, cfg.basis.__class__(samples=300, symmetric=False), "m", progress=False)
    path = asym.save(tmp_path / "asym.npz")
    space = make_space(load("no_symmetry", [f"design.basis={path}"]).design, muscle_names)
    assert space.dim == 15 and space.groups.n_groups == 80
    with pytest.raises(ConfigError, match="shipped configs: .*sigma_only"):
        load("sigma_onyl")
