"""deepra: safe, hands-off reinforcement learning with reach-avoid safety filters."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("deepra")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0"
