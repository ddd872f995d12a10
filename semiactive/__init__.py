"""semiactive: adaptive semi-active suspension control over CAN (daemon, simulator, tools)."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("semiactive")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"
