"""Replacing a file atomically: write a dot-named temporary file beside it, then rename it over the target.

Readers never see a half-written file under the real name (pyarrow and pandas also skip dot-named files), and a
crash leaves at most a stray dot-file, never a truncated result, table or checkpoint.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def replace_atomically(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on ``.<name>.tmp`` beside ``path``, then rename it over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)
    return path
