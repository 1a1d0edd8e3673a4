import numpy as np
import pytest

from coevo.morphology.spectral import BasisConfig, BasisError, SpectralBasis, compute_basis


def test_basis_is_orthonormal_and_sorted(small_basis):
    v = small_basis.vectors
    assert v.shape == (40, 40)
    np.testing.assert_allclose(v.T @ v, np.eye(40), atol=1e-10)
    assert (np.diff(small_basis.variances) <= 1e-12).all()
    cum = small_basis.explained()
    assert cum[-1] == pytest.approx(1.0) and (np.diff(cum) >= -1e-12).all()
    assert cum[4] > 0.9  # random excitation is low-dimensional in length space
    s = small_basis.settings
    assert s["samples"] == 2000 and s["seed"] == 3 and s["hold_time"] == 0.2 and s["resets"] >= 0


def test_reproducible_for_a_seed(model):
    cfg = BasisConfig(samples=600, seed=11)
    a = compute_basis(model, cfg, "m", progress=False)
    b = compute_basis(model, cfg, "m", progress=False)
    np.testing.assert_array_equal(a.vectors, b.vectors)
    c = compute_basis(model, BasisConfig(samples=600, seed=12), "m", progress=False)
    assert not np.allclose(a.mean, c.mean)


def test_save_load_roundtrip_and_model_check(small_basis, tmp_path, muscle_names):
    path = small_basis.save(tmp_path / "b.npz")
    loaded = SpectralBasis.load(path)
    np.testing.assert_array_equal(loaded.vectors, small_basis.vectors)
    np.testing.assert_array_equal(loaded.scale, small_basis.scale)
    assert loaded.muscle_names == tuple(muscle_names) and loaded.settings == small_basis.settings
    loaded.check_model(muscle_names)
    with pytest.raises(BasisError, match="missing from the model: soleus_l"):
        loaded.check_model([n for n in muscle_names if n != "soleus_l"])
    with pytest.raises(BasisError, match="another order"):
        loaded.check_model(list(reversed(muscle_names)))


def test_corrupted_or_missing_basis_files(tmp_path, small_basis):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a basis at all")
    with pytest.raises(BasisError, match="corrupted"):
        SpectralBasis.load(bad)
    with pytest.raises(BasisError, match="not found"):
        SpectralBasis.load(tmp_path / "nope.npz")
    good = small_basis.save(tmp_path / "good.npz")
    data = dict(np.load(good))
    data["vectors"] = data["vectors"] * 2
    np.savez(tmp_path / "scaled.npz", **data)
    with pytest.raises(BasisError, match="orthonormal"):
        SpectralBasis.load(tmp_path / "scaled.npz")
    data = dict(np.load(good))
    data["meta"] = np.array(str(data["meta"]).replace('"format_version": 1', '"format_version": 99'))
    np.savez(tmp_path / "future.npz", **data)
    with pytest.raises(BasisError, match="format version 99"):
        SpectralBasis.load(tmp_path / "future.npz")


def test_missing_keyframe_is_an_error(model):
    with pytest.raises(BasisError, match="keyframe 9"):
        compute_basis(model, BasisConfig(samples=100, keyframe=9), "m", progress=False)
