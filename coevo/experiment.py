"""The experiment config: one typed schema for every command, loaded from YAML and validated up front."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from coevo.config import load_config, option, section
from coevo.morphology.spaces import DesignConfig
from coevo.morphology.spectral import BasisConfig
from coevo.sim.task import TaskConfig
from coevo.sim.terrain import TERRAINS
from coevo.sim.vecenv import MyoLegVecEnv, SimConfig


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything a coevo run reads. Each section is documented where its dataclass is declared."""

    terrain: str = option("walk", "task terrain: walk | rough | hilly | stair", choices=tuple(TERRAINS))
    out: str = option("results", "output root; each command writes into a folder below it")
    basis: BasisConfig = section(BasisConfig)
    design: DesignConfig = section(DesignConfig)
    sim: SimConfig = section(SimConfig)
    task: TaskConfig = section(TaskConfig)


def default_config_path() -> Path:
    """The shipped default config (``coevo/configs/default.yaml``)."""
    return Path(str(resources.files("coevo") / "configs" / "default.yaml"))


def load(path: str | Path | None = None, overrides: Iterable[str] = ()) -> ExperimentConfig:
    """Load a config (default: the shipped one) with ``key=value`` overrides, validated."""
    return load_config(ExperimentConfig, path or default_config_path(), overrides)


def make_env(cfg: ExperimentConfig, device: str = "cpu") -> MyoLegVecEnv:
    """The VecEnv a config describes: its terrain, ``sim`` and ``task`` sections."""
    return MyoLegVecEnv(cfg.terrain, cfg.sim, cfg.task, device=device)
