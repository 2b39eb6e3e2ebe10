"""Frozen records copied without their constructor.

The core's results and states are frozen dataclasses; ``dataclasses.replace`` runs their
generated ``__init__`` for every field, which was a large part of a short forecast's and
of a measurement's Python. :func:`replaced` is the same copy with the fields set
directly."""

from __future__ import annotations

from typing import Any, TypeVar

__all__ = ["replaced"]

_R = TypeVar("_R")


def replaced(record: _R, **changes: Any) -> _R:
    """``dataclasses.replace(record, **changes)`` without the constructor: a new record
    of the same type, its fields ``record``'s with ``changes`` set (no field is checked:
    the caller passes values of the fields' own kinds)."""
    out: _R = object.__new__(type(record))
    out.__dict__.update(record.__dict__, **changes)
    return out
