"""skycast: minute-ahead solar forecasting from ground-based sky cameras.

Pure science layer: numpy / xarray in, numpy / xarray out. No orchestration, no file or network
I/O (see ``storage`` for the archive and readers, ``tasks`` / ``flows`` for orchestration).
The science follows Urquhart (2014), *Development of a sky imaging system for short-term solar
power forecasting*, PhD dissertation, UC San Diego; chapter and equation numbers in docstrings
refer to it.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("skycast")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.1.0+src"

__all__ = ["__version__"]
