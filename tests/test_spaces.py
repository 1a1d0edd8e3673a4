import numpy as np
import pytest

from coevo.config import ConfigError
from coevo.morphology.spaces import DesignConfig, direct_space, fixed_space, make_space, spectral_space
from coevo.morphology.spectral import BasisConfig, compute_basis
from coevo.morphology.triad import BOUNDS, LOWER, UPPER, DesignError, MuscleParams


def spaces(basis, names):
    return {
        "fixed": fixed_space(names),
        "direct": direct_space(names),
        "spectral": spectral_space(basis, 5),
        "sigma-only": spectral_space(basis, 5, ["sigma"]),
        "kappa-only": spectral_space(basis, 3, ["kappa"]),
    }


def test_dimensions(small_basis, muscle_names):
    dims = {k: s.dim for k, s in spaces(small_basis, muscle_names).items()}
    assert dims == {"fixed": 0, "direct": 240, "spectral": 15, "sigma-only": 5, "kappa-only": 3}


def test_zero_decodes_to_the_unmodified_model(small_basis, muscle_names, model):
    params = MuscleParams(model)
    for space in spaces(small_basis, muscle_names).values():
        d = space.decode(np.zeros(space.dim))
        np.testing.assert_array_equal(d.triads, np.ones((80, 3)))
        assert d.clip_l1 == 0
        gain, bias = params.rows(d.triads)
        np.testing.assert_allclose(gain, params.base_gain, rtol=1e-15)
        np.testing.assert_allclose(bias, params.base_bias, rtol=1e-15)


def test_decoded_designs_always_lie_in_the_box(small_basis, muscle_names):
    rng = np.random.default_rng(1)
    for space in spaces(small_basis, muscle_names).values():
        if not space.dim:
            continue
        z = rng.uniform(3 * space.lower, 3 * space.upper, size=(200, space.dim))
        d = space.decode(z)
        assert d.triads.shape == (200, 80, 3)
        assert (d.triads >= LOWER - 1e-12).all() and (d.triads <= UPPER + 1e-12).all()
        assert (d.clip_l1 > 0).any()


def test_every_in_box_design_of_the_subspace_is_reachable(small_basis, muscle_names):
    rng = np.random.default_rng(2)
    for space in spaces(small_basis, muscle_names).values():
        if not space.dim:
            continue
        # Box corners are the hardest case: their projections must lie inside the latent bounds.
        corners = np.where(rng.random((500, 80, 3)) < 0.5, LOWER, UPPER)
        corners = space.groups.expand(corners[:, space.groups.representatives, :])  # tied muscles share values
        z = space.encode(corners)
        assert (z >= space.lower - 1e-9).all() and (z <= space.upper + 1e-9).all()
        # Designs of the subspace inside the box decode back to themselves from within the bounds.
        z = rng.uniform(space.lower, space.upper, size=(500, space.dim)) * rng.random((500, 1)) ** 3
        d = space.decode(z)
        inside = d.clip_l1 == 0
        assert inside.sum() > 10
        np.testing.assert_allclose(space.encode(d.triads[inside]), z[inside], atol=1e-9)


def test_direct_bounds_are_the_parameter_box(muscle_names):
    s = direct_space(muscle_names)
    np.testing.assert_allclose(s.lower, np.repeat(LOWER - 1, 80))
    np.testing.assert_allclose(s.upper, np.repeat(UPPER - 1, 80))


def test_single_parameter_spaces_leave_the_others_at_one(small_basis):
    rng = np.random.default_rng(3)
    s = spectral_space(small_basis, 5, ["nu"])
    d = s.decode(rng.uniform(s.lower, s.upper, size=(20, 5)))
    assert (d.triads[..., 0] == 1).all() and (d.triads[..., 2] == 1).all()
    assert (d.triads[..., 1] != 1).any()
    # symmetric: left and right of a pair are equal
    names = s.muscle_names
    np.testing.assert_array_equal(d.triads[:, names.index("soleus_r")], d.triads[:, names.index("soleus_l")])


def test_asymmetric_spectral_space(muscle_names, model):
    basis = compute_basis(model, BasisConfig(samples=500, symmetric=False), "m", progress=False)
    s = spectral_space(basis, 5)
    assert s.groups.n_groups == 80 and s.dim == 15
    z = np.zeros(15)
    z[0] = s.upper[0] * 0.5
    d = s.decode(z)
    names = s.muscle_names
    assert not np.allclose(d.triads[names.index("soleus_r")], d.triads[names.index("soleus_l")])


def test_strict_mode_and_bad_vectors(small_basis):
    s = spectral_space(small_basis, 5, strict=True)
    z = np.zeros(15)
    z[0] = 10 * s.upper[0]
    with pytest.raises(DesignError, match=r"sigma of muscle '.*' is .*allowed \[0\.5, 1\.5\]"):
        s.decode(z)
    with pytest.raises(DesignError, match="length 15"):
        s.decode(np.zeros(14))
    z[0] = np.nan
    with pytest.raises(DesignError, match="NaN"):
        s.decode(z)
    clipping = spectral_space(small_basis, 5)
    z[0] = 10 * s.upper[0]
    d = clipping.decode(z)
    assert d.clip_l1 > 0 and d.clip_max > 0
    assert d.triads[:, 0].max() <= BOUNDS["sigma"][1]


def test_make_space_from_config(small_basis_file, muscle_names):
    s = make_space(DesignConfig(basis=str(small_basis_file), k=3, params=("sigma", "kappa")), muscle_names)
    assert s.name == "spectral" and s.dim == 6
    assert make_space(DesignConfig(space="direct", params=("nu",)), muscle_names).dim == 80
    with pytest.raises(ConfigError, match="design.k"):
        make_space(DesignConfig(basis=str(small_basis_file), k=41), muscle_names)


def test_the_default_first_step_of_the_sweep_and_the_design_policy_moves_every_space_s_body_by_the_same_rms(
    small_basis, muscle_names
):
    import torch

    from coevo.experiment import DesignPolicyConfig
    from coevo.morphology.spaces import BODY_STEP
    from coevo.rl.design import DesignPolicy

    found = {k: s for k, s in spaces(small_basis, muscle_names).items() if s.dim}
    assert found["direct"].step_rms == 1.0 and found["spectral"].step_rms == pytest.approx(np.sqrt(1 / 8))
    # The spectral default keeps the 0.3 latent units the sweep and the design policy always had; 240-D steps 0.106.
    assert found["spectral"].latent_step() == pytest.approx(0.3)
    assert found["direct"].latent_step() == pytest.approx(0.3 * np.sqrt(1 / 8))
    assert found["direct"].latent_step(0.3) == 0.3  # a sigma0 or init_std given is latent units, as before
    assert spaces(small_basis, muscle_names)["fixed"].latent_step() == 0.0
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    for name, space in found.items():
        # Drawn as CMA-ES's first generation draws (z ~ N(0, σ0² I)), each evolved multiplier moves BODY_STEP RMS.
        z = rng.normal(0.0, space.latent_step(), size=(4000, space.dim))
        moved = space.groups.expand(space.group_values(z))[..., space.columns] - 1.0
        assert np.sqrt(np.mean(moved**2)) == pytest.approx(BODY_STEP, rel=0.03), name
        # The design policy's first draws (tanh onto the box; init_std null) move the body by the same RMS.
        for distribution in ("tanh", "clipped"):
            policy = DesignPolicy(3, space, DesignPolicyConfig(distribution=distribution))
            _, z, _ = policy.sample(torch.zeros(4000, 3))
            moved = space.groups.expand(space.group_values(z.double().numpy()))[..., space.columns] - 1.0
            assert np.sqrt(np.mean(moved**2)) == pytest.approx(BODY_STEP, rel=0.05), (name, distribution)
