"""numba's cache of this package's kernels, kept fresh as one unit.

numba stamps a cached kernel with its own source file only. Its machine code also holds
what it inlines or calls from other files (the series kernels' helpers inside a chained
forecast, a table layout, a constant of another module, all frozen at compile time).
After an edit of one of those, numba would load the old code for the unchanged file:
silently wrong results, or a crash. So every kernel of ``attitude_predictor`` is stamped
with its own file *and* a digest of every source file of ``attitude_predictor/core``
(everything a kernel can inline lives there: the import layers allow nothing above it),
and an edit there compiles them all again on first use, once.

:func:`register` puts :class:`CoreStampedLocator` first among numba's cache locators; it
runs when ``attitude_predictor.core`` is imported, before any kernel is defined. It
finds the cache folder as numba would (``NUMBA_CACHE_DIR``, ``__pycache__`` next to the
file, the user-wide folder) and changes only the stamp. Where the locator classes are
chosen through ``NUMBA_CACHE_LOCATOR_CLASSES``, numba uses those and this is not used.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from numba.core import caching

__all__ = ["CoreStampedLocator", "core_digest", "register"]

_PACKAGE = Path(__file__).resolve().parents[1]
_CORE = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=1)
def core_digest() -> str:
    """sha256 of every ``.py`` file under ``attitude_predictor/core`` (paths and contents,
    in path order), once per process."""
    digest = hashlib.sha256()
    for path in sorted(_CORE.rglob("*.py")):
        digest.update(str(path.relative_to(_CORE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


class CoreStampedLocator(caching._CacheLocator):
    """numba's own locator for a kernel of this package, its stamp joined with
    :func:`core_digest`."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self._py_file = inner._py_file  # (numba reads it for its messages)

    def get_cache_path(self) -> str:
        path: str = self._inner.get_cache_path()
        return path

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_source_stamp(self) -> Any:
        return (self._inner.get_source_stamp(), core_digest())

    def get_disambiguator(self) -> str:
        disambiguator: str = self._inner.get_disambiguator()
        return disambiguator

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> Any:
        try:
            inside = Path(py_file).resolve().is_relative_to(_PACKAGE)
        except (OSError, ValueError):
            inside = False
        if not inside:
            return None
        locators: list[Any] = caching.CacheImpl._locator_classes
        for locator in locators:
            if locator is cls:
                continue
            inner = locator.from_function(py_func, py_file)
            if inner is not None:
                return cls(inner)
        return None


def register() -> None:
    """Put :class:`CoreStampedLocator` first among numba's locators (once)."""
    classes: list[Any] = caching.CacheImpl._locator_classes
    if CoreStampedLocator not in classes:
        classes.insert(0, CoreStampedLocator)
