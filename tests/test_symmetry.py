import mujoco
import numpy as np
import pytest

from coevo.morphology.symmetry import SymmetryError, SymmetryGroups
from coevo.sim.myoleg import model_path


def test_myoleg_has_40_left_right_groups(muscle_names):
    g = SymmetryGroups.from_names(muscle_names)
    assert g.n_groups == 40 and g.n_muscles == 80
    for name, members in zip(g.group_names, g.members, strict=True):
        assert sorted(muscle_names[i] for i in members) == sorted([name + "_l", name + "_r"])
    values = np.arange(40 * 3, dtype=float).reshape(40, 3)
    per_muscle = g.expand(values)
    i_r, i_l = muscle_names.index("soleus_r"), muscle_names.index("soleus_l")
    np.testing.assert_array_equal(per_muscle[i_r], per_muscle[i_l])
    np.testing.assert_allclose(g.average(per_muscle[:, 0]), values[:, 0])


def test_asymmetric_mode_is_one_group_per_muscle(muscle_names):
    g = SymmetryGroups.from_names(muscle_names, symmetric=False)
    assert g.n_groups == 80 and g.group_names == tuple(muscle_names)


def test_unpaired_muscle_in_a_real_model_is_an_error():
    spec = mujoco.MjSpec.from_file(str(model_path()))
    spec.delete(spec.actuator("soleus_l"))
    m = spec.compile()
    names = [m.actuator(i).name for i in range(m.nu)]
    assert len(names) == 79
    with pytest.raises(SymmetryError, match="soleus_r"):
        SymmetryGroups.from_names(names)
    assert SymmetryGroups.from_names(names, symmetric=False).n_groups == 79


def test_midline_muscle_is_its_own_group():
    g = SymmetryGroups.from_names(["a_r", "a_l", "mid"])
    assert g.group_names == ("a", "mid") and g.members == ((0, 1), (2,))
