"""The structure of the series per order pair, sign and resonance class, and the
numeric fill that makes a new body cheap.

For each ``(rate_order, attitude_order, sign)`` the readable derivation
(:func:`~attitude_predictor.core.series.perturbation.derive_series`) is run once with
traced body numbers (:mod:`attitude_predictor.core.series.tape`); what it gives is
kept as a :class:`Structure`: the monomial exponents, the plan's integer layout, the
recorded arithmetic, and which tape node fills each entry of the plan's matrix. A body
is then one replay of the tape (:func:`fill`), for many bodies at once in one compiled
call. A structure serves the bodies whose near-resonant integrands are the same as at
its tracing point (:meth:`~attitude_predictor.core.series.tape.Tape.serves`); another
class (a near-disc, K close to 1/2) gets its own.

Structures are kept in memory and on disk (``$ATTITUDE_PREDICTOR_CACHE`` or
``~/.cache/attitude_predictor``, a directory per version of the derivation's source),
so tracing (about a second for the error estimate's orders) happens once per machine.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import tempfile
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.series import exppoly as ep
from attitude_predictor.core.series import kernels, tape
from attitude_predictor.core.series import perturbation as pt
from attitude_predictor.core.series.tape import Registers

__all__ = ["TRACED", "Structure", "cache_directory", "fill", "fill_many", "structure_for",
           "trace"]

IntArray = NDArray[np.int64]
ComplexArray = NDArray[np.complex128]

# Generic values of kappa and k at which the derivation is traced (no coefficient that
# is not identically zero vanishes there), and the relative offset of w from the body's.
_KAPPA_TRACE = 0.6180339887498949
_K_TRACE = 1.3247179572447460
_W_OFFSET = 2.0**-20
_CHUNK = 16  # bodies per replay
# bodies per thread at least, where the replay of many runs on several threads
_PARALLEL_BODIES = 256


@dataclass(frozen=True)
class Structure:
    """What a compiled solution of one order pair, sign and resonance class holds
    besides the body's numbers."""

    rate_order: int
    attitude_order: int
    sign: int
    tape: tape.Tape
    exponents: IntArray  # (n_mono, n_symbols)
    ints: IntArray  # the plan's integer layout
    value_nodes: IntArray  # (nnz,): the tape node of each plan value
    n_time: int
    n_state: int

    @functools.cached_property
    def registers(self) -> Registers:
        """The tape on reused slots (:func:`tape.registers`), made once per process."""
        return tape.registers(self.tape.ops, self.value_nodes)

    def save(self, path: Path) -> None:
        arrays = {"ops": self.tape.ops, "template": self.tape.template,
                  "frequencies": self.tape.frequencies, "classes": self.tape.classes,
                  "exponents": self.exponents, "ints": self.ints,
                  "value_nodes": self.value_nodes,
                  "meta": np.array([self.rate_order, self.attitude_order, self.sign,
                                    self.n_time, self.n_state])}
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as f:
            np.savez(f, **arrays)  # type: ignore[arg-type]
        os.replace(f.name, path)

    @classmethod
    def load(cls, path: Path) -> Structure:
        with np.load(path) as data:
            r, a, sign, n_time, n_state = (int(v) for v in data["meta"])
            return cls(rate_order=r, attitude_order=a, sign=sign,
                       tape=tape.Tape(ops=data["ops"], template=data["template"],
                                      frequencies=data["frequencies"],
                                      classes=data["classes"]),
                       exponents=data["exponents"], ints=data["ints"],
                       value_nodes=data["value_nodes"], n_time=n_time, n_state=n_state)


def trace(rate_order: int, attitude_order: int, sign: int, w: float) -> Structure:
    """Run the derivation with traced numbers at ``w`` (and generic ``kappa``, ``k``)."""
    tracer = tape.Tracer()
    series = pt._derive(sign, tracer.input(0, w, frequency=(0, 1)),
                        tracer.input(1, _KAPPA_TRACE), tracer.input(2, _K_TRACE),
                        tracer.input(3, pt._factor(w, _K_TRACE)), rate_order, attitude_order)
    nodes: list[int] = []

    def node(value: Any) -> complex:
        nodes.append(value.index if isinstance(value, tape.Traced)
                     else tracer.constant(complex(value)))
        return complex(len(nodes))  # 1-based, so that pack_plan keeps every entry

    exponents, plan = pt._pack(series, np.zeros(7), node)
    reduced, renumbered = tape.Tape.reduce(tracer, nodes)
    value_nodes = renumbered[np.rint(plan.values.real).astype(np.int64) - 1]
    return Structure(rate_order=rate_order, attitude_order=attitude_order, sign=sign,
                     tape=reduced, exponents=exponents, ints=plan.ints,
                     value_nodes=np.ascontiguousarray(value_nodes), n_time=plan.n_time,
                     n_state=plan.n_state)


def cache_directory() -> Path | None:
    """Where structures are kept on disk (None: not at all)."""
    root = os.environ.get("ATTITUDE_PREDICTOR_CACHE")
    if root == "":
        return None
    base = Path(root) if root else Path.home() / ".cache" / "attitude_predictor"
    digest = hashlib.sha256()
    for module in (ep, pt, tape, kernels):
        digest.update(Path(str(module.__file__)).read_bytes())
    digest.update(Path(__file__).read_bytes())
    return base / f"series-{digest.hexdigest()[:16]}"


_LOCK = threading.Lock()
TRACED = [0]  # structures traced in this process (the rest came from memory or disk)
_KNOWN: dict[tuple[int, int, int], list[Structure]] = {}
_DIRECTORY: list[Path | None] = []


def _directory() -> Path | None:
    if not _DIRECTORY:
        try:
            _DIRECTORY.append(cache_directory())
        except OSError:
            _DIRECTORY.append(None)
    return _DIRECTORY[0]


def _stem(rate_order: int, attitude_order: int, sign: int) -> str:
    return f"r{rate_order}a{attitude_order}s{'+' if sign > 0 else '-'}"


def _known(rate_order: int, attitude_order: int, sign: int) -> list[Structure]:
    key = (rate_order, attitude_order, sign)
    known = _KNOWN.get(key)
    if known is None:
        known = _KNOWN[key] = []
        directory = _directory()
        if directory is not None and directory.is_dir():
            for path in sorted(directory.glob(_stem(*key) + "-*.npz")):
                try:
                    known.append(Structure.load(path))
                except (OSError, ValueError, KeyError):
                    continue  # a damaged file: traced again
    return known


def structure_for(rate_order: int, attitude_order: int, sign: int, w: float) -> Structure:
    """The structure serving a body of this ``w`` (traced and stored if none does)."""
    with _LOCK:
        known = _known(rate_order, attitude_order, sign)
        for index, candidate in enumerate(known):
            if candidate.tape.serves(w):
                if index:  # the last one used first next time (bodies come in runs)
                    known.insert(0, known.pop(index))
                return candidate
        found = trace(rate_order, attitude_order, sign, w * (1.0 + _W_OFFSET))
        if not found.tape.serves(w):  # a class boundary, or an exact resonance
            found = trace(rate_order, attitude_order, sign, w)
        known.append(found)
        TRACED[0] += 1
        directory = _directory()
        if directory is not None:
            label = hashlib.sha256(found.tape.frequencies.tobytes()
                                   + found.tape.classes.tobytes()).hexdigest()[:12]
            with contextlib.suppress(OSError):  # read-only home: kept in memory only
                found.save(directory / f"{_stem(rate_order, attitude_order, sign)}-{label}.npz")
        return found


def fill_many(w: NDArray[np.float64], kappa: NDArray[np.float64], k: NDArray[np.float64],
              sign: NDArray[np.int64], rate_order: int, attitude_order: int
              ) -> tuple[list[Structure], IntArray, list[ComplexArray]]:
    """The plan values of ``D`` bodies given by their numbers ``(D,)`` (eqs. (4), (12),
    (36)) and sign of eq. (9): the structures serving them, each body's index among
    those ``(D,)``, and per structure the values ``(members, nnz)`` of its members (in
    ascending body order). One tape replay per structure, over all its bodies."""
    w = np.ascontiguousarray(w, dtype=np.float64)
    sign = np.asarray(sign, dtype=np.int64)
    assigned = np.full(len(w), -1, dtype=np.int64)
    found: list[Structure] = []
    for s in (1, -1):
        pending = np.flatnonzero(sign == s)
        while len(pending):
            with _LOCK:
                known = list(_known(rate_order, attitude_order, s))
            for candidate in known:
                hit = (candidate.tape.serves_many(w[pending]) if len(pending) > 1
                       else np.array([candidate.tape.serves(float(w[pending[0]]))]))
                if np.any(hit):
                    assigned[pending[hit]] = len(found)
                    found.append(candidate)
                    pending = pending[~hit]
                if not len(pending):
                    break
            if len(pending):  # a new class: traced (and then serves the rest of it)
                structure_for(rate_order, attitude_order, s, float(w[pending[0]]))
    values: list[ComplexArray] = []
    for g, structure in enumerate(found):
        members = np.flatnonzero(assigned == g)
        inputs = np.empty((4, len(members)), dtype=np.complex128)
        inputs[0], inputs[1], inputs[2] = w[members], kappa[members], k[members]
        inputs[3] = 1j * w[members] / np.sqrt(k[members])  # pt._factor
        filled = np.empty((len(members), len(structure.value_nodes)), dtype=np.complex128)
        slots = structure.registers
        parts = min(numba.get_num_threads(), len(members) // _PARALLEL_BODIES)
        if parts > 1:  # (a thread per run of at least _PARALLEL_BODIES bodies)
            tape.replay_registers_parallel(structure.tape.ops, slots.slots, slots.size,
                                           structure.tape.template, inputs,
                                           slots.value_start, slots.value_columns, _CHUNK,
                                           parts, filled)
        else:
            tape.replay_registers(structure.tape.ops, slots.slots, slots.size,
                                  structure.tape.template, inputs, slots.value_start,
                                  slots.value_columns, _CHUNK, filled)
        values.append(filled)
    return found, assigned, values


def fill(bodies: Sequence[pt.BodyConstants], rate_order: int,
         attitude_order: int) -> list[pt.CompiledSolution]:
    """Compiled solutions for many bodies: one tape replay per structure."""
    if len(bodies) == 1:  # one new body (a Propagator's): the same replay, less around it
        bc = bodies[0]
        structure = structure_for(rate_order, attitude_order, bc.sign, bc.w)
        inputs = np.array([[bc.w], [bc.kappa], [bc.k], [pt._factor(bc.w, bc.k)]],
                          dtype=np.complex128)
        scratch = np.empty((len(structure.tape.ops), 1), dtype=np.complex128)
        tape.replay(structure.tape.ops, structure.tape.template, inputs, scratch)
        plan = kernels.Plan(ints=structure.ints, floats=pt._constants(bc),
                            values=scratch[structure.value_nodes, 0], n_time=structure.n_time,
                            n_state=structure.n_state)
        return [pt.CompiledSolution(constants=bc, rate_order=rate_order,
                                    attitude_order=attitude_order,
                                    exponents=structure.exponents, plan=plan)]
    numbers = np.array([(bc.w, bc.kappa, bc.k) for bc in bodies],
                       dtype=np.float64).reshape(-1, 3)
    sign = np.array([bc.sign for bc in bodies], dtype=np.int64)
    found, assigned, values = fill_many(numbers[:, 0], numbers[:, 1], numbers[:, 2], sign,
                                        rate_order, attitude_order)
    out: list[pt.CompiledSolution] = [None] * len(bodies)  # type: ignore[list-item]
    for g, structure in enumerate(found):
        for j, i in enumerate(np.flatnonzero(assigned == g).tolist()):
            bc = bodies[i]
            plan = kernels.Plan(ints=structure.ints, floats=pt._constants(bc),
                                values=values[g][j], n_time=structure.n_time,
                                n_state=structure.n_state)
            out[i] = pt.CompiledSolution(constants=bc, rate_order=rate_order,
                                         attitude_order=attitude_order,
                                         exponents=structure.exponents, plan=plan)
    return out
