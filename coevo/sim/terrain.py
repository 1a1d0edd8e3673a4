"""The four MyoSuite walking terrains, drawn into the model's ``terrain`` height field.

Same generation as MyoSuite 3.0.0's ``LegWalkEnvV0`` / ``LegTerrainEnvV0.reset`` (flat ground hides the height
field; rough draws uniform noise each reset; hilly and stairs use the registered ``variant="fixed"`` scales),
so a coevo task and the matching MyoSuite env stand on the same ground. Each env draws from its own
generator, so terrains are seeded per env.
"""

from __future__ import annotations

from collections.abc import Mapping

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


#: The terrain kinds in their fixed order (the one-hot of the ``terrain`` observation group, per-terrain columns).
KINDS: tuple[str, ...] = tuple(TERRAINS)


def check_terrain(name: str) -> str:
    """Return ``name`` if it is a known terrain, else raise naming the choices."""
    if name not in TERRAINS:
        raise InputError(f"unknown terrain {name!r}; choose from {', '.join(TERRAINS)}")
    return name


def parse_terrain(spec: str | Mapping[str, float]) -> dict[str, float]:
    """A terrain or a mix of terrains as weights summing to 1, in :data:`KINDS` order.

    ``spec`` is a terrain's name (``stair``), a mapping of names to weights (``{walk: 0.5, stair: 0.5}``) or the
    same as a string (``walk:0.5+stair:0.5``, :func:`terrain_spec`'s form). Weights need not sum to 1; a zero
    weight leaves its terrain out. An unknown terrain, a negative, non-finite or non-numeric weight, or weights
    summing to 0 raise one line naming the problem.
    """
    if isinstance(spec, str) and ":" not in spec and "+" not in spec:
        return {check_terrain(spec): 1.0}
    if isinstance(spec, str):
        parts = {}
        for part in spec.split("+"):
            name, _, weight = part.partition(":")
            try:
                parts[name.strip()] = float(weight) if weight.strip() else 1.0
            except ValueError:
                what = f"terrain mix {spec!r}: weight {weight!r} of {name.strip()!r}"
                raise InputError(f"{what} is not a number") from None
        spec = parts
    if not isinstance(spec, Mapping) or not spec:
        raise InputError(f"terrain must be a name or a mix of names to weights, got {spec!r}")
    weights = {}
    for name, weight in spec.items():
        if name not in TERRAINS:
            raise InputError(f"terrain mix: unknown terrain {name!r}; choose from {', '.join(TERRAINS)}")
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not np.isfinite(weight):
            raise InputError(f"terrain mix: the weight of {name!r} must be a number, got {weight!r}")
        if weight < 0:
            raise InputError(f"terrain mix: the weight of {name!r} is negative ({weight})")
        weights[name] = float(weight)
    total = sum(weights.values())
    if total <= 0:
        raise InputError(f"terrain mix: the weights sum to {total:g}; give at least one terrain a weight > 0")
    return {k: weights[k] / total for k in KINDS if weights.get(k, 0.0) > 0}


def terrain_spec(spec: str | Mapping[str, float]) -> str:
    """The canonical text of a terrain or mix: ``stair``, or ``walk:0.5+stair:0.5`` (weights normalised)."""
    mix = parse_terrain(spec)
    if len(mix) == 1:
        return next(iter(mix))
    return "+".join(f"{k}:{w:.4g}" for k, w in mix.items())


def is_mix(spec: str) -> bool:
    """Whether a terrain spec mixes several terrains."""
    return len(parse_terrain(spec)) > 1


def terrain_group(setting: bool | None, spec: str, scan_points: int) -> int:
    """Values of the ``terrain`` observation group (0: off): ``task.terrain_obs``, else on for a mix of terrains.

    The kind's one-hot over :data:`KINDS`, then ``scan_points`` heights (:class:`coevo.sim.vecenv.MyoLegVecEnv`).
    """
    on = is_mix(spec) if setting is None else setting
    return len(KINDS) + scan_points if on else 0


def even_split(mix: Mapping[str, float], n: int) -> list[str]:
    """``n`` episodes' terrains in proportion to the mix's weights (largest remainders), in :data:`KINDS` order.

    Evaluation splits its episodes this way instead of drawing them, so every candidate meets the same grounds.
    """
    quotas = {k: w * n for k, w in mix.items()}
    counts = {k: int(q) for k, q in quotas.items()}
    for k in sorted(quotas, key=lambda k: counts[k] - quotas[k])[: n - sum(counts.values())]:
        counts[k] += 1
    return [k for k in mix for _ in range(counts[k])]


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


def ground_height(
    data: np.ndarray, ground: np.ndarray, xy: np.ndarray, size: np.ndarray, base_z: float, shape: tuple[int, int]
) -> np.ndarray:
    """Height of the ground under points ``xy`` (N, P, 2): each env's height field ``data`` (N, nrow*ncol).

    ``ground`` (N,) bool says which envs stand on the height field (the others, flat walking, on the floor at
    z = 0). The field spans ±size[0] in x (columns) and ±size[1] in y (rows) around the origin, its heights
    ``base_z + size[2] * data``; between grid points it is interpolated bilinearly (MuJoCo's collision surface
    is triangulated: at grid points the two agree, tested against ``mj_rayHfield``). Points beyond it clamp to
    its edge.
    """
    nrow, ncol = shape
    c = np.clip((xy[..., 0] / size[0] + 1) * 0.5 * (ncol - 1), 0, ncol - 1)
    r = np.clip((xy[..., 1] / size[1] + 1) * 0.5 * (nrow - 1), 0, nrow - 1)
    c0, r0 = np.minimum(c.astype(int), ncol - 2), np.minimum(r.astype(int), nrow - 2)
    fc, fr = c - c0, r - r0
    grid = data.reshape(len(data), nrow, ncol)
    env = np.arange(len(data))[:, None]
    h = (grid[env, r0, c0] * (1 - fc) * (1 - fr) + grid[env, r0, c0 + 1] * fc * (1 - fr)
         + grid[env, r0 + 1, c0] * (1 - fc) * fr + grid[env, r0 + 1, c0 + 1] * fc * fr)  # fmt: skip
    return np.where(ground[:, None], base_z + size[2] * h, 0.0)
