"""Controllers shipped inside the package (``coevo/models/<name>/``), so an installed coevo can eval, render and sweep.

A shipped controller is a folder holding one coevo checkpoint (``model_<iteration>.pt``), the basis it was trained
with when its space is spectral (``basis.npz``: a basis rebuilt elsewhere need not be bit-identical, and the
checkpoint names its basis by SHA-256), and ``manifest.json`` (how it was made and what it measured). ``coevo eval
sde`` and ``coevo render sde`` take it by name; :func:`ship` writes one from a training run.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict
from importlib import resources
from pathlib import Path
from typing import Any

from coevo.config import ConfigError
from coevo.morphology.spectral import BasisConfig, SpectralBasis
from coevo.rl import checkpoint
from coevo.sim.myoleg import MODEL_FILE


def models_dir() -> Path:
    """The package's ``coevo/models/`` folder."""
    return Path(str(resources.files("coevo") / "models"))


def shipped_controllers() -> dict[str, Path]:
    """Shipped controllers by name (``sde``, ``fixed``…): folders of ``coevo/models/`` holding a checkpoint."""
    folder = models_dir()
    if not folder.is_dir():
        return {}
    return {p.name: p for p in sorted(folder.iterdir()) if p.is_dir() and checkpoint.checkpoints(p)}


def resolve_controller(name_or_path: str | Path) -> Path:
    """A checkpoint path as given, or the folder of the shipped controller of that name."""
    path = Path(name_or_path)
    if path.exists():
        return path
    shipped = shipped_controllers()
    if str(name_or_path) in shipped:
        return shipped[str(name_or_path)]
    names = ", ".join(shipped) or "none"
    raise checkpoint.CheckpointError(f"checkpoint not found: {name_or_path} (shipped controllers: {names})")


def shipped_name(checkpoint_path: str | Path) -> str | None:
    """The name of the shipped controller a checkpoint file belongs to (``sde``), or None for any other checkpoint."""
    folder = Path(checkpoint_path).resolve().parent
    return folder.name if folder.parent == models_dir().resolve() else None


def controller_name(checkpoint_path: str | Path) -> str:
    """A checkpoint as a results table records it: a shipped controller by its name, any other by its path as given.

    The name is what ``--controller`` takes and the same on every install; the package's path is one machine's.
    """
    return shipped_name(checkpoint_path) or str(checkpoint_path)


def run_folder(checkpoint_path: str | Path, root: str | Path = "results") -> Path:
    """Where a checkpoint's own rows (``coevo eval``'s evaluations) go: its run folder.

    For a shipped controller that is ``<root>/shipped/<name>/``, never the package (it may be read-only, and it is
    not the user's results).
    """
    name = shipped_name(checkpoint_path)
    return Path(root) / "shipped" / name if name else Path(checkpoint_path).parent


def own_basis(folder: str | Path) -> Path | None:
    """The basis a checkpoint folder carries beside its checkpoints (a shipped controller's, a sweep's), if any."""
    path = Path(folder)
    path = path if path.is_dir() else path.parent
    return path / "basis.npz" if (path / "basis.npz").is_file() else None


def shipped_basis(cfg: BasisConfig) -> Path | None:
    """A shipped controller's basis made with these offline-phase settings (same model), if there is one.

    A rebuild reproduces it only to LAPACK's rounding on another CPU (eigenvectors differ by ~1e-9), and a
    checkpoint names its basis by SHA-256: a missing basis with these settings is this file, copied, so the shipped
    controllers fit it.
    """
    want = {**asdict(cfg), "model": MODEL_FILE}
    for folder in shipped_controllers().values():
        path = own_basis(folder)
        if path is not None and all(SpectralBasis.load(path).settings.get(k) == v for k, v in want.items()):
            return path
    return None


def manifest(name: str) -> dict[str, Any]:
    """The manifest of a shipped controller."""
    return json.loads((resolve_controller(name) / "manifest.json").read_text())


def ship(run: str | Path, name: str, into: str | Path | None = None) -> Path:
    """Copy a run's newest checkpoint (and its basis) into ``coevo/models/<name>/`` (or ``into``) with a manifest.

    The manifest says what the controller is: its method, terrain, seed, iteration and env steps, and the mean
    training return and episode length over the run's last 5 % of env steps. A run started from another controller
    (``train.init``) names it, and ``total_env_steps`` counts that controller's env steps too.
    """
    from coevo.results.store import load as load_table

    rows = load_table(run, "training").sort_values("iteration")
    last = rows[rows["env_steps"] > 0.95 * rows["env_steps"].max()]
    last = last[last["episodes"] > 0]
    facts = {
        "method": str(rows["method"].iloc[-1]),
        "terrain": str(rows["terrain"].iloc[-1]),
        "seed": int(rows["seed"].iloc[-1]),
        "iteration": int(rows["iteration"].iloc[-1]),
        "env_steps": int(rows["env_steps"].iloc[-1]),
        "wall_s": float(rows["wall_s"].iloc[-1]),
        "training_return": float(last["return_mean"].mean()),
        "training_length": float(last["length_mean"].mean()),
        "code_version": str(rows["code_version"].iloc[-1]),
        "run": Path(run).name,
    }
    if not name or "/" in name:
        raise ConfigError(f"a shipped controller's name is a folder name, got {name!r}")
    data = checkpoint.read(run)
    init = data["coevo"]["meta"]["config"]["train"].get("init")
    try:
        before = int(checkpoint.read(resolve_controller(init))["coevo"]["env_steps"]) if init else 0
    except checkpoint.CheckpointError:
        before = None  # the controller it started from is gone: its env steps are unknown
    total = None if before is None else before + facts["env_steps"]
    facts.update(init=init, init_env_steps=before, total_env_steps=total)
    folder = Path(into or models_dir()) / name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    src = Path(data["path"])
    shutil.copy2(src, folder / src.name)
    config = data["coevo"]["meta"]["config"]
    if config["design"]["space"] == "spectral":
        shutil.copy2(config["design"]["basis"], folder / "basis.npz")
    (folder / "manifest.json").write_text(json.dumps({"name": name, "checkpoint": src.name, **facts}, indent=1) + "\n")
    return folder


def fitting_controller(expected: dict[str, Any]) -> Path | None:
    """The shipped controller made for ``expected`` (a run's meta, :func:`coevo.rl.train.run_meta`), if one fits.

    It fits when it was trained by the same method for the same observation layout, design space and basis, with
    the same networks (a config asking for other networks asks for another controller).
    """
    return _fit(expected)[0]


def misfit(expected: dict[str, Any]) -> str | None:
    """Why no shipped controller of ``expected``'s method and networks fits it (None: one fits, or none is theirs).

    Where the cause is the basis, the reason says what to do: a basis rebuilt on this machine is not the shipped one.
    """
    folder, reason = _fit(expected)
    return None if folder is not None else reason


def _fit(expected: dict[str, Any]) -> tuple[Path | None, str | None]:
    reason = None
    for name, folder in shipped_controllers().items():
        meta = checkpoint.read(folder)["coevo"]["meta"]
        if meta.get("method") != expected.get("method"):
            continue
        if checkpoint.stored_train(meta)["network"] != expected["config"]["train"]["network"]:
            continue
        try:
            checkpoint.check_compatible(meta, expected, path=f"the shipped {name}")
        except checkpoint.CheckpointError as err:
            if reason is None:
                reason = str(err)
                same = [meta.get(k) == expected.get(k) for k in ("obs_layout", "design_space", "basis_sha256")]
                if same == [True, True, False]:  # the basis alone (check_compatible names the first difference)
                    reason += (
                        " (`coevo basis` rebuilt the configured basis here, and another CPU rounds it differently:"
                        " remove the file and a missing basis is copied from the shipped controllers, or set"
                        " sweep.controller)"
                    )
            continue
        return folder, None
    return None, reason
