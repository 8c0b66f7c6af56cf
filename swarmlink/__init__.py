"""swarmlink: the thesis' decentralised formation controller for gliders, as runnable software."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swarmlink")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
