"""The experiment config: one typed schema for every command, loaded from YAML and validated up front."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from coevo.config import ConfigError, load_config, option, section
from coevo.morphology.spaces import DesignConfig
from coevo.morphology.spectral import BasisConfig
from coevo.rl.config import TrainConfig
from coevo.sim.batch import SimConfig
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import TERRAINS

if TYPE_CHECKING:  # the VecEnv pulls in torch and rsl-rl: only make_env needs it
    from coevo.sim.vecenv import MyoLegVecEnv


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything a coevo run reads. Each section is documented where its dataclass is declared."""

    terrain: str = option("walk", "task terrain: walk | rough | hilly | stair", choices=tuple(TERRAINS))
    basis: BasisConfig = section(BasisConfig)
    design: DesignConfig = section(DesignConfig)
    sim: SimConfig = section(SimConfig)
    task: TaskConfig = section(TaskConfig)
    train: TrainConfig = section(TrainConfig)


def method_name(cfg: ExperimentConfig) -> str:
    """The method a config runs, named as the paper's baselines and ablations (``sde``, ``fixed``, ``sigma_only``…).

    Derived from the design section, so the name always says what ran: ``direct``, ``fixed``, ``sde``,
    ``no_symmetry``, ``sigma_only``/``nu_only``/``kappa_only`` (or ``sigma_nu``-style for other subsets), and a
    ``-k3`` suffix where k is not the default 5.
    """
    d = cfg.design
    if d.space == "fixed":
        return "fixed"
    if d.space == "direct":
        return "direct" if set(d.params) == {"sigma", "nu", "kappa"} else "direct_" + "_".join(d.params)
    if set(d.params) == {"sigma", "nu", "kappa"}:
        name = "sde" if cfg.basis.symmetric else "no_symmetry"
    else:
        name = "_".join(d.params) + ("_only" if len(d.params) == 1 else "")
        name += "" if cfg.basis.symmetric else "_asym"
    return name if d.k == 5 else f"{name}-k{d.k}"


def shipped_configs() -> dict[str, Path]:
    """Configs shipped in ``coevo/configs/``, by name (``default``, the baselines and the ablations)."""
    folder = Path(str(resources.files("coevo") / "configs"))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def default_config_path() -> Path:
    """The shipped default config (``coevo/configs/default.yaml``)."""
    return shipped_configs()["default"]


def resolve_config(name_or_path: str | Path | None) -> Path:
    """A config file path, or the name of a shipped config (``--config sigma_only``)."""
    if name_or_path is None:
        return default_config_path()
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_configs()
    name = "default" if str(name_or_path) == "sde" else str(name_or_path)  # the paper's name for the default
    if name in shipped:
        return shipped[name]
    raise ConfigError(f"config file not found: {name_or_path} (shipped configs: {', '.join(shipped)})")


def load(path: str | Path | None = None, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """Load a config file or shipped config name (default: ``default``) with ``key=value`` overrides, validated.

    Keys the file leaves out keep their defaults, so a config only needs what it changes.
    """
    return load_config(ExperimentConfig, resolve_config(path), overrides)


def make_env(cfg: ExperimentConfig, device: str = "cpu") -> MyoLegVecEnv:
    """The VecEnv a config describes: its terrain, ``sim`` and ``task`` sections."""
    from coevo.sim.vecenv import MyoLegVecEnv

    return MyoLegVecEnv(cfg.terrain, cfg.sim, cfg.task, device=device)
