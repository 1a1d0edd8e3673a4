"""The MyoLeg model that MyoSuite's walking envs use, loaded offline and without writing outside our folders.

MyoSuite resolves ``myolegs_with_torso.xml`` against the ``myo-sim`` package and writes patched XML copies
under ``tempfile.gettempdir()``; we point that at coevo's scratch folder (``$COEVO_SCRATCH``, default
``<system temp>/coevo-<uid>``) while it resolves, and run Hugging Face code offline. The compiled model is
cached per process; callers get copies (an in-process copy is ~15 ms, a compile ~0.5 s).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import mujoco

# MyoSuite imports Hugging Face code only for datasets and checkpoints we never use.
os.environ.setdefault("HF_HUB_OFFLINE", "1")

MODEL_FILE = "myolegs_with_torso.xml"

# MyoLeg's <size njmax=5000 nconmax=2000> makes MuJoCo reserve a 1.3 GB arena per MjData, while a falling body on
# any terrain uses < 1 MB of it. Sixteen envs then reserve 21 GB of address space, and a process holding a few such
# batches cannot fork (Linux's heuristic overcommit refuses: Ray's `ray.init` failed so after in-process training).
# 64 MB keeps > 60x headroom; the physics is unchanged (only `narena` differs from MyoSuite's compiled model).
ARENA_BYTES = 64 << 20


def scratch_dir() -> Path:
    """Coevo's own scratch folder (MyoSuite's patched XML copies land here)."""
    default = Path(tempfile.gettempdir()) / f"coevo-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
    path = Path(os.environ.get("COEVO_SCRATCH", default))
    path.mkdir(parents=True, exist_ok=True)
    return path


@contextlib.contextmanager
def _temp_in(path: Path) -> Iterator[None]:
    old = tempfile.tempdir
    tempfile.tempdir = str(path)
    try:
        yield
    finally:
        tempfile.tempdir = old


@functools.cache
def model_path() -> Path:
    """Path of the compiled-ready MyoLeg XML, resolved exactly as MyoSuite's walking envs resolve it."""
    with _temp_in(scratch_dir()):
        from myosuite.envs.myo.assets._resolve import resolve_leg_xml
        from myosuite.utils.asset_path_resolver import resolve_model_xml_path

        return Path(resolve_model_xml_path(resolve_leg_xml(MODEL_FILE)))


@functools.cache
def _compiled() -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(model_path()))
    spec.memory = ARENA_BYTES
    return spec.compile()


def load_model() -> mujoco.MjModel:
    """A fresh copy of the unmodified MyoLeg model (flat ground; see :mod:`coevo.sim.terrain`)."""
    return copy.copy(_compiled())
