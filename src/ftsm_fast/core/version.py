"""The installed package's version, from its metadata (``pyproject.toml`` is its one source)."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ftsm-fast")
except PackageNotFoundError:  # a source tree on sys.path, never installed
    __version__ = "0+unknown"
