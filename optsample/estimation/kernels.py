"""The compiled kernels of the estimation layer: a plume model's value and Jacobian at many
samples, and its least-squares terms summed over blocks of samples.

The terms of one sample, with ``d = [q; y; 1 / sigma]``, scaled parameters ``z``, scale ``s`` and
``r = (y - C(q, z s)) / sigma``, are ``[0.5 r^2; vec((dr/dz)^T (dr/dz)); (dr/dz)^T r;
(C / sigma)^2]`` (cost, Gauss–Newton Hessian, gradient, signal). Every kernel is built once per
model (:func:`optsample.memo.per_object`) and compiled with :func:`optsample.jitcache.jit_or_vm`.
How blocks, unrolling and buffers are chosen: docs/estimation.md.
"""

from __future__ import annotations

import math
import threading

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.jitcache import jit_or_vm
from optsample.memo import per_object

__all__ = ["BLOCK", "UNROLL_MAX_INSTRUCTIONS", "block_sum", "one_sample", "sample_terms",
           "mapped_terms", "BoundTerms", "fim_sum", "ValueJacobian"]

#: Samples per compiled block: the compiled function loops over them in C (docs/estimation.md).
BLOCK = 32

#: Largest written-out block expression, in instructions (beyond it the C compiles too slowly
#: and the block maps the one-sample function).
UNROLL_MAX_INSTRUCTIONS = 12000


def block_sum(one: ca.Function, block: int) -> tuple[list, list]:
    """``(args, outs)`` of ``(d, *rest) -> sum over the block's columns i of one(d[:, i], *rest)``,
    ``d`` of ``one.size1_in(0)`` rows and ``block`` columns, the sum taken in column order.

    Written out one sample after the other as one SX expression, with the subexpressions of
    ``rest`` alone computed once (``casadi.cse``), when that stays at most
    ``UNROLL_MAX_INSTRUCTIONS`` (the same operations as a map of ``one``, so the same numbers);
    a larger expression is CasADi's map of ``one``."""
    rest = range(1, one.n_in())
    if one.n_instructions() * block <= UNROLL_MAX_INSTRUCTIONS:
        d = ca.SX.sym(one.name_in(0), one.size1_in(0), block)
        fixed = [ca.SX.sym(one.name_in(i), one.sparsity_in(i)) for i in rest]
        summed = None
        for i in range(block):
            term = one(d[:, i], *fixed)
            summed = term if summed is None else summed + term
        return [d, *fixed], [ca.cse(summed)]
    d = ca.MX.sym(one.name_in(0), one.size1_in(0), block)
    fixed = [ca.MX.sym(one.name_in(i), one.sparsity_in(i)) for i in rest]
    mapped = one.map(f"{one.name()}_map", "serial", block, list(rest), [0])(d, *fixed)
    return [d, *fixed], [mapped]


@per_object
def one_sample(model) -> ca.Function:
    """The one-sample function of the fit, ``terms(d, z, s, wind)``: the stacked terms of the
    module notes. The product ``g_i g_j`` is formed once for ``i >= j`` and used for both
    ``(i, j)`` and ``(j, i)``: floating-point multiplication is commutative, so the entries equal
    those of ``g g^T`` formed in full, with 21 fewer multiplications for 7 parameters (which
    keeps the 2-D impulse models' block under :data:`UNROLL_MAX_INSTRUCTIONS`, so it is written
    out)."""
    p = model.n_params
    d = ca.SX.sym("d", model.q_dim + 2)
    z = ca.SX.sym("z", p)
    s = ca.SX.sym("s", p)
    wind = ca.SX.sym("wind", model.wind_dim)
    c, dc = model.jacobian_function(d[:model.q_dim], z * s, wind)
    y, sw = d[model.q_dim], d[model.q_dim + 1]
    r = sw * (y - c)
    g = -sw * dc.T * s  # dr/dz, (p, 1)
    ggt = ca.mtimes(g, g.T)  # (i, j): g_i g_j; the lower triangle's nodes serve both halves
    jtj = ca.vertcat(*[ggt[max(i, j), min(i, j)] for j in range(p) for i in range(p)])
    # one stacked output [0.5 r^2; vec(J^T J); J^T r; signal]: one conversion per call
    terms = ca.vertcat(0.5 * r**2, jtj, g * r, (sw * c) ** 2)
    return ca.Function("nls_sample_terms", [d, z, s, wind], [terms], ["d", "z", "s", "wind"],
                       ["terms"])


@per_object
def sample_terms(model, jit: bool | None) -> tuple[ca.Function, bool, int]:
    """Least-squares terms summed over a block of samples: ``(d, z, s, wind) -> sum over the
    block's samples of the terms`` with ``d`` of shape ``(q_dim + 2, block)``, the block
    :func:`block_sum` of :func:`one_sample`, JIT-compiled.

    Returns ``(function, compiled, block)``: compiled, ``block = BLOCK`` samples; on CasADi's
    virtual machine (``jit=False`` or no working compiler), the one-sample function itself, one
    sample per block."""
    one = one_sample(model)
    if jit is False:
        return one, False, 1
    args, outs = block_sum(one, BLOCK)
    fn, compiled = jit_or_vm("nls_block_terms", args, outs, ["d", "z", "s", "wind"], ["terms"], jit)
    return (fn, True, BLOCK) if compiled else (one, False, 1)


@per_object
def _mapped(model, jit: bool | None, nb: int) -> ca.Function:
    terms, _compiled, block = sample_terms(model, jit)
    return terms.map(f"nls_terms_{nb * block}", "serial", nb, [1, 2, 3], [0])


def mapped_terms(model, jit: bool | None, n: int) -> tuple[ca.Function, int]:
    """The block terms mapped over ``nb`` blocks and summed (one call per iterate), capacity
    ``cap = nb * block >= n``, with ``nb`` the next of ``round(2^(k/4))`` above the blocks needed:
    a mission whose sample count grows builds a new map (no compilation) only every ~19% growth,
    and padding (zero weight) wastes at most that, or one block. Returns ``(terms, cap)``."""
    block = sample_terms(model, jit)[2]
    need = max(1, -(-n // block))
    k = max(0, math.ceil(4 * math.log2(need) - 1e-9))
    nb = max(need, round(2 ** (k / 4)))
    return _mapped(model, jit, nb), nb * block


def _bind(fn: ca.Function, arrays: list[np.ndarray], out: np.ndarray):
    """``(buffer, evaluate)`` of ``fn`` reading ``arrays`` and writing ``out`` (the caller keeps
    them alive: the buffer points into their memory)."""
    buf, evaluate = fn.buffer()
    for i, a in enumerate(arrays):
        buf.set_arg(i, memoryview(a))
    buf.set_res(0, memoryview(out))
    return buf, evaluate


class BoundTerms:
    """The summed least-squares terms of fixed samples as a function of ``z``: :func:`mapped_terms`
    bound to numpy memory once (samples, scale, wind; padding rows of weight 0).

    Parameters
    ----------
    model : PlumeModel
    q : (n, q_dim) samples; y : (n,) readings; sw : (n,) ``1 / sigma`` (0 leaves a sample out).
    s : (p,) parameter scale; wind : (wind_dim,) m/s; jit : as for :func:`sample_terms`.
    """

    __slots__ = ("_arrays", "_buf", "_eval", "_z", "_out")

    def __init__(self, model, q, y, sw, s, wind, jit: bool | None) -> None:
        n = y.size
        fn, cap = mapped_terms(model, jit, n)
        dmat = np.vstack([np.ascontiguousarray(q.T), y.reshape(1, -1), sw.reshape(1, -1)])
        if cap > n:  # padding: copies of the first sample with zero weight (contribute 0)
            pad = np.repeat(dmat[:, :1], cap - n, axis=1)
            pad[-2:, :] = 0.0
            dmat = np.hstack([dmat, pad])
        # CasADi reads column-major dense memory of exactly nnz doubles per argument
        arrays = [np.array(a, dtype=float, order="F").ravel(order="F")
                  for a in (dmat, np.zeros(s.size), s, wind)]
        for i, a in enumerate(arrays):
            if a.size != fn.nnz_in(i):
                raise RuntimeError(f"input {fn.name_in(i)} has {a.size} entries, expected "
                                   f"{fn.nnz_in(i)}")
        self._out = np.zeros(fn.nnz_out(0))
        self._buf, self._eval = _bind(fn, arrays, self._out)
        self._arrays = arrays
        self._z = arrays[1]

    def evaluate(self, z) -> np.ndarray:
        """The stacked terms ``[cost; vec(J^T J); J^T r; signal]`` at ``z`` (a fresh array)."""
        self._z[:] = z
        self._eval()
        if self._buf.ret():
            raise RuntimeError("evaluation of the least-squares terms failed")
        return self._out.copy()


@per_object
def _fim_slot(model, thread: int):
    """One thread's buffer of :func:`sample_terms` bound to one block of samples and the
    parameter vectors (a buffer costs ~20 us to make, a mission's step needs one call)."""
    fn, _compiled, B = sample_terms(model, None)
    p = model.n_params
    block = np.zeros((B, model.q_dim + 2))
    z, s, wind = np.zeros(p), np.ones(p), np.zeros(model.wind_dim)
    out = np.zeros(fn.nnz_out(0))
    buf, evaluate = _bind(fn, [block, z, s, wind], out)
    return buf, evaluate, block, z, wind, out, B, s  # the buffer reads these: keep them alive


def fim_sum(model, q: np.ndarray, theta: np.ndarray, sqrt_w: np.ndarray,
            wind: np.ndarray) -> np.ndarray:
    """``sum_i w_i dC_i dC_i^T`` (p, p), not symmetrised, from :func:`sample_terms` at scale 1
    (``z = theta``), block by block (rows ``[q_i, y_i = 0, 1 / sigma_i]``, padding rows of
    weight 0) through one reused buffer per thread.

    Parameters
    ----------
    q : (n, q_dim) float array, n >= 1; theta : (p,) checked; sqrt_w : (n,) ``1 / sigma_i``;
    wind : (wind_dim,) checked, m/s.
    """
    buf, evaluate, block, z, wv, out, B, _s = _fim_slot(model, threading.get_ident())
    n, qd = q.shape
    if qd != model.q_dim:
        raise ConfigError(f"q must have {model.q_dim} columns, got {qd}")
    p = model.n_params
    z[:] = theta
    wv[:] = wind
    total = None
    for j0 in range(0, n, B):
        m = min(B, n - j0)
        block[:m, :qd] = q[j0:j0 + m]
        block[:m, qd] = 0.0
        block[:m, qd + 1] = sqrt_w[j0:j0 + m]
        if m < B:
            block[m:, :qd] = q[j0]
            block[m:, qd:] = 0.0
        evaluate()
        if buf.ret():
            raise RuntimeError("evaluation of the Fisher information terms failed")
        total = out.copy() if total is None else total + out
    return total[1:1 + p * p].reshape(p, p)


@per_object
def _vj_block(model) -> tuple[ca.Function, int]:
    """``(q (q_dim, block), theta, wind) -> [C; dC/dtheta] (1 + p, block)``: the model's
    per-sample function compiled for a block of samples (one sample on the virtual machine)."""
    p = model.n_params
    q = ca.SX.sym("q", model.q_dim)
    th = ca.SX.sym("theta", p)
    w = ca.SX.sym("wind", model.wind_dim)
    c, dc = model.jacobian_function(q, th, w)
    one = ca.Function("lag_vj_one", [q, th, w], [ca.vertcat(c, ca.vec(dc))],
                      ["q", "theta", "wind"], ["cj"])
    qb = ca.MX.sym("q", model.q_dim, BLOCK)
    tb, wb = ca.MX.sym("theta", p), ca.MX.sym("wind", model.wind_dim)
    mapped = one.map("lag_vj_map", "serial", BLOCK, [1, 2], [])(qb, tb, wb)
    fn, compiled = jit_or_vm("lag_vj_block", [qb, tb, wb], [mapped], ["q", "theta", "wind"],
                             ["cj"], None)
    return (fn, BLOCK) if compiled else (one, 1)


@per_object
def _vj_function(model, nb: int) -> ca.Function:
    """:func:`_vj_block` mapped over ``nb`` blocks."""
    fn, block = _vj_block(model)
    return fn.map(f"lag_vj_{nb * block}", "serial", nb, [1, 2], [])


class ValueJacobian:
    """The model's concentration (N,) and exact sensitivities (N, p) at fixed samples ``q``
    (N, q_dim), for any ``theta``: the numbers of :meth:`PlumeModel.value_and_jacobian` from a
    compiled function bound to numpy memory once (the lag-aware fit evaluates every sample of the
    sequence at every iterate; one C call per evaluation, no conversion)."""

    def __init__(self, model, q, wind=None) -> None:
        q = np.asarray(q, dtype=float)
        self.n, self.p = q.shape[0], model.n_params
        want = 1 << max(5, int(math.ceil(math.log2(max(self.n, 1)))))  # a new map when N doubles
        block = _vj_block(model)[1]
        nb = -(-want // block)
        fn, cap = _vj_function(model, nb), nb * block
        qT = np.empty((q.shape[1], cap))
        qT[:, :self.n] = q.T
        qT[:, self.n:] = q[:1].T if self.n else 0.0
        self._arrays = [qT.ravel(order="F"), np.zeros(self.p),
                        np.array(model._wind_array(wind), dtype=float).ravel()]
        self._out = np.zeros(fn.nnz_out(0))
        self._buf, self._eval = _bind(fn, self._arrays, self._out)
        self._cap = cap

    def __call__(self, theta) -> tuple[np.ndarray, np.ndarray]:
        self._arrays[1][:] = theta
        self._eval()
        if self._buf.ret():
            raise RuntimeError("evaluation of the model's values and sensitivities failed")
        out = self._out.reshape(self._cap, 1 + self.p)[:self.n]  # column-major (1 + p, cap)
        return out[:, 0].copy(), out[:, 1:].copy()
