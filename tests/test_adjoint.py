"""Adjoint transport and source-receptor maps (optsample.world.adjoint) against forward runs."""

from __future__ import annotations

import numpy as np
import pytest
from _small_room import small_room

from optsample.errors import ConfigError
from optsample.world.adjoint import (
    SourceReceptor,
    TransientSourceReceptor,
    adjoint_transient,
    inflow_source,
    transport_matrix,
)
from optsample.world.transport import _Operator, inlet_inflow, transport

K = 0.05


@pytest.fixture(scope="module")
def room():
    """The small ventilated room of tests/_small_room.py: ``(grid, problem, flow)``."""
    return small_room()


def test_matrix_equals_the_transport_operator(room):
    """Oracle: second method. A c + b (the matrix and inflow term assembled from the transport's
    faces) equals the transport's face-by-face upwind evaluation (``_Operator.__call__``, which
    the TVD schemes also use) applied to random fields c, without and with a release on both
    inlets (rel. 1e-12)."""
    grid, problem, flow = room
    A = transport_matrix(grid, flow.u, flow.v, K)
    op = _Operator(grid, flow.u, flow.v, K, np.zeros_like(flow.u), np.zeros_like(flow.v), "upwind")
    iu, iv = inlet_inflow(problem, {"contaminated": 1.3, "A": 0.7})
    op_in = _Operator(grid, flow.u, flow.v, K, iu, iv, "upwind")
    b = inflow_source(problem, flow, K, {"contaminated": 1.3, "A": 0.7})
    assert np.abs(b).max() > 0
    rng = np.random.default_rng(0)
    for _ in range(3):
        c = rng.random(grid.shape) * ~grid.blocked
        ref = op(c).ravel()
        np.testing.assert_allclose(A @ c.ravel(), ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        ref = op_in(c).ravel()
        np.testing.assert_allclose(A @ c.ravel() + b, ref, rtol=1e-12,
                                   atol=1e-12 * np.abs(ref).max())


def test_transient_adjoint_matches_forward_runs(room):
    """Oracle: forward transport (upwind, the same steps) from a unit initial concentration in
    each of four source cells; the adjoint run's sensitivity at two receptors agrees with the
    forward runs' receptor values to 1e-14 relative to the largest (round-off: the forward runs
    step with the matrix whose transpose the adjoint runs, over the same steps)."""
    grid, _, flow = room
    T = 30.0
    receptors = np.array([[2, 12], [6, 3]])
    S = adjoint_transient(grid, flow.u, flow.v, K, T, receptors)
    for src in ([1, 1], [5, 2], [2, 9], [6, 14]):
        c0 = np.zeros(grid.shape)
        c0[src[0], src[1]] = 1.0
        fwd = transport(grid, flow.u, flow.v, K, [T], c0=c0, limiter="upwind").c[-1]
        got = S[:, src[0], src[1]]
        ref = fwd[receptors[:, 0], receptors[:, 1]]
        assert np.abs(ref).max() > 1e-8  # the receptors see these sources
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14 * max(np.abs(S).max(), 1e-300))


def test_steady_source_receptor_is_a_fixed_point_of_forward_transport(room):
    """Oracle: forward transport. For a constant release of 2 on each inlet, the field the steady
    adjoint rows predict at every fluid cell (one row per cell) is a fixed point of the forward
    transport run (upwind, same release): 50 s of transport from it change no cell by more than
    1e-9 of the field's maximum (round-off accumulated over ~350 steps); a run from zero is
    still approaching it (it is not trivially stationary)."""
    grid, problem, flow = room
    openings = {k: inflow_source(problem, flow, K, {k: 1.0}) for k in ("contaminated", "A")}
    sr = SourceReceptor(grid, flow.u, flow.v, K, openings)
    ny, nx = grid.shape
    cells = np.column_stack(np.divmod(sr.fluid, nx))
    rows = np.array([sr.row(c) for c in cells])  # (n_fluid, n_sources)
    for j, name in enumerate(openings):
        c_ss = np.zeros(grid.shape)
        c_ss[cells[:, 0], cells[:, 1]] = 2.0 * rows[:, sr.fluid.size + j]
        iu, iv = inlet_inflow(problem, {name: 2.0})
        res = transport(grid, flow.u, flow.v, K, [50.0], c0=c_ss, inflow_u=iu, inflow_v=iv,
                        limiter="upwind")
        assert c_ss.max() > 0.1
        assert np.abs(res.c[-1] - c_ss).max() < 1e-9 * c_ss.max()
        cold = transport(grid, flow.u, flow.v, K, [50.0], inflow_u=iu, inflow_v=iv, limiter="upwind")
        assert np.abs(cold.c[-1] - c_ss).max() > 1e-3 * c_ss.max()


def test_point_source_row_matches_direct_steady_solve(room):
    """Oracle: second method. The adjoint row G[r, s] = -(A^-T e_r)_s / h^2 against a direct
    steady solve A c = -e_s / h^2 for three source cells (rel. 1e-10)."""
    grid, _, flow = room
    sr = SourceReceptor(grid, flow.u, flow.v, K)
    A = transport_matrix(grid, flow.u, flow.v, K)
    Af = A[sr.fluid][:, sr.fluid].toarray()
    h2 = grid.spacing ** 2
    for s in (0, 20, 70):
        e = np.zeros(sr.fluid.size)
        e[s] = 1.0
        c = np.linalg.solve(Af, -e / h2)
        for cell in ((2, 12), (6, 3)):
            k = np.searchsorted(sr.fluid, cell[0] * grid.shape[1] + cell[1])
            assert sr.row(cell)[s] == pytest.approx(c[k], rel=1e-10)


def test_transient_source_receptor_matches_forward_release(room):
    """Oracle: forward transport (upwind) of a release of 1.5 on each inlet switched on at t = 0,
    output every 10 s: the backward runs' sensitivities times 1.5 equal the receptor values at each
    output time to 1e-6 of the largest (the same steps; the tables are float32), and a reading between two
    snapshots is their linear interpolation."""
    grid, problem, flow = room
    openings = {k: inflow_source(problem, flow, K, {k: 1.0}) for k in ("contaminated", "A")}
    tsr = TransientSourceReceptor(grid, flow.u, flow.v, K, snapshot_dt=10.0, t_max=60.0,
                                  openings=openings)
    cells = np.array([[2, 12], [6, 3], [1, 5]])
    times = 10.0 * np.arange(1, 7)
    for j, name in enumerate(openings):
        iu, iv = inlet_inflow(problem, {name: 1.5})
        fwd = transport(grid, flow.u, flow.v, K, times, inflow_u=iu, inflow_v=iv, limiter="upwind")
        for cell in cells:
            got = np.array([1.5 * tsr.rows([cell], [t])[0, tsr.cells.size + j] for t in times])
            ref = fwd.c[:, cell[0], cell[1]]
            assert np.abs(ref).max() > 1e-4
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    tab = tsr.table(cells[0])
    np.testing.assert_allclose(tsr.rows([cells[0]], [25.0])[0], 0.5 * (tab[2] + tab[3]), rtol=1e-6)
    # prefetching neighbours computes the same columns (batched backward runs)
    pre = TransientSourceReceptor(grid, flow.u, flow.v, K, snapshot_dt=10.0, t_max=60.0,
                                  openings=openings, prefetch=2)
    np.testing.assert_allclose(pre.rows(cells, times[:3]), tsr.rows(cells, times[:3]), rtol=1e-6,
                               atol=1e-9)
    assert len(pre._cache) > len(cells)


def test_bad_input(room):
    """Bad input: ConfigErrors naming the argument."""
    grid, _, flow = room
    with pytest.raises(ConfigError, match="t_end"):
        adjoint_transient(grid, flow.u, flow.v, K, -1.0, [[0, 0]])
    sr = SourceReceptor(grid, flow.u, flow.v, K)
    with pytest.raises(ConfigError, match="not a fluid cell"):
        sr.row((4, 7))
