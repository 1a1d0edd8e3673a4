"""Where an env's next bodies come from: the protocol the batch is handed, so the simulation stays ignorant of learning.

The SDE design policy (``coevo.rl.design``) implements it; a sweep worker or a user fixes bodies with
:meth:`coevo.sim.vecenv.MyoLegVecEnv.set_designs` instead and needs no source.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class DesignSource(Protocol):
    """Gives envs that start an episode their bodies, and hears how their previous episodes ended."""

    def episodes_ended(
        self, env_ids: np.ndarray, returns: np.ndarray, lengths: np.ndarray, diverged: np.ndarray
    ) -> None:
        """Episodes of ``env_ids`` finished with these undiscounted returns, lengths (steps) and divergence flags.

        Called just before those envs reset; never for episodes cut short by a forced reset (``set_designs(now=True)``
        or :meth:`~coevo.sim.vecenv.MyoLegVecEnv.set_design_source`).
        """
        ...

    def next_designs(self, env_ids: np.ndarray, s0: np.ndarray) -> np.ndarray:
        """Bodies (len(env_ids), n_muscles, 3), inside the box, for episodes starting in ``env_ids``.

        ``s0`` (len(env_ids), obs_dim) is each env's ``policy`` observation at its reset state (its new terrain and
        keyframe pose) taken with the unmodified body, so it says where the episode starts, not which body ran before.
        """
        ...
