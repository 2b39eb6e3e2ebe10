"""Locate the package's installed data (``config/``) without importing ROS.

In a colcon install the files are under ``<prefix>/share/attitude_predictor/config``
(found through ``AMENT_PREFIX_PATH``); in a source checkout they are beside the
package.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["config_dir", "config_path", "given_or_packaged"]

PACKAGE = "attitude_predictor"


def config_dir() -> Path:
    """The first ``config`` folder found: source checkout, then each ament prefix."""
    candidates = [Path(__file__).resolve().parent.parent / "config"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / PACKAGE / "config")
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(
        f"no {PACKAGE} config folder found (looked in: {', '.join(map(str, candidates))})")


def config_path(relative: str) -> Path:
    """Path of a file under the config folder, e.g. ``scenarios/geos1_manoeuvre.yaml``."""
    return config_dir() / relative


def given_or_packaged(value: str | Path) -> Path:
    """A data file's path: as given when it exists or is absolute, else under the
    package's ``config/`` folder when it is there (``scenarios/geos1_manoeuvre.yaml``
    works from any directory); else as given (the caller reports it missing)."""
    path = Path(value).expanduser()
    if path.is_file() or path.is_absolute():
        return path
    try:
        packaged = config_dir() / path
    except FileNotFoundError:
        return path
    return packaged if packaged.is_file() else path
