import json
import subprocess
import sys

import gymnasium as gym
import myosuite  # noqa: F401  (registers MyoSuite's envs: the parity reference)
import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict

from coevo.errors import InputError
from coevo.morphology.triad import DesignError, MuscleParams
from coevo.sim.task import RewardWeights, TaskConfig
from coevo.sim.terrain import TERRAINS
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig


def make(terrain="walk", n=2, **task):
    return MyoLegVecEnv(terrain, SimConfig(num_envs=n), TaskConfig(**task))


def test_vecenv_contract():
    env = make(n=3, max_episode_steps=4)
    assert isinstance(env, VecEnv)
    assert env.num_envs == 3 and env.num_actions == 80 and env.max_episode_length == 4
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and obs.batch_size == torch.Size([3])
    assert obs["policy"].shape == (3, 403) and obs["policy"].dtype == torch.float32
    assert obs["design"].shape == (3, 240) and torch.all(obs["design"] == 0)  # unmodified body
    # A gentle constant excitation keeps the bodies up for 4 steps: all four end in a time-out.
    for _ in range(4):
        obs, rew, dones, extras = env.step(torch.full((3, 80), 0.05))
        assert rew.shape == (3,) and rew.dtype == torch.float32 and dones.shape == (3,)
        assert extras["time_outs"].shape == (3,) and extras["time_outs"].dtype == torch.bool
        assert "Sim/diverged" in extras["log"]
    assert dones.all() and extras["time_outs"].all()
    assert torch.all(env.episode_length_buf == 0)
    assert extras["log"]["Episode/length"].tolist() == [4.0, 4.0, 4.0]
    assert torch.isfinite(extras["log"]["Episode/return"]).all()
    env.close()


def test_falls_terminate_without_time_out():
    env = make(n=2)
    for _ in range(200):
        _, _, dones, extras = env.step(torch.ones(2, 80))  # full excitation: the body collapses
        if dones.any():
            break
    assert dones.any() and not extras["time_outs"][dones].any()
    assert (extras["log"]["Episode/fell"] == 1).all()


def test_rsl_rl_runner_trains_on_it(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    env = make(n=4, max_episode_steps=10)  # every episode ends within the 16 steps collected
    cfg = {
        "num_steps_per_env": 8,
        "save_interval": 100,
        "obs_groups": {"actor": ["policy", "design"], "critic": ["policy", "design"]},
        "actor": {
            "class_name": "rsl_rl.models.MLPModel",
            "hidden_dims": [32, 32],
            "activation": "elu",
            "distribution_cfg": {"class_name": "rsl_rl.modules.GaussianDistribution", "init_std": 0.3},
        },
        "critic": {"class_name": "rsl_rl.models.MLPModel", "hidden_dims": [32, 32], "activation": "elu"},
        "algorithm": {
            "class_name": "rsl_rl.algorithms.PPO",
            "num_learning_epochs": 1,
            "num_mini_batches": 2,
            "learning_rate": 1e-3,
            "schedule": "fixed",
        },
        "multi_gpu": None,
    }
    cfg["logger"] = "tensorboard"
    runner = OnPolicyRunner(env, cfg, log_dir=str(tmp_path), device="cpu")
    before = [p.clone() for p in runner.alg.actor.parameters()]
    runner.learn(2)
    assert any(not torch.equal(a, b) for a, b in zip(before, runner.alg.actor.parameters(), strict=True))
    # Our episode statistics went through rsl-rl's logger into TensorBoard event files.
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    assert {"Episode/return", "Episode/length", "Episode/vel_reward", "Sim/diverged"} <= set(events.Tags()["scalars"])
    runner.save(str(tmp_path / "model.pt"))
    assert (tmp_path / "model.pt").stat().st_size > 0


def test_two_designs_two_forces():
    env = make(n=2, frame_skip=1)
    strong = np.ones((80, 3))
    strong[:, 0] = 1.5
    env.set_designs(np.stack([np.ones((80, 3)), strong]), now=True)
    # Straight after reset (zero activation) only passive force acts: exactly ×1.5.
    f0 = np.stack([d.actuator_force for d in env.batch.datas])
    stretched = np.abs(f0[0]) > 1.0
    assert stretched.sum() >= 5
    np.testing.assert_allclose(f0[1], 1.5 * f0[0], rtol=1e-12)
    # After one 1 ms step with the same excitation, active force follows σ too (states differ only slightly).
    env.step(torch.full((2, 80), 0.8))
    f1 = np.stack([d.actuator_force for d in env.batch.datas])
    big = np.abs(f1[0]) > 10.0
    ratio = f1[1][big] / f1[0][big]
    np.testing.assert_allclose(ratio, 1.5, rtol=5e-2)
    assert np.median(ratio) == pytest.approx(1.5, rel=5e-3)
    np.testing.assert_allclose(env.get_observations()["design"][1].reshape(80, 3)[:, 0], 1.0)  # σ at the top
    # A design takes effect at the next reset unless now=True.
    env.set_designs(np.ones((80, 3)), env_ids=[1])
    assert env.designs[1, 0, 0] == 1.5
    with pytest.raises(DesignError, match="sigma of muscle"):
        env.set_designs(np.full((80, 3), 1.7))
    with pytest.raises(InputError, match="shape"):
        env.set_designs(np.ones((3, 80, 3)))


def _parity(terrain, triads, seed=7, steps=60, random_start=False):
    ref = gym.make(TERRAINS[terrain], reset_type="random" if random_start else "init")
    env = MyoLegVecEnv(terrain, SimConfig(num_envs=1, seed=seed), TaskConfig(random_start=random_start), designs=triads)
    if triads is not None:
        gain, bias = MuscleParams(ref.unwrapped.model).rows(triads)
        ref.unwrapped.model.actuator_gainprm[:] = gain
        ref.unwrapped.model.actuator_biasprm[:] = bias
        np.testing.assert_array_equal(env.designs[0], triads)
    o_ref, _ = ref.reset(seed=seed)
    np.testing.assert_array_equal(env.batch.hfield(0), ref.unwrapped.model.hfield_data)
    np.testing.assert_allclose(env.get_observations()["policy"][0].numpy(), o_ref, rtol=0, atol=1e-6)
    rng = np.random.default_rng(1)
    for t in range(steps):
        a = rng.uniform(0, 1, 80).astype(np.float32)
        o_ref, r_ref, term, trunc, _ = ref.step(a)
        obs, r, d, _ = env.step(torch.as_tensor(a)[None])
        assert bool(d[0]) == (term or trunc), f"step {t}"
        assert r[0].item() == pytest.approx(r_ref, abs=1e-5)
        if d[0]:
            return t
        np.testing.assert_allclose(obs["policy"][0].numpy(), o_ref, rtol=0, atol=1e-6)
    return steps


@pytest.mark.parametrize("terrain", list(TERRAINS))
def test_parity_with_myosuite_default_body(terrain):
    assert _parity(terrain, None) > 10


@pytest.mark.parametrize("terrain", list(TERRAINS))
def test_parity_with_myosuite_modified_body(terrain):
    rng = np.random.default_rng(4)
    triads = rng.uniform([0.5, 0.5, 0.5], [1.5, 1.5, 2.0], size=(80, 3))
    assert _parity(terrain, triads) > 5


@pytest.mark.parametrize("terrain", ["walk", "rough"])
def test_parity_with_myosuite_random_start(terrain):
    # MyoSuite's reset_type="random": keyframe 2 or 3 and jittered joints, drawn as MyoSuite draws them.
    assert _parity(terrain, None, seed=3, random_start=True) > 5
    starts = MyoLegVecEnv(terrain, SimConfig(num_envs=6, seed=0), TaskConfig(random_start=True))
    qpos = np.stack([d.qpos.copy() for d in starts.batch.datas])
    assert len({tuple(np.round(q, 12)) for q in qpos}) == 6  # every env starts elsewhere
    keys = starts.batch.model(0).key_qpos
    assert all(q[2] in (keys[2][2], keys[3][2]) for q in qpos)  # the root's height is a keyframe's, unjittered
    with pytest.raises(InputError, match="task.random_start"):
        MyoLegVecEnv("walk", SimConfig(num_envs=1), TaskConfig(reset_keyframe=3, random_start=True))


def test_divergence_is_reset_counted_and_survived(tmp_path, monkeypatch, caplog):
    monkeypatch.chdir(tmp_path)
    env = make(n=2)
    env.step(torch.full((2, 80), 0.1))
    env.batch.datas[0].qvel[:] = np.nan
    obs, rew, dones, extras = env.step(torch.full((2, 80), 0.1))
    assert extras["diverged"].tolist() == [True, False]
    assert dones[0] and not extras["time_outs"][0]
    assert rew[0] == 0 and torch.isfinite(rew).all()
    assert torch.isfinite(obs["policy"]).all()
    assert extras["log"]["Sim/diverged"] == 1 and env.diverged_total == 1
    assert env.episode_length_buf.tolist() == [0, 2]
    # An exploding velocity: MuJoCo warns (and resets the sim itself); the warning is caught.
    env.batch.datas[1].qacc_warmstart[:] = 1e30
    env.batch.datas[1].qvel[:] = 1e30
    obs, rew, dones, extras = env.step(torch.full((2, 80), 0.1))
    assert extras["diverged"][1] and env.diverged_total == 2
    assert torch.isfinite(obs["policy"]).all() and torch.isfinite(rew).all()
    # MuJoCo's warning went to our logger, not to a MUJOCO_LOG.TXT in the working directory.
    assert any("MuJoCo:" in r.getMessage() and "unstable" in r.getMessage() for r in caplog.records)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_seeded_determinism():
    def run(seed):
        env = MyoLegVecEnv("rough", SimConfig(num_envs=2, seed=seed))
        g = torch.Generator().manual_seed(0)
        out = [env.step(torch.rand(2, 80, generator=g))[0]["policy"] for _ in range(5)]
        return env.batch.hfield(1).copy(), torch.stack(out)

    h1, o1 = run(3)
    h2, o2 = run(3)
    h3, _ = run(4)
    np.testing.assert_array_equal(h1, h2)
    assert torch.equal(o1, o2)
    assert not np.array_equal(h1, h3)


def test_bad_actions_are_clear_errors():
    env = make(n=2)
    with pytest.raises(InputError, match=r"shape \(2, 80\)"):
        env.step(torch.zeros(2, 79))
    a = torch.zeros(2, 80)
    a[1, 5] = float("nan")
    with pytest.raises(InputError, match=f"env 1, muscle '{env.muscle_names[5]}'"):
        env.step(a)


@pytest.mark.parametrize("terrain", ["walk", "rough"])
def test_threads_give_identical_results(terrain):
    a = MyoLegVecEnv(terrain, SimConfig(num_envs=4, threads=1))
    b = MyoLegVecEnv(terrain, SimConfig(num_envs=4, threads=2))
    for _ in range(5):
        act = torch.rand(4, 80)
        oa, ra, _, _ = a.step(act)
        ob, rb, _, _ = b.step(act)
        assert torch.equal(oa["policy"], ob["policy"]) and torch.equal(ra, rb)
    b.close()


def test_split_control_step_equals_mj_step_and_forward():
    import mujoco

    env = make(n=1)
    m, d = env.batch.model(0), env.batch.datas[0]
    ref = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, ref, env.task_cfg.reset_keyframe)
    mujoco.mj_forward(m, ref)
    rng = np.random.default_rng(0)
    for _ in range(15):
        a = rng.uniform(0, 1, 80)
        ref.ctrl[:] = a
        mujoco.mj_step(m, ref, 10)
        mujoco.mj_forward(m, ref)  # what MyoSuite does after every control step
        env.batch.step(a[None], 10)
        for f in (
            "qpos",
            "qvel",
            "act",
            "xpos",
            "xipos",
            "xquat",
            "cvel",
            "actuator_length",
            "actuator_velocity",
            "actuator_force",
        ):
            np.testing.assert_array_equal(getattr(d, f), getattr(ref, f), err_msg=f)


def test_bench_json():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "coevo.cli",
            "bench",
            "sim",
            "--json",
            "--seconds",
            "0.2",
            "--envs",
            "2",
            "--threads",
            "1",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    fig = json.loads(out.stdout)
    whats = {r["what"] for r in fig["rows"]}
    assert {"raw mj_step (same bodies)", "MyoSuite env.step", "coevo VecEnv"} <= whats
    assert all(r["physics_steps_per_s"] > 0 and r["physics_steps_per_cpu_s"] > 0 for r in fig["rows"])
    assert set(fig["ratios"]["2"]) >= {"vecenv_1thread_over_raw", "vecenv_threads_speedup", "vecenv_over_myosuite"}
    # The mixed-terrain rows: each terrain of the mix alone and the mix, compared with the slowest alone.
    assert {f"coevo VecEnv on {k}" for k in ("walk", "rough", "hilly", "stair")} | {"coevo VecEnv on the mix"} <= whats
    mixing = fig["mixing"]
    assert mixing["slowest"] in ("walk", "rough", "hilly", "stair") and mixing["mix_over_slowest"] > 0


def test_reward_weights_come_from_the_config():
    a = make(n=2)
    b = make(n=2, reward=RewardWeights(act_mag=-10.0))
    act = torch.full((2, 80), 0.4)
    oa, ra, _, _ = a.step(act)
    ob, rb, _, _ = b.step(act)
    assert torch.equal(oa["policy"], ob["policy"])
    effort = np.linalg.norm(oa["policy"][:, a.task.layout["act"]].numpy().astype(float), axis=1) / 80
    assert (effort > 0).all()
    np.testing.assert_allclose((rb - ra).numpy(), -10.0 * effort, rtol=1e-4, atol=1e-5)


def test_envs_sharing_a_thread_model_keep_their_own_body_and_ground():
    # Env 2 of a batch (seed 5) is the same simulation as a lone env seeded 7, though it shares its thread's model.
    rng = np.random.default_rng(0)
    triads = rng.uniform([0.5, 0.5, 0.5], [1.5, 1.5, 2.0], size=(3, 80, 3))
    batch = MyoLegVecEnv("rough", SimConfig(num_envs=3, seed=5), designs=triads)
    lone = MyoLegVecEnv("rough", SimConfig(num_envs=1, seed=7), designs=triads[2])
    np.testing.assert_array_equal(batch.batch.hfield(2), lone.batch.hfield(0))
    assert not np.array_equal(batch.batch.hfield(1), batch.batch.hfield(2))
    for _ in range(8):
        act = torch.rand(3, 80)
        ob, rb, _, _ = batch.step(act)
        ol, rl, _, _ = lone.step(act[2:])
        assert torch.equal(ob["policy"][2], ol["policy"][0]) and rb[2] == rl[0]


def test_a_process_holding_a_large_batch_can_still_fork():
    # MyoLeg's <size> made MuJoCo reserve 1.3 GB per MjData: 64 envs reserved 85 GB, and Ray's ray.init (a fork
    # with a preexec_fn, so no vfork) failed with ENOMEM once a test process had trained in-process.
    from coevo.sim.myoleg import ARENA_BYTES

    env = MyoLegVecEnv("walk", SimConfig(num_envs=64, threads=1))
    env.step(torch.rand(64, env.num_actions))
    assert all(d.narena == ARENA_BYTES for d in env.batch.datas)
    assert max(d.maxuse_arena for d in env.batch.datas) < ARENA_BYTES / 50  # the headroom the bound relies on
    out = subprocess.run([sys.executable, "-c", "print('forked')"], preexec_fn=lambda: None, capture_output=True)
    assert out.stdout.strip() == b"forked"
    env.close()
