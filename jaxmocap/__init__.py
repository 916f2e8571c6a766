"""jaxmocap: stereo markerless upper-body motion capture, MMM retargeting and DMP reaching in JAX."""

from importlib.metadata import PackageNotFoundError, version as _version

from . import cameras as cameras, io as io


try:
    __version__ = _version("jaxmocap")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0"
