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

import json
from pathlib import Path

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
#: The groupings of MyoLeg's muscles for every group count, made once (:func:`write_shipped_synergies`).
SHIPPED = Path(__file__).with_name("myoleg_synergies.json")


def muscle_synergies(model: mujoco.MjModel, n_groups: int, seed: int = 0, samples: int = SAMPLES) -> list[int]:
    """The synergy group (0 … ``n_groups`` − 1) of each of the model's muscles, in actuator order.

    Average-linkage clustering of the right leg's muscles by ``1 − corr`` of their lengths under random
    excitation, cut into ``n_groups / 2`` groups; each left muscle joins its right partner's mirror group (group
    ``g + n_groups / 2``). Groups are numbered by their first muscle, so the result does not depend on the
    clustering's labels.
    """
    _check_count(model, n_groups)
    return _cut(model, _linkage(model, seed, samples), n_groups)


def synergy_table(model: mujoco.MjModel, seed: int = 0, samples: int = SAMPLES) -> dict[int, list[int]]:
    """:func:`muscle_synergies` for every even group count the lengths give distinct groups for, from one sampling."""
    tree = _linkage(model, seed, samples)
    table = {}
    for n in range(2, 2 * _right_leg(model)[1].n_groups + 1, 2):
        try:
            table[n] = _cut(model, tree, n)
        except InputError:  # tied distances merged clusters below this cut: computed (and refused) when asked
            continue
    return table


def shipped_synergies(model: mujoco.MjModel, n_groups: int, seed: int = 0, samples: int = SAMPLES) -> list[int] | None:
    """:func:`muscle_synergies` as shipped (``myoleg_synergies.json``), or None where it was made otherwise.

    The table holds the muscles, timestep and sampling settings it was made with; any difference means None. Shipped
    because the sampling costs a few seconds in every process that builds a synergy actor (each sweep
    worker, each run), and so that every machine groups alike, as the shipped controllers' basis is shipped.
    """
    table = json.loads(SHIPPED.read_text())
    made = (table["muscles"], table["timestep"], table["seed"], table["samples"])
    if made != (list(muscle_names(model)), float(model.opt.timestep), seed, samples):
        return None
    groups = table["groups"].get(str(n_groups))
    return None if groups is None else [int(g) for g in groups]


def write_shipped_synergies(model: mujoco.MjModel, path: Path = SHIPPED) -> Path:
    """Write the table :func:`shipped_synergies` reads (to remake it after the model changes)."""
    table = {"muscles": list(muscle_names(model)), "timestep": float(model.opt.timestep), "seed": 0,
             "samples": SAMPLES, "groups": {str(n): g for n, g in synergy_table(model).items()}}  # fmt: skip
    path.write_text(json.dumps(table, indent=None, separators=(",", ":")) + "\n")
    return path


def _check_count(model: mujoco.MjModel, n_groups: int) -> None:
    per_side = _right_leg(model)[1].n_groups
    if n_groups % 2 or not 2 <= n_groups <= 2 * per_side:
        raise InputError(f"muscle groups must be an even number in [2, {2 * per_side}] (half per leg), got {n_groups}")


def _right_leg(model: mujoco.MjModel) -> tuple[list[str], SymmetryGroups, list[int]]:
    names = list(muscle_names(model))
    pairs = SymmetryGroups.from_names(names, symmetric=True)
    return names, pairs, [next(i for i in idx if names[i].endswith(SIDES[0])) for idx in pairs.members]


def _linkage(model: mujoco.MjModel, seed: int, samples: int) -> np.ndarray:
    """The average-linkage tree of the right leg's muscles by ``1 − corr`` of their lengths."""
    _, _, right = _right_leg(model)
    lengths, _ = sample_lengths(model, BasisConfig(samples=samples, seed=seed), progress=False)
    corr = np.corrcoef(lengths[:, right].T)
    distance = np.clip(1.0 - corr, 0.0, 2.0)
    np.fill_diagonal(distance, 0.0)
    return linkage(squareform(distance, checks=False), "average")


def _cut(model: mujoco.MjModel, tree: np.ndarray, n_groups: int) -> list[int]:
    """The tree cut into ``n_groups / 2`` groups per leg, mirrored onto the left."""
    names, pairs, right = _right_leg(model)
    labels = fcluster(tree, n_groups // 2, "maxclust")
    order = {label: g for g, label in enumerate(dict.fromkeys(labels[np.argsort(right, kind="stable")]))}
    if len(order) != n_groups // 2:  # tied distances can merge clusters below the cut
        raise InputError(f"the muscle lengths give {2 * len(order)} distinct groups, not {n_groups}")
    group_of = np.empty(model.nu, dtype=int)
    for pair, label in zip(pairs.members, labels, strict=True):
        for i in pair:
            group_of[i] = order[label] + (0 if names[i].endswith(SIDES[0]) else n_groups // 2)
    return [int(g) for g in group_of]
