"""Recorded arithmetic: the derivation of the series, replayed for any body.

The structure of the perturbation series (which terms ``tau**n exp(i (a + b w) tau)``
carry which monomials of the state symbols) depends only on the order pair, the sign
of eq. (9) and which integrands are (near-)resonant; only the numbers depend on the
body, through ``w``, ``kappa``, ``k`` and ``i w / sqrt k``
(:mod:`attitude_predictor.core.series.perturbation`). Running the readable derivation
once with :class:`Traced` numbers in place of those four records every complex
operation it does on them in a :class:`Tape`; replaying the tape
(:func:`replay`, compiled) with another body's four numbers gives that body's
coefficients with the same operations, in microseconds.

The derivation branches on the body in one place only: the limit form of an integral
when ``|a + b w| < SMALL_FREQUENCY`` (exactly zero: the plain power). Every frequency
so tested is recorded with its class (0: exactly zero, 1: small, 2: regular), and a
tape serves exactly the bodies whose frequencies fall in the same classes
(:meth:`Tape.serves`). The derivation drops coefficients that are exactly zero; it is
traced at generic values of the body numbers so that only identically vanishing ones
are dropped.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from attitude_predictor.core.series import exppoly as ep

__all__ = [
    "INPUTS",
    "Registers",
    "Tape",
    "Traced",
    "Tracer",
    "classify",
    "registers",
    "replay",
    "replay_registers",
    "replay_registers_parallel",
    "replay_values",
]

ComplexArray = NDArray[np.complex128]
IntArray = NDArray[np.int64]

INPUTS = ("w", "kappa", "k", "factor")  # factor = i w / sqrt(k)
_CONST, _INPUT, _ADD, _SUB, _MUL, _DIV, _NEG, _CONJ = range(8)


def classify(a: int, b: int, w: float) -> int:
    """0 if ``a + b w`` is exactly zero, 1 if below ``SMALL_FREQUENCY``, else 2 (as
    :func:`~attitude_predictor.core.series.exppoly.integrate0` decides)."""
    f = a + b * w
    if f == 0.0:
        return 0
    return 1 if abs(f) < ep.SMALL_FREQUENCY else 2


class Tracer:
    """The operations recorded while a derivation runs on :class:`Traced` numbers."""

    def __init__(self) -> None:
        self.ops: list[tuple[int, int, int]] = []
        self.constants: list[complex] = []
        self._constant_index: dict[complex, int] = {}
        self.frequencies: dict[tuple[int, int], int] = {}  # (a, b) -> class

    def node(self, op: int, a: int, b: int) -> int:
        self.ops.append((op, a, b))
        return len(self.ops) - 1

    def constant(self, value: complex) -> int:
        value = complex(value)
        index = self._constant_index.get(value)
        if index is None:
            self.constants.append(value)
            index = self._constant_index[value] = self.node(_CONST, len(self.constants) - 1, 0)
        return index

    def input(self, position: int, value: complex,
              frequency: tuple[int, int] | None = None) -> Traced:
        return Traced(self, self.node(_INPUT, position, 0), complex(value), frequency)


def _is_number(x: object) -> bool:
    return isinstance(x, (int, float, complex)) and not isinstance(x, bool)


class Traced:
    """A complex number that records how it is computed; ``value`` is its value at the
    tracing point. ``frequency`` tags ``a + b w`` (so that tests of it are recorded)."""

    __slots__ = ("frequency", "index", "tracer", "value")

    def __init__(self, tracer: Tracer, index: int, value: complex,
                 frequency: tuple[int, int] | None = None) -> None:
        self.tracer, self.index, self.value, self.frequency = tracer, index, value, frequency

    def _operand(self, other: Any) -> int:
        if isinstance(other, Traced):
            return other.index
        return self.tracer.constant(other)

    def _make(self, op: int, a: int, b: int, value: complex,
              frequency: tuple[int, int] | None = None) -> Traced:
        return Traced(self.tracer, self.tracer.node(op, a, b), value, frequency)

    def __add__(self, other: Any) -> Any:
        if isinstance(other, Traced):
            return self._make(_ADD, self.index, other.index, self.value + other.value)
        if not _is_number(other):
            return NotImplemented
        if other == 0:
            return self
        frequency = None
        if isinstance(other, int) and self.frequency is not None and self.frequency[0] == 0:
            frequency = (other, self.frequency[1])  # a + b w
        return self._make(_ADD, self.index, self.tracer.constant(other), self.value + other,
                          frequency)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Any:
        if isinstance(other, Traced):
            return self._make(_SUB, self.index, other.index, self.value - other.value)
        if not _is_number(other):
            return NotImplemented
        if other == 0:
            return self
        return self._make(_SUB, self.index, self.tracer.constant(other), self.value - other)

    def __rsub__(self, other: Any) -> Any:
        if not _is_number(other):
            return NotImplemented
        return self._make(_SUB, self.tracer.constant(other), self.index, other - self.value)

    def __mul__(self, other: Any) -> Any:
        if isinstance(other, Traced):
            return self._make(_MUL, self.index, other.index, self.value * other.value)
        if not _is_number(other):
            return NotImplemented
        if other == 1:
            return self
        if other == 0:
            return 0j
        frequency = None
        if isinstance(other, int) and self.frequency == (0, 1):
            frequency = (0, other)  # b w
        return self._make(_MUL, self.index, self.tracer.constant(other), self.value * other,
                          frequency)

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Any:
        if isinstance(other, Traced):
            return self._make(_DIV, self.index, other.index, self.value / other.value)
        if not _is_number(other):
            return NotImplemented
        return self._make(_DIV, self.index, self.tracer.constant(other), self.value / other)

    def __rtruediv__(self, other: Any) -> Any:
        if not _is_number(other):
            return NotImplemented
        return self._make(_DIV, self.tracer.constant(other), self.index, other / self.value)

    def __neg__(self) -> Traced:
        return self._make(_NEG, self.index, 0, -self.value)

    def __pow__(self, exponent: int) -> Any:
        if not isinstance(exponent, int) or exponent < 0:
            return NotImplemented
        result: Any = 1.0 + 0j
        for _ in range(exponent):
            result = self * result if isinstance(result, Traced) else self
        return result

    def conjugate(self) -> Traced:
        return self._make(_CONJ, self.index, 0, self.value.conjugate())

    def _record(self) -> None:
        if self.frequency is not None:
            a, b = self.frequency
            value = self.value.real
            cls = 0 if value == 0.0 else (1 if abs(value) < ep.SMALL_FREQUENCY else 2)
            self.tracer.frequencies[(a, b)] = cls

    def __abs__(self) -> float:
        self._record()
        return abs(self.value)

    def __eq__(self, other: object) -> bool:
        self._record()
        return bool(self.value == (other.value if isinstance(other, Traced) else other))

    def __ne__(self, other: object) -> bool:
        return not self.__eq__(other)

    def __hash__(self) -> int:
        return self.index


@dataclass(frozen=True)
class Tape:
    """Recorded operations reduced to those an output depends on.

    ``ops`` ``(n, 3)``: op code and operand node indices; node ``i`` is op ``i``.
    ``template`` ``(n,)``: constants in place (other nodes are overwritten by a replay).
    ``frequencies`` ``(P, 2)`` and ``classes`` ``(P,)``: the tested ``(a, b)`` and their
    class at the tracing point.
    """

    ops: IntArray
    template: ComplexArray
    frequencies: IntArray
    classes: IntArray

    def serves_many(self, w: NDArray[np.float64]) -> NDArray[np.bool_]:
        """:meth:`serves` for each of many ``w`` ``(N,)``."""
        a = self.frequencies[:, 0].astype(np.float64)
        b = self.frequencies[:, 1].astype(np.float64)
        f = a[None, :] + b[None, :] * w[:, None]
        classes = np.where(f == 0.0, 0, np.where(np.abs(f) < ep.SMALL_FREQUENCY, 1, 2))
        return np.asarray(np.all(classes == self.classes[None, :], axis=1))

    def serves(self, w: float) -> bool:
        """Whether a body of this ``w`` makes every recorded test decide as when traced."""
        return all(classify(a, b, w) == cls for a, b, cls in self._tests)

    @functools.cached_property
    def _tests(self) -> list[tuple[int, int, int]]:
        """The recorded tests as plain numbers: ``(a, b, class)``."""
        return [(a, b, cls) for (a, b), cls in zip(self.frequencies.tolist(),
                                                    self.classes.tolist(), strict=True)]

    @classmethod
    def reduce(cls, tracer: Tracer, outputs: list[int]) -> tuple[Tape, IntArray]:
        """The tape computing ``outputs`` (node indices); returns it and the outputs'
        indices in it."""
        ops = np.array(tracer.ops, dtype=np.int64).reshape(-1, 3)
        needed = np.zeros(len(ops), dtype=np.bool_)
        needed[outputs] = True
        _mark(ops, needed)
        kept = np.flatnonzero(needed)
        renumber = np.full(len(ops), -1, dtype=np.int64)
        renumber[kept] = np.arange(len(kept))
        reduced = ops[kept].copy()
        computed = reduced[:, 0] >= _ADD
        reduced[computed, 1] = renumber[reduced[computed, 1]]
        binary = computed & (reduced[:, 0] != _NEG) & (reduced[:, 0] != _CONJ)
        reduced[binary, 2] = renumber[reduced[binary, 2]]
        template = np.zeros(len(kept), dtype=np.complex128)
        constant = reduced[:, 0] == _CONST
        template[constant] = np.array(tracer.constants, dtype=np.complex128)[
            reduced[constant, 1]] if np.any(constant) else []
        pairs = sorted(tracer.frequencies)
        tape = cls(ops=np.ascontiguousarray(reduced), template=template,
                   frequencies=np.array(pairs, dtype=np.int64).reshape(-1, 2),
                   classes=np.array([tracer.frequencies[p] for p in pairs], dtype=np.int64))
        return tape, renumber[np.asarray(outputs, dtype=np.int64)]


@numba.njit(cache=True)
def _mark(ops: IntArray, needed: NDArray[np.bool_]) -> None:
    for i in range(len(ops) - 1, -1, -1):
        if needed[i]:
            op = ops[i, 0]
            if op >= _ADD:
                needed[ops[i, 1]] = True
                if op != _NEG and op != _CONJ:
                    needed[ops[i, 2]] = True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def replay(ops: IntArray, template: ComplexArray, inputs: ComplexArray,
           out: ComplexArray) -> None:
    """Run the tape for ``B`` bodies at once: ``inputs`` ``(4, B)`` (:data:`INPUTS`),
    ``out`` ``(n, B)`` (every node's value; the loop over bodies is vectorised).

    The operations of :func:`_replay_chunk` with node ``i`` in row ``i``, written out
    on their own: one new body (a ``Propagator``'s) replays its series here, and this
    loop takes 79 us for the (4, 3) series where the register replay's takes 113 us
    (one body, this machine)."""
    bodies = inputs.shape[1]
    for i in range(ops.shape[0]):
        op, a, b = ops[i, 0], ops[i, 1], ops[i, 2]
        if op == _CONST:
            for m in range(bodies):
                out[i, m] = template[i]
        elif op == _INPUT:
            for m in range(bodies):
                out[i, m] = inputs[a, m]
        elif op == _ADD:
            for m in range(bodies):
                out[i, m] = out[a, m] + out[b, m]
        elif op == _SUB:
            for m in range(bodies):
                out[i, m] = out[a, m] - out[b, m]
        elif op == _MUL:
            for m in range(bodies):
                out[i, m] = out[a, m] * out[b, m]
        elif op == _DIV:
            for m in range(bodies):
                out[i, m] = out[a, m] / out[b, m]
        elif op == _NEG:
            for m in range(bodies):
                out[i, m] = -out[a, m]
        else:
            for m in range(bodies):
                out[i, m] = out[a, m].conjugate()


@numba.njit(cache=True, nogil=True, error_model="numpy")
def replay_values(ops: IntArray, template: ComplexArray, inputs: ComplexArray,
                  value_nodes: IntArray, chunk: int, out: ComplexArray) -> None:
    """:func:`replay` for ``B`` bodies ``inputs`` ``(4, B)``, ``chunk`` bodies at a time (so
    that the node values stay in the cache), keeping only the nodes ``value_nodes``:
    ``out`` ``(B, len(value_nodes))``."""
    bodies = inputs.shape[1]
    scratch = np.empty((ops.shape[0], chunk), dtype=np.complex128)
    for first in range(0, bodies, chunk):
        count = min(chunk, bodies - first)
        part = scratch[:, :count]
        replay(ops, template, np.ascontiguousarray(inputs[:, first: first + count]), part)
        for m in range(count):
            row = out[first + m]
            for j in range(value_nodes.shape[0]):
                row[j] = part[value_nodes[j], m]


@dataclass(frozen=True)
class Registers:
    """A tape's operations on reused slots, for :func:`replay_registers`: ``slots``
    ``(n, 3)`` the slot of each node and of its operands (node ``i``'s value lives in
    slot ``slots[i, 0]`` from its operation to its last use), ``size`` the number of
    slots, and the plan values each node fills: ``value_columns[value_start[i]:
    value_start[i + 1]]``."""

    slots: IntArray
    size: int
    value_start: IntArray
    value_columns: IntArray


def registers(ops: IntArray, value_nodes: IntArray) -> Registers:
    """The slots of :class:`Registers` for a tape ``ops`` whose outputs are
    ``value_nodes``: a slot is free again after its node's last use, so that only the
    nodes alive at once take memory (about a tenth of the tape)."""
    value_nodes = np.asarray(value_nodes, dtype=np.int64)
    slots = np.empty((len(ops), 3), dtype=np.int64)
    size = _allocate(ops, slots)
    order = np.argsort(value_nodes, kind="stable")
    counts = np.bincount(value_nodes, minlength=len(ops))
    start = np.zeros(len(ops) + 1, dtype=np.int64)
    np.cumsum(counts, out=start[1:])
    return Registers(slots=slots, size=int(size), value_start=start,
                     value_columns=np.ascontiguousarray(order, dtype=np.int64))


@numba.njit(cache=True)
def _allocate(ops: IntArray, slots: IntArray) -> int:  # pragma: no cover (compiled)
    n = ops.shape[0]
    last = np.full(n, -1, dtype=np.int64)
    for i in range(n):
        op = ops[i, 0]
        if op >= _ADD:
            last[ops[i, 1]] = i
            if op != _NEG and op != _CONJ:
                last[ops[i, 2]] = i
    free = np.empty(n, dtype=np.int64)
    top = 0
    size = 0
    for i in range(n):
        op, a, b = ops[i, 0], ops[i, 1], ops[i, 2]
        slots[i, 1] = a
        slots[i, 2] = b
        if op >= _ADD:
            slots[i, 1] = slots[a, 0]
            if last[a] == i:  # read before the result is written, element by element
                free[top] = slots[a, 0]
                top += 1
            if op != _NEG and op != _CONJ:
                slots[i, 2] = slots[b, 0]
                if last[b] == i and b != a:
                    free[top] = slots[b, 0]
                    top += 1
        if top:
            top -= 1
            slots[i, 0] = free[top]
        else:
            slots[i, 0] = size
            size += 1
        if last[i] == -1:  # an output only: copied out as soon as it is computed
            free[top] = slots[i, 0]
            top += 1
    return size


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _replay_chunk(ops: IntArray, slots: IntArray, reg: ComplexArray, template: ComplexArray,
                  inputs: ComplexArray, value_start: IntArray, value_columns: IntArray,
                  first: int, count: int, out: ComplexArray) -> None:  # pragma: no cover
    """Bodies ``first .. first + count`` of :func:`replay_registers` in the registers
    ``reg`` ``(size, >= count)``."""
    for i in range(ops.shape[0]):
        op, d, a, b = ops[i, 0], slots[i, 0], slots[i, 1], slots[i, 2]
        if op == _MUL:
            for m in range(count):
                reg[d, m] = reg[a, m] * reg[b, m]
        elif op == _ADD:
            for m in range(count):
                reg[d, m] = reg[a, m] + reg[b, m]
        elif op == _SUB:
            for m in range(count):
                reg[d, m] = reg[a, m] - reg[b, m]
        elif op == _CONST:
            for m in range(count):
                reg[d, m] = template[i]
        elif op == _INPUT:
            for m in range(count):
                reg[d, m] = inputs[a, first + m]
        elif op == _DIV:
            for m in range(count):
                reg[d, m] = reg[a, m] / reg[b, m]
        elif op == _NEG:
            for m in range(count):
                reg[d, m] = -reg[a, m]
        else:
            for m in range(count):
                reg[d, m] = reg[a, m].conjugate()
        for j in range(value_start[i], value_start[i + 1]):
            column = value_columns[j]
            for m in range(count):
                out[first + m, column] = reg[d, m]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def replay_registers(ops: IntArray, slots: IntArray, size: int, template: ComplexArray,
                     inputs: ComplexArray, value_start: IntArray, value_columns: IntArray,
                     chunk: int, out: ComplexArray) -> None:  # pragma: no cover (compiled)
    """:func:`replay_values` on the slots of :class:`Registers` (the same operations in
    the same order, so the same numbers): ``inputs`` ``(4, B)``, ``out`` ``(B, nnz)``,
    ``chunk`` bodies at a time in ``size`` slots."""
    bodies = inputs.shape[1]
    reg = np.empty((size, chunk), dtype=np.complex128)
    for first in range(0, bodies, chunk):
        _replay_chunk(ops, slots, reg, template, inputs, value_start, value_columns, first,
                      min(chunk, bodies - first), out)


@numba.njit(cache=True, nogil=True, error_model="numpy", parallel=True)
def replay_registers_parallel(ops: IntArray, slots: IntArray, size: int,
                              template: ComplexArray, inputs: ComplexArray,
                              value_start: IntArray, value_columns: IntArray, chunk: int,
                              parts: int, out: ComplexArray) -> None:  # pragma: no cover
    """:func:`replay_registers` with the bodies in ``parts`` runs of whole chunks, one
    thread each (each body the same operations: the same numbers); every run's
    registers allocated before the parallel loop."""
    bodies = inputs.shape[1]
    chunks = (bodies + chunk - 1) // chunk
    per_part = (chunks + parts - 1) // parts
    regs = np.empty((parts, size, chunk), dtype=np.complex128)
    for p in numba.prange(parts):
        reg = regs[p]
        for c in range(p * per_part, min((p + 1) * per_part, chunks)):
            first = c * chunk
            _replay_chunk(ops, slots, reg, template, inputs, value_start, value_columns,
                          first, min(chunk, bodies - first), out)
