"""coevo: Spectral Design Evolution of MyoLeg's muscles and controller."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("coevo")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"
