"""Checkpoints: rsl-rl's dict plus coevo's state, written atomically, loaded safely, checked for compatibility.

A checkpoint holds the actor and critic (with their observation normalisers), the optimiser, the design policy
with its optimiser, baseline and episode buffer, the iteration, env steps, wall time, RNG states, the effective
config, and what it was made for: the observation layout, the design space and the basis file's SHA-256. Loading
uses ``torch.load(weights_only=True)``: no pickled code runs.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path
from typing import Any

from coevo.config import to_dict
from coevo.errors import InputError
from coevo.experiment import stored_config

FORMAT = 1
_NAME = re.compile(r"model_(\d+)\.pt$")


class CheckpointError(InputError):
    """A checkpoint is missing, corrupted, foreign, or made for another observation layout, space or basis."""


def stored_train(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``train`` section a checkpoint was made with, read through the schema.

    A key the checkpoint's coevo did not have yet reads as its default, so a new option does not make every older
    controller look different.
    """
    return to_dict(stored_config(meta["config"]))["train"]


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (the basis's identity)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def checkpoints(run_dir: str | Path) -> list[Path]:
    """The run's checkpoints (``model_<iteration>.pt``), oldest first."""
    found = [(int(m.group(1)), p) for p in Path(run_dir).glob("model_*.pt") if (m := _NAME.search(p.name))]
    return [p for _, p in sorted(found)]


def read(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint safely; a missing, truncated, corrupted or foreign file is a :class:`CheckpointError`."""
    path = Path(path)
    if path.is_dir():
        found = checkpoints(path)
        if not found:
            raise CheckpointError(f"{path}: no checkpoint (model_<iteration>.pt) in this folder")
        path = found[-1]
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    import torch  # here, not above: coevo basis lists the shipped controllers without torch's seconds of import

    try:
        data = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:  # torch raises several types for a damaged or unsafe file
        raise CheckpointError(f"{path}: truncated or corrupted checkpoint ({type(err).__name__}: {err})") from None
    if not isinstance(data, dict) or "coevo" not in data or "actor_state_dict" not in data:
        raise CheckpointError(f"{path}: not a coevo training checkpoint")
    meta = data["coevo"].get("meta", {})
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path}: checkpoint format {meta.get('format')}, this coevo reads format {FORMAT}")
    data["path"] = str(path)
    return data


def check_compatible(found: dict[str, Any], expected: dict[str, Any], path: str = "checkpoint") -> None:
    """Refuse a checkpoint whose observation layout, design space or basis differ from ``expected``'s."""
    for key, what in (
        ("obs_layout", "observation layout"),
        ("design_space", "design space"),
        ("basis_sha256", "basis"),
    ):
        if found.get(key) != expected.get(key):
            raise CheckpointError(
                f"{path} was made for another {what}: checkpoint {_short(found.get(key))}, "
                f"this run {_short(expected.get(key))}"
            )


def _short(value: Any) -> str:
    if isinstance(value, str) and len(value) == 64:
        return value[:12]
    if isinstance(value, dict):
        return ", ".join(f"{k}={v}" for k, v in value.items())
    return str(value)
