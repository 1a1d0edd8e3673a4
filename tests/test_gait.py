"""Gait metrics on known motions of the real MyoLeg model (kinematics through MuJoCo), and in evaluations."""

import math

import mujoco
import numpy as np
import pytest

from coevo.results import load as load_table
from coevo.sim.gait import FORWARD, GaitProbe, GaitTrace, gait_metrics

DT = 0.01  # the control step (frame_skip 10 x 1 ms)


def _play(model, seconds, pose):
    """Drive the real model's joints by ``pose(t, qpos)`` from the standing keyframe; trace what the probe sees."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    start = data.qpos.copy()
    probe, trace = GaitProbe(model), GaitTrace(dt=DT)
    for k in range(int(round(seconds / DT)) + 1):
        data.qpos[:] = start
        pose(k * DT, data.qpos)
        mujoco.mj_forward(model, data)  # positions and contacts
        probe.sample(data, trace)
    return gait_metrics(trace)


def _hip(model, name):
    return model.jnt_qposadr[model.joint(name).id]


def _walk(model, f, speed, right_phase=math.pi, right_amplitude=0.4):
    """Root moving forward at ``speed``, hips swinging at ``f`` Hz (right leg half a cycle later by default)."""
    hl, hr = _hip(model, "hip_flexion_l"), _hip(model, "hip_flexion_r")

    def pose(t, q):
        q[:3] += FORWARD * speed * t
        q[hl] = 0.4 * math.sin(2 * math.pi * f * t)
        q[hr] = right_amplitude * math.sin(2 * math.pi * f * t + right_phase)

    return pose


def test_a_body_standing_still_has_no_speed_and_no_steps(model):
    g = _play(model, 3.0, lambda t, q: None)
    assert g["speed"] == pytest.approx(0, abs=1e-9) and g["distance"] == pytest.approx(0, abs=1e-9)
    assert g["step_frequency"] == 0 and math.isnan(g["stride_length"]) and math.isnan(g["symmetry"])
    assert g["crossed_fraction"] == 0


@pytest.mark.parametrize("f", [0.8, 1.25])
def test_an_alternating_hip_swing_has_the_step_frequency_it_was_given(model, f):
    g = _play(model, 6.0, _walk(model, f, speed=1.0))
    assert g["stride_frequency"] == pytest.approx(f, rel=0.03)
    assert g["step_frequency"] == pytest.approx(2 * f, rel=0.03)  # two steps per stride
    assert g["speed"] == pytest.approx(1.0, rel=1e-6) and g["distance"] == pytest.approx(6.0, rel=1e-6)
    assert g["stride_length"] == pytest.approx(1.0 / f, rel=0.03)
    assert g["symmetry"] == pytest.approx(1.0, abs=0.02)  # mirrored legs
    assert g["crossed_fraction"] == 0


def test_symmetry_and_crossing_fall_for_gaits_that_are_not_mirrored(model):
    # Right leg a quarter cycle off and with a smaller swing: still stepping, no longer symmetric.
    lopsided = _play(model, 6.0, _walk(model, 1.0, speed=1.0, right_phase=math.pi / 2, right_amplitude=0.25))
    assert lopsided["symmetry"] < 0.8
    # Hips adducted so the feet pass each other sideways: the scissor gait of the paper's sigma-only ablation.
    al, ar = _hip(model, "hip_adduction_l"), _hip(model, "hip_adduction_r")
    walk = _walk(model, 1.0, speed=1.0)

    def scissor(t, q):
        walk(t, q)
        q[al] = q[ar] = 0.35

    crossed = _play(model, 4.0, scissor)
    assert crossed["crossed_fraction"] > 0.9
    assert _play(model, 4.0, walk)["crossed_fraction"] == 0


def test_feet_touching_the_ground_count_as_stance(model):
    root_z = 2  # the free joint's z: lowered until the feet meet the floor

    def planted(t, q):
        q[root_z] -= 0.03

    assert _play(model, 1.0, planted)["duty_factor"] == 1.0
    assert _play(model, 1.0, lambda t, q: q.__setitem__(root_z, q[root_z] + 0.3))["duty_factor"] == 0.0


def test_an_evaluation_reports_gait_metrics_per_episode_and_as_means(tmp_path, small_basis_file):
    from coevo.cli import main
    from coevo.rl.evaluate import evaluate, load_controller

    run = tmp_path / "run"
    sets = ["train.iterations=1", "sim.num_envs=2", "sim.threads=1", "train.steps_per_env=8",
            "task.max_episode_steps=15", f"design.basis={small_basis_file}"]  # fmt: skip
    assert main(["train", "--out", str(run), *[a for s in sets for a in ("--set", s)]]) == 0
    ctl = load_controller(run)
    result = evaluate(ctl, ctl.space.decode(ctl.default_z()).triads, "walk", 2, 0)
    for e in result["per_episode"]:
        assert set(e["gait"]) >= {"speed", "step_frequency", "duty_factor", "symmetry", "crossed_fraction"}
        assert math.isfinite(e["gait"]["speed"]) and 0 <= e["gait"]["duty_factor"] <= 1
    speeds = [e["gait"]["speed"] for e in result["per_episode"]]
    assert result["gait"]["speed"] == pytest.approx(np.mean(speeds))
    # coevo eval writes one evaluations row per episode into the run folder, gait metrics included.
    assert main(["eval", str(run), "--episodes", "3", "--seed", "5"]) == 0
    rows = load_table(run, "evaluations")
    assert rows.episode.tolist() == [0, 1, 2] and rows.episode_seed.tolist() == [5, 6, 7]
    assert np.isfinite(rows.gait_speed).all() and rows.z.map(len).eq(ctl.space.dim).all()
    assert rows.design.eq("design policy mean").all() and rows.iteration.eq(ctl.iteration).all()
