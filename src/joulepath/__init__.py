"""joulepath: energy-optimal path planning for wheeled robots on rough, unstructured terrain."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("joulepath")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0"
