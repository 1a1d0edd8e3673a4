"""Starting or joining Ray. Only ``coevo/search`` knows Ray.

Local mode starts Ray in this process's machine with every port on 127.0.0.1: by default Ray binds to the
machine's network address, and ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` in the environment of the processes it
starts keeps them on loopback (measured: GCS, raylet, object manager, workers). Its temp and log folders go under
the system temp folder, never the working directory; the dashboard stays off locally. Token authentication
(Ray 2.60's default) stays on: a local head writes its token under ``~/.ray`` unless ``RAY_AUTH_TOKEN_PATH`` says
where, and clients of a remote cluster read it from there (see the README's Ray section).
"""

from __future__ import annotations

import os
import secrets
import sys
import tempfile
from pathlib import Path

LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}


def start(address: str | None, num_cpus: int | None = None) -> str:
    """Join the cluster at ``address`` (or ``RAY_ADDRESS``), else start a local one on loopback; returns its address."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    if not address:
        # Ray reads this setting when it is imported (ray_constants.ENABLE_RAY_CLUSTER): the processes it starts
        # inherit the environment; this process, if it imported Ray already, is told directly.
        os.environ.update(LOOPBACK)
        if "ray" in sys.modules:
            from ray._private import ray_constants

            ray_constants.ENABLE_RAY_CLUSTER = False
    import ray

    if ray.is_initialized():
        return ray.get_runtime_context().gcs_address
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ensure_token_file()
        ray.init(
            num_cpus=num_cpus,
            include_dashboard=False,
            log_to_driver=False,
            _temp_dir=tempfile.mkdtemp(prefix="coevo-ray-"),
            object_store_memory=200 * 1024**2,
        )
    return ray.get_runtime_context().gcs_address


def ensure_token_file() -> None:
    """Make the token file ``RAY_AUTH_TOKEN_PATH`` names where it is missing, before a local Ray starts with it."""
    # A local head creates ~/.ray/auth_token itself; a token path named in RAY_AUTH_TOKEN_PATH must exist first.
    path = os.environ.get("RAY_AUTH_TOKEN_PATH")
    if path and not Path(path).is_file():
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(secrets.token_hex(32))
        Path(path).chmod(0o600)


def join(address: str | None, num_cpus: int | None = None) -> bool:
    """:func:`start` unless this process is connected already (a sweep run inside a study's Ray task).

    Returns whether this call connected, i.e. whether the caller should :func:`stop` when it is done.
    """
    import ray

    if ray.is_initialized():
        return False
    start(address, num_cpus)
    return True


def stop() -> None:
    """Disconnect (and stop a local Ray this process started)."""
    import ray

    if ray.is_initialized():
        ray.shutdown()
