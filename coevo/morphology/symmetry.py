"""Symmetry groups: which muscles share one triad.

Groups are derived from actuator names: ``<stem>_r`` and ``<stem>_l`` form one group (tied by name, never by
index or by equal parameter values). A name without a side suffix is a midline muscle and forms a group of
its own. A side-suffixed muscle without its partner is an error. In the asymmetric mode every muscle is its
own group.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from coevo.errors import InputError

SIDES = ("_r", "_l")


class SymmetryError(InputError):
    """The model's muscles cannot be paired left/right."""


@dataclass(frozen=True)
class SymmetryGroups:
    """A partition of a model's muscles into groups that share parameters."""

    muscle_names: tuple[str, ...]
    group_names: tuple[str, ...]
    members: tuple[tuple[int, ...], ...]
    symmetric: bool

    @classmethod
    def from_names(cls, muscle_names: Sequence[str], symmetric: bool = True) -> SymmetryGroups:
        """Group muscles by name; ``symmetric=False`` gives one group per muscle."""
        names = tuple(muscle_names)
        if len(set(names)) != len(names):
            raise SymmetryError("muscle names are not unique")
        if not symmetric:
            return cls(names, names, tuple((i,) for i in range(len(names))), False)
        index = {n: i for i, n in enumerate(names)}
        group_names: list[str] = []
        members: list[tuple[int, ...]] = []
        unpaired: list[str] = []
        for i, name in enumerate(names):
            side = next((s for s in SIDES if name.endswith(s)), None)
            if side is None:
                group_names.append(name)
                members.append((i,))
                continue
            stem = name[: -len(side)]
            partner = stem + (SIDES[1] if side == SIDES[0] else SIDES[0])
            if partner not in index:
                unpaired.append(name)
            elif side == SIDES[0]:  # the left partner joins its right muscle's group
                group_names.append(stem)
                members.append((i, index[partner]))
        if unpaired:
            raise SymmetryError(
                f"{len(unpaired)} muscle(s) have no left/right partner: {', '.join(unpaired)}; "
                "use the asymmetric mode (symmetric: false) for such a model"
            )
        return cls(names, tuple(group_names), tuple(members), True)

    @property
    def n_groups(self) -> int:
        """Number of groups (40 for MyoLeg when symmetric, 80 when not)."""
        return len(self.group_names)

    @property
    def n_muscles(self) -> int:
        """Number of muscles."""
        return len(self.muscle_names)

    @cached_property
    def group_of(self) -> np.ndarray:
        """(n_muscles,) index of each muscle's group."""
        out = np.empty(self.n_muscles, dtype=int)
        for g, idx in enumerate(self.members):
            out[list(idx)] = g
        return out

    @cached_property
    def representatives(self) -> list[int]:
        """One muscle index per group (its first member): per-muscle values of tied muscles are equal there."""
        return [idx[0] for idx in self.members]

    def expand(self, group_values: np.ndarray) -> np.ndarray:
        """Per-group values (..., n_groups, P) → per-muscle values (..., n_muscles, P)."""
        group_values = np.asarray(group_values)
        return group_values[..., self.group_of, :]

    def average(self, muscle_values: np.ndarray) -> np.ndarray:
        """Per-muscle values (..., n_muscles) → group means (..., n_groups)."""
        muscle_values = np.asarray(muscle_values, dtype=float)
        return np.stack([muscle_values[..., list(idx)].mean(axis=-1) for idx in self.members], axis=-1)
