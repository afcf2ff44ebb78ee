"""A usable Numba cache for every install, read-only ones included.

Numba caches a ``cache=True`` function next to its source (``__pycache__``) or in the user's cache
folder; where neither is writable (a read-only install with no writable HOME) it refuses to
compile the function at all ("cannot cache function …: no locator available"). Before any of our
cached functions is defined, :func:`ensure_cache_for` checks that one of Numba's own locations
works for the source file and otherwise points Numba at a temporary folder, with a warning.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from pathlib import Path

_FALLBACK: list[str] = []


class _Probe:
    """The part of a function Numba's cache locators look at."""

    class __code__:  # noqa: N801 - mimics a function's attribute
        co_firstlineno = 1


def _numba_can_cache(source: Path) -> bool:
    from numba.core import caching, config

    if config.CACHE_DIR:
        return True
    for locator in (caching.InTreeCacheLocator, caching.UserWideCacheLocator):
        try:
            if locator.from_function(_Probe, str(source)) is not None:
                return True
        except OSError:
            continue
    return False


def ensure_cache_for(source: str | Path) -> None:
    """Make sure Numba can cache functions defined in the file ``source``."""
    from numba.core import config

    source = Path(source)
    if _numba_can_cache(source):
        return
    if not _FALLBACK:
        _FALLBACK.append(tempfile.mkdtemp(prefix="ftsm-fast-numba-"))
        warnings.warn(
            f"Numba cannot write its cache next to {source.parent} nor in the user's cache folder;"
            f" compiled kernels are cached in {_FALLBACK[0]} for this process only (set"
            " NUMBA_CACHE_DIR to a writable folder to keep them)", RuntimeWarning, stacklevel=2)
    config.CACHE_DIR = _FALLBACK[0]
    os.environ.setdefault("NUMBA_CACHE_DIR", _FALLBACK[0])
