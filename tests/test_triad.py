import mujoco
import numpy as np
import pytest

from coevo.morphology.triad import (
    BOUNDS,
    DesignError,
    MuscleParams,
    clip_triads,
    native_force,
    normalized_length,
    passive_force_length,
)
from coevo.sim.terrain import TERRAINS, apply_terrain

_BASE = {}


def forces(model, triads, act, key=2, qvel_scale=1.0):
    """actuator_force at keyframe ``key`` (a mid-stride pose with velocities) with activation ``act``."""
    # Base rows are captured once per model, so successive designs never compound.
    _BASE.setdefault(id(model), (model, MuscleParams(model)))[1].apply(model, triads)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, key)
    data.qvel[:] *= qvel_scale
    data.act[:] = act
    mujoco.mj_forward(model, data)
    return data.actuator_force.copy(), data


def triad(n, sigma=1.0, nu=1.0, kappa=1.0):
    t = np.ones((n, 3))
    t[:, 0], t[:, 1], t[:, 2] = sigma, nu, kappa
    return t


def test_sigma_scales_active_and_passive_force_exactly(model):
    n = model.nu
    base_active, _ = forces(model, triad(n), act=0.7)
    base_passive, _ = forces(model, triad(n), act=0.0)
    strong_active, _ = forces(model, triad(n, sigma=1.5), act=0.7)
    strong_passive, _ = forces(model, triad(n, sigma=1.5), act=0.0)
    assert (np.abs(base_passive) > 1.0).sum() >= 5, "the pose should stretch some muscles"
    np.testing.assert_allclose(strong_active, 1.5 * base_active, rtol=1e-12)
    np.testing.assert_allclose(strong_passive, 1.5 * base_passive, rtol=1e-12)


def test_nu_changes_only_force_velocity(model):
    n = model.nu
    # With velocities: active force changes where muscles move; passive force never changes.
    a1, data = forces(model, triad(n), act=1.0)
    a2, _ = forces(model, triad(n, nu=1.5), act=1.0)
    p1, _ = forces(model, triad(n), act=0.0)
    p2, _ = forces(model, triad(n, nu=1.5), act=0.0)
    np.testing.assert_array_equal(p1, p2)
    moving = np.abs(data.actuator_velocity) > 1e-3
    assert moving.sum() > 10
    assert (np.abs(a2 - a1)[moving] > 1e-6).all()
    # At rest FV = 1: ν has no effect at all.
    r1, _ = forces(model, triad(n), act=1.0, qvel_scale=0.0)
    r2, _ = forces(model, triad(n, nu=1.5), act=1.0, qvel_scale=0.0)
    np.testing.assert_allclose(r1, r2, rtol=1e-12)
    # ν rescales velocity: the curve at ν·v with ν·vmax equals the base curve at v.
    params = MuscleParams(model)
    gain, _ = params.rows(triad(n, nu=1.5))
    i = 10
    lr, acc0 = model.actuator_lengthrange[i], model.actuator_acc0[i]
    for v in (-3.0, -1.0, 0.5):
        fast = native_force("active", gain[i], lr, acc0, [1.0], velocity=1.5 * v)
        base = native_force("active", params.base_gain[i], lr, acc0, [1.0], velocity=v)
        np.testing.assert_allclose(fast, base, rtol=1e-12)
    assert np.array_equal(gain[:, 6], params.rows(triad(n, nu=1.5))[1][:, 6])  # arrays kept identical


def test_native_passive_curve_is_the_documented_formula(model):
    lengths = np.linspace(0.5, 4.0, 71)
    for i in range(model.nu):
        row = model.actuator_biasprm[i]
        native = native_force("passive", row, model.actuator_lengthrange[i], model.actuator_acc0[i], lengths)
        ours = passive_force_length(lengths, row[5], row[7]) * row[2]
        np.testing.assert_allclose(native, ours, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("kappa", [0.5, 2.0])
def test_kappa_scales_passive_strain_and_leaves_active_force(model, kappa):
    n = model.nu
    params = MuscleParams(model)
    _, bias = params.rows(triad(n, kappa=kappa))
    lengths = np.linspace(0.8, 1.8, 41)
    for i in range(n):
        lr, acc0 = model.actuator_lengthrange[i], model.actuator_acc0[i]
        got = native_force("passive", bias[i], lr, acc0, lengths)
        want = native_force("passive", params.base_bias[i], lr, acc0, 1.0 + kappa * (lengths - 1.0))
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    # In the live simulation: passive force follows the documented curve at the muscle's actual length;
    # the active part (force at act=1 minus force at act=0) does not change.
    p, data = forces(model, triad(n, kappa=kappa), act=0.0)
    length = normalized_length(model, data)
    expected = passive_force_length(1.0 + kappa * (length - 1.0), params.base_bias[:, 5], params.base_bias[:, 7])
    np.testing.assert_allclose(-p, expected * params.base_bias[:, 2], rtol=1e-9, atol=1e-9)
    assert (np.abs(p) > 1.0).sum() >= 5
    a, _ = forces(model, triad(n, kappa=kappa), act=1.0)
    a1, _ = forces(model, triad(n), act=1.0)
    p1, _ = forces(model, triad(n), act=0.0)
    np.testing.assert_allclose(a - p, a1 - p1, rtol=1e-9, atol=1e-9)
    if kappa > 1:
        assert (np.abs(p) >= np.abs(p1) - 1e-9).all() and (np.abs(p) > np.abs(p1)).any()


def test_rows_batched_equal_single_application(model):
    params = MuscleParams(model)
    rng = np.random.default_rng(0)
    designs = rng.uniform([0.5, 0.5, 0.5], [1.5, 1.5, 2.0], size=(4, model.nu, 3))
    gain, bias = params.rows(designs)
    assert gain.shape == (4, model.nu, 10) and bias.shape == (4, model.nu, 10)
    for j in range(4):
        params.apply(model, designs[j])
        np.testing.assert_array_equal(model.actuator_gainprm, gain[j])
        np.testing.assert_array_equal(model.actuator_biasprm, bias[j])
    # No compounding: applying the same design twice equals applying it once.
    params.apply(model, designs[0])
    params.apply(model, designs[0])
    np.testing.assert_array_equal(model.actuator_gainprm, gain[0])


def test_ones_leave_the_model_unmodified(model):
    before = (model.actuator_gainprm.copy(), model.actuator_biasprm.copy())
    MuscleParams(model).apply(model, np.ones((model.nu, 3)))
    np.testing.assert_allclose(model.actuator_gainprm, before[0], rtol=1e-15)
    np.testing.assert_allclose(model.actuator_biasprm, before[1], rtol=1e-15)


def test_bounds_clip_and_report_or_strict_error(muscle_names):
    n = len(muscle_names)
    t = np.ones((n, 3))
    t[3, 0] = 1.7  # sigma above 1.5
    t[7, 2] = 0.2  # kappa below 0.5
    c = clip_triads(t, muscle_names)
    assert c.triads[3, 0] == BOUNDS["sigma"][1] and c.triads[7, 2] == BOUNDS["kappa"][0]
    assert c.clip_l1 == pytest.approx(0.2 + 0.3)
    assert c.clip_max == pytest.approx(0.3)
    with pytest.raises(DesignError, match=rf"sigma of muscle '{muscle_names[3]}'.*1\.7.*\[0\.5, 1\.5\]"):
        clip_triads(t, muscle_names, strict=True)
    inside = clip_triads(np.ones((n, 3)), muscle_names, strict=True)
    assert inside.clip_l1 == 0
    t[0, 1] = np.nan
    with pytest.raises(DesignError, match="not finite: nu of muscle"):
        clip_triads(t, muscle_names)
    with pytest.raises(DesignError, match="shape"):
        clip_triads(np.ones((n, 2)), muscle_names)


@pytest.mark.parametrize("terrain", list(TERRAINS))
def test_every_terrain_model_takes_designs(model, terrain):
    apply_terrain(model, terrain, np.random.default_rng(0))
    base_rows = model.actuator_gainprm.copy()
    t = triad(model.nu, sigma=1.2)
    f, _ = forces(model, t, act=0.5, key=0)
    np.testing.assert_allclose(model.actuator_gainprm[:, 2], 1.2 * base_rows[:, 2])
    assert np.isfinite(f).all()
