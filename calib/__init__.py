"""Camera calibration suite for the transparent-labware cell: intrinsics, hand-eye and verification."""

from importlib import metadata as _metadata

try:
    __version__ = _metadata.version("transparent-cell")
except _metadata.PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+source"
