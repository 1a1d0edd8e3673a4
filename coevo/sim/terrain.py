"""The four MyoSuite walking terrains, drawn into the model's ``terrain`` height field.

Same generation as MyoSuite 3.0.0's ``LegWalkEnvV0`` / ``LegTerrainEnvV0.reset`` (flat ground hides the height
field; rough draws uniform noise each reset; hilly and stairs use the registered ``variant="fixed"`` scales),
so a coevo task and the matching MyoSuite env stand on the same ground. Each env draws from its own
generator, so terrains are seeded per env.
"""

from __future__ import annotations

import mujoco
import numpy as np

from coevo.errors import InputError

#: Task name → MyoSuite env id with the same terrain.
TERRAINS: dict[str, str] = {
    "walk": "myoLegWalk-v0",
    "rough": "myoLegRoughTerrainWalk-v0",
    "hilly": "myoLegHillyTerrainWalk-v0",
    "stair": "myoLegStairTerrainWalk-v0",
}


def check_terrain(name: str) -> str:
    """Return ``name`` if it is a known terrain, else raise naming the choices."""
    if name not in TERRAINS:
        raise InputError(f"unknown terrain {name!r}; choose from {', '.join(TERRAINS)}")
    return name


def heights(
    name: str, rng: np.random.Generator | None, nrow: int = 100, ncol: int = 100, fixed: bool = True
) -> np.ndarray:
    """Height-field data (nrow*ncol,) for a terrain; ``fixed=False`` draws the hilly/stair scale too.

    ``rng`` is only drawn from where the terrain varies (:func:`varies_per_reset`); otherwise it may be None.
    """
    check_terrain(name)
    n = nrow * ncol
    if name == "walk":
        return np.zeros(n)
    if name == "rough":
        rough = rng.uniform(low=-0.5, high=0.5, size=(n,))
        normalized = (rough - rough.min()) / (rough.max() - rough.min())
        return normalized * 0.08 - 0.02
    if name == "hilly":
        flat_length, frequency = 3000, 3
        scalar = 0.63 if fixed else float(rng.uniform(low=0.53, high=0.73))
        wave = np.sin(np.linspace(0, frequency * np.pi, n - flat_length) + np.pi / 2) - 1
        combined = np.concatenate((-2 * np.ones(flat_length), -2 + 0.5 * wave))
        normalized = (combined - combined.min()) / (combined.max() - combined.min())
        return np.flip(normalized.reshape(nrow, ncol) * scalar, [0, 1]).reshape(n)
    # stairs
    num_stairs, stair_height = 12, 0.1
    flat = 5200 - (n - 5200) % num_stairs
    stairs_width = (n - flat) // num_stairs
    scalar = 2.5 if fixed else float(rng.uniform(low=1.5, high=3.5))
    parts = [np.full((int(stairs_width // ncol), ncol), -2 + stair_height * j) for j in range(num_stairs)]
    data = np.concatenate([np.full((int(flat // ncol), ncol), -2)] + parts, axis=0)
    normalized = (data + 2) / (2 + stair_height * num_stairs)
    return np.flip(normalized.reshape(nrow, ncol) * scalar, [0, 1]).reshape(n)


def varies_per_reset(name: str, fixed: bool = True) -> bool:
    """Whether a terrain is drawn anew at every reset (rough always; hilly and stair when not ``fixed``)."""
    return name == "rough" or (not fixed and name in ("hilly", "stair"))


def place_terrain_geom(model: mujoco.MjModel, name: str) -> None:
    """Show and enable the height-field geom for terrains; hide it below the floor for flat walking, as MyoSuite."""
    geom = model.geom("terrain").id
    if name == "walk":
        model.geom_rgba[geom, 3] = 0.0
        model.geom_pos[geom] = (0.0, 0.0, -10.0)
    else:
        model.geom_rgba[geom, 3] = 1.0
        model.geom_pos[geom] = (0.0, 0.0, 0.0)
        model.geom_contype[geom] = 1
        model.geom_conaffinity[geom] = 1


def hfield_slice(model: mujoco.MjModel) -> tuple[slice, int, int]:
    """Where the ``terrain`` height field lives in ``model.hfield_data``, and its rows and columns."""
    hf = model.hfield("terrain").id
    nrow, ncol = int(model.hfield_nrow[hf]), int(model.hfield_ncol[hf])
    adr = int(model.hfield_adr[hf])
    return slice(adr, adr + nrow * ncol), nrow, ncol


def apply_terrain(model: mujoco.MjModel, name: str, rng: np.random.Generator, fixed: bool = True) -> None:
    """Draw terrain ``name`` into ``model`` (height field and the terrain geom's placement)."""
    where, nrow, ncol = hfield_slice(model)
    model.hfield_data[where] = heights(name, rng, nrow, ncol, fixed)
    place_terrain_geom(model, name)
