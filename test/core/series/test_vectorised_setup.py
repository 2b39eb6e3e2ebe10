"""The per-body set-up over arrays of bodies equals the single-body set-up.

``principal_axes`` / ``paper_frames`` (rigid_body), ``body_constants_many``
(perturbation) and ``structure.fill_many`` replay the same arithmetic as
``RigidBody.from_inertia`` / ``paper_frame``, ``body_constants`` and ``compile_solution``,
one operation over all bodies instead of one body at a time. LAPACK's eigh runs per matrix
either way and the replayed tape is the same, so they agree to rounding: 1e-12 relative to
each quantity's magnitude is the contract. Bodies: random of both axis types, one near the
K = 1/2 resonance, one near-disc (Iz close to Ix + Iy), rotated tensors.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from attitude_predictor.core import quaternion as quat
from attitude_predictor.core.rigid_body import (
    SPIN_KINDS,
    InertiaError,
    RigidBody,
    paper_frames,
    principal_axes,
)
from attitude_predictor.core.series import perturbation as pt
from attitude_predictor.core.series import structure, tape

RNG = np.random.default_rng(4411)


def _bodies() -> list[np.ndarray]:
    out = []
    for i in range(16):
        a = RNG.uniform(80.0, 120.0)
        b = a * RNG.uniform(1.05, 1.5)
        spin = (RNG.uniform(b * 1.05, (a + b) * 0.99) if i % 2 == 0
                else RNG.uniform(max(b - a, 0.3 * a) * 1.02, a * 0.95))
        out.append(np.array([a, b, spin]))
    out.append(np.array([100.0, 100.0 * (1 + 1e-3 * RNG.uniform()), 150.0 + RNG.uniform()]))
    out.append(np.array([100.0, 150.0, 249.9 + 0.05 * RNG.uniform()]))  # near-disc
    tensors = []
    for m in out:
        rotation = quat.to_matrix(quat.normalize(RNG.normal(size=4)))
        tensors.append(rotation @ np.diag(m) @ rotation.T)
    return tensors


def test_frames_and_constants_equal_single_body() -> None:
    tensors = np.array(_bodies())
    _, moments, axes = principal_axes(tensors)
    for d, tensor in enumerate(tensors):
        body = RigidBody.from_inertia(tensor)
        np.testing.assert_allclose(moments[d], body.moments, rtol=1e-12, atol=0)
        np.testing.assert_allclose(axes[d], body.axes, rtol=0, atol=1e-12)
    count = len(tensors)
    for spin_index in range(3):
        for positive in (True, False):
            frames = paper_frames(moments, axes, np.full(count, spin_index),
                                  np.full(count, positive))
            for d, tensor in enumerate(tensors):
                frame = RigidBody.from_inertia(tensor).paper_frame(spin_index,
                                                                   1.0 if positive else -1.0)
                np.testing.assert_allclose(frames.matrix[d], frame.matrix, rtol=0, atol=1e-12)
                np.testing.assert_allclose(frames.moments[d], frame.moments, rtol=1e-12)
                np.testing.assert_allclose(frames.quaternion[d], frame.quaternion, rtol=0,
                                           atol=1e-12)
                assert SPIN_KINDS[int(frames.kind[d])] == frame.spin_kind


def test_series_values_equal_single_body() -> None:
    tensors = np.array(_bodies())
    _, moments, axes = principal_axes(tensors)
    spin = np.full(len(tensors), 2)  # the largest or smallest moment: major or minor axis
    spin[1::2] = 0
    frames = paper_frames(moments, axes, spin, np.ones(len(tensors), dtype=np.bool_))
    floats, kappa = pt.body_constants_many(frames.moments)
    for order in ((2, 2), (4, 3), (1, 1)):
        found, assigned, values = structure.fill_many(
            floats[:, 2], kappa, floats[:, 1], floats[:, 3].astype(np.int64), *order)
        for d in range(len(tensors)):
            pt.clear_solution_cache()  # (the single-body path, not a kept solution)
            single = pt.compile_solution(*(float(m) for m in frames.moments[d]), *order)
            np.testing.assert_allclose(floats[d], pt._constants(single.constants), rtol=1e-15)
            assert kappa[d] == pytest.approx(single.constants.kappa, rel=1e-15)
            g = int(assigned[d])
            row = int(np.searchsorted(np.flatnonzero(assigned == g), d))
            np.testing.assert_array_equal(found[g].ints, single.plan.ints)
            scale = float(np.max(np.abs(single.plan.values)))
            np.testing.assert_allclose(values[g][row], single.plan.values, rtol=0,
                                       atol=1e-12 * scale)


def test_replay_on_reused_slots_equals_the_full_replay() -> None:
    """The replay on reused slots does the same operations in the same order as the replay
    that keeps every node, so its values are the same numbers (bit for bit), for any chunk
    of bodies (including a last, partial chunk)."""
    tensors = np.array(_bodies())
    _, moments, axes = principal_axes(tensors)
    frames = paper_frames(moments, axes, np.full(len(tensors), 2),
                          np.ones(len(tensors), dtype=np.bool_))
    floats, kappa = pt.body_constants_many(frames.moments[::2])  # major-axis spinners
    w, k = floats[:, 2], floats[:, 1]
    found = structure.structure_for(4, 3, int(floats[0, 3]), float(w[0]))
    served = np.flatnonzero(found.tape.serves_many(w) & (floats[:, 3] == floats[0, 3]))
    inputs = np.array([w[served], kappa[served], k[served],
                       1j * w[served] / np.sqrt(k[served])], dtype=np.complex128)
    full = np.empty((len(found.tape.ops), len(served)), dtype=np.complex128)
    tape.replay(found.tape.ops, found.tape.template, inputs, full)
    slots = found.registers
    assert slots.size < len(found.tape.ops) // 4  # only the nodes alive at once
    for chunk in (1, 3, 16):
        out = np.empty((len(served), len(found.value_nodes)), dtype=np.complex128)
        tape.replay_registers(found.tape.ops, slots.slots, slots.size, found.tape.template,
                              inputs, slots.value_start, slots.value_columns, chunk, out)
        np.testing.assert_array_equal(out, full[found.value_nodes].T)
        # the same on threads: runs of whole chunks, more runs than threads and than
        # chunks too (a run with nothing to do)
        for parts in (1, 2, 3, len(served) // chunk + 2):
            parallel = np.full_like(out, np.nan)
            tape.replay_registers_parallel(found.tape.ops, slots.slots, slots.size,
                                           found.tape.template, inputs, slots.value_start,
                                           slots.value_columns, chunk, parts, parallel)
            np.testing.assert_array_equal(parallel, full[found.value_nodes].T)


def test_many_bodies_on_threads_equal_one_thread() -> None:
    """Enough bodies for the replay on threads (structure._PARALLEL_BODIES a thread):
    the same values, bit for bit, as on one thread."""
    rng = np.random.default_rng(11)
    count = 3 * structure._PARALLEL_BODIES
    tensors = np.array([np.diag(np.array([100.0, 120.0, 150.0])
                                * (1.0 + 0.02 * rng.uniform(-1.0, 1.0, 3)))
                        for _ in range(count)])
    _, moments, axes = principal_axes(tensors)
    frames = paper_frames(moments, axes, np.full(count, 2), np.ones(count, dtype=np.bool_))
    floats, kappa = pt.body_constants_many(frames.moments)
    arguments = (floats[:, 2], kappa, floats[:, 1], floats[:, 3].astype(np.int64), 2, 2)
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        _, assigned_one, values_one = structure.fill_many(*arguments)
    finally:
        numba.set_num_threads(threads)
    _, assigned, values = structure.fill_many(*arguments)
    np.testing.assert_array_equal(assigned, assigned_one)
    for a, b in zip(values, values_one, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_bad_body_raises_the_single_body_error() -> None:
    tensors = np.array([np.diag([1.0, 2.0, 2.5]), np.diag([1.0, 1.0, 3.0])])
    with pytest.raises(InertiaError, match="triangle inequality"):
        principal_axes(tensors)
    with pytest.raises(InertiaError, match="symmetric"):
        principal_axes(np.array([[[1.0, 0.5, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.5]]]))
