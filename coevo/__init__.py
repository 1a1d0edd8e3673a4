"""coevo: Spectral Design Evolution of MyoLeg's muscles and controller."""

import os
from importlib.metadata import PackageNotFoundError, version

# OpenMP threads (torch's) that busy-wait at barriers steal the cores from MuJoCo's threads and from other processes:
# measured here, a 2-thread update ran 14x slower beside a second process until waiting threads slept instead.
# Only takes effect when coevo is imported before torch, as the CLI and the workers do.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:
    __version__ = version("coevo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
