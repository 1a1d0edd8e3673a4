"""Muscle synergies from the body's own dynamics: muscles whose lengths move together, tied into one excitation.

After DynSyn (He et al. 2024): under random excitation, muscles that span the same joints the same way (the three
vasti, the two gastrocnemii, the hamstrings) change length together. Grouping them by the correlation of their
lengths gives an action representation with fewer, anatomically sensible degrees of freedom, which the
``synergy`` action distribution (:mod:`coevo.rl.exploration`) samples in. Antagonists' lengths are anti-correlated,
so the distance ``1 − corr`` keeps them apart.

The lengths are recorded as the spectral basis records them (:func:`coevo.morphology.spectral.sample_lengths`).
With left/right symmetry (the default) the right leg's muscles are clustered and the grouping is mirrored onto the
left, so a mirrored excitation stays in the representation (rsl-rl's symmetry extension needs that).
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.spatial.distance import squareform

from coevo.errors import InputError
from coevo.morphology.spectral import BasisConfig, sample_lengths
from coevo.morphology.symmetry import SIDES, SymmetryGroups
from coevo.morphology.triad import muscle_names

#: Muscle-length samples the grouping is computed from (it is the same from 2,000 on, for two seeds; ~4 s).
SAMPLES = 4000


def muscle_synergies(model: mujoco.MjModel, n_groups: int, seed: int = 0, samples: int = SAMPLES) -> list[int]:
    """The synergy group (0 … ``n_groups`` − 1) of each of the model's muscles, in actuator order.

    Average-linkage clustering of the right leg's muscles by ``1 − corr`` of their lengths under random
    excitation, cut into ``n_groups / 2`` groups; each left muscle joins its right partner's mirror group (group
    ``g + n_groups / 2``). Groups are numbered by their first muscle, so the result does not depend on the
    clustering's labels.
    """
    names = list(muscle_names(model))
    pairs = SymmetryGroups.from_names(names, symmetric=True)
    per_side = pairs.n_groups
    if n_groups % 2 or not 2 <= n_groups <= 2 * per_side:
        raise InputError(f"muscle groups must be an even number in [2, {2 * per_side}] (half per leg), got {n_groups}")
    right = [next(i for i in idx if names[i].endswith(SIDES[0])) for idx in pairs.members]
    lengths, _ = sample_lengths(model, BasisConfig(samples=samples, seed=seed), progress=False)
    corr = np.corrcoef(lengths[:, right].T)
    distance = np.clip(1.0 - corr, 0.0, 2.0)
    np.fill_diagonal(distance, 0.0)
    labels = fcluster(linkage(squareform(distance, checks=False), "average"), n_groups // 2, "maxclust")
    order = {label: g for g, label in enumerate(dict.fromkeys(labels[np.argsort(right, kind="stable")]))}
    if len(order) != n_groups // 2:  # tied distances can merge clusters below the cut
        raise InputError(f"the muscle lengths give {2 * len(order)} distinct groups, not {n_groups}")
    group_of = np.empty(model.nu, dtype=int)
    for pair, label in zip(pairs.members, labels, strict=True):
        for i in pair:
            group_of[i] = order[label] + (0 if names[i].endswith(SIDES[0]) else n_groups // 2)
    return [int(g) for g in group_of]
