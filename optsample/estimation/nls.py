"""Nonlinear least-squares fits of a plume model to samples, eq. (6.1).

The cost is ``0.5 sum_i ((y_i - C(Q_i, theta)) / sigma_i)^2`` plus, with a :class:`Prior`,
``0.5 (theta - m)^T P (theta - m)``. Its minimiser is the maximum-likelihood (or MAP) estimate
under independent Gaussian noise, and the inverse Fisher information (6.2) at the minimiser is its
Cramér–Rao covariance (6.3).

Methods
-------
``"gauss-newton"``
    Gauss–Newton with the exact (AD) Jacobian and ``J^T J`` as the Hessian, globalised by a trust
    region in the scaled parameters (the step minimises the linearised cost within a radius,
    from an SVD of J; the radius follows the ratio of actual to predicted decrease). A plain
    line search diverges from the Table 7.1 start 20% off (measured: D grows without bound).
``"levenberg-marquardt"``
    The same linearisation with Levenberg damping ``lambda I`` in the scaled parameters,
    ``lambda`` updated by Nielsen's gain-ratio rule.

Every trial point is projected into the box bounds and rejected when the dispersion tensor is not
positive definite, so every iterate is admissible.
``"ipopt"``
    CasADi ``nlpsol`` with IPOPT, box bounds and the positive-definiteness of D as constraints,
    with the Gauss–Newton Hessian (``hessian="gauss-newton"``, default) or the exact Hessian of
    the Lagrangian (``hessian="exact"``). Silent. Positive diagonal entries of D are bounds
    (IPOPT keeps bounds, not general constraints, feasible at every iterate), the leading minors
    constraints; only ``Solve_Succeeded`` counts as success (``Solved_To_Acceptable_Level`` is an
    unconverged stop, the rule of :mod:`optsample.solver_status`). Less robust than the trust-region
    methods from a poor start: on the 3-D model with the Gauss–Newton Hessian it was seen to
    wander off (it then reports failure).

All work in scaled parameters ``z = theta / s`` (:func:`parameter_scale` of the start, or the
``scale`` given), so ``C0 ~ 1e6`` beside ``D ~ 0.07`` does not ruin the conditioning.

Graphs are built once per :class:`Estimator`: the residual/Jacobian function when it is made (the
summed per-sample terms JIT-compiled to C once per model and process, as a loop over blocks of
32 samples, and evaluated through a ``FunctionBuffer`` bound to numpy memory; beside it the cost
alone, for the trial points after a rejected one, docs/performance.md), an IPOPT solver
once per capacity (samples are padded with zero weight to the next power of two, so a
mission that adds samples every few steps rebuilds it only ``log2(n)`` times).
"""

from __future__ import annotations

import math
import warnings
import weakref
from collections import OrderedDict
from collections.abc import Mapping

import casadi as ca
import numpy as np

from optsample.errors import ConfigError, DataError
from optsample.estimation.fisher import crlb, noise_weights, parameter_scale
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate
from optsample.fastpath import fast
from optsample.jitcache import jit_or_vm as _jit_or_vm
from optsample.solver_status import converged as solve_converged

__all__ = ["METHODS", "Estimator", "fit", "t0_upper_bound"]

METHODS = ("gauss-newton", "levenberg-marquardt", "ipopt")
_HESSIANS = ("gauss-newton", "exact")
#: Trial points after a rejected trial are evaluated with the cost-only kernel first
#: (:meth:`Estimator._cheap_trial`); False: a fused evaluation at every trial (the tests' second
#: method). A trial after an accepted one keeps the fused call: most are accepted and then need
#: ``J^T J`` anyway (docs/performance.md).
_CHEAP_TRIALS = True
#: Relative margin kept from the open boundary of the positive-definite cone (ipopt constraints).
_PD_MARGIN = 1e-8


def t0_upper_bound(q: np.ndarray, y: np.ndarray, noise_std, *, threshold: float = 5.0,
                   margin: float = 1e-3) -> float:
    """Latest admissible release time: just before the first sample that sees the plume.

    A sample "sees the plume" when ``y > threshold * noise_std`` (5 sigma by default: a false
    alarm has probability 3e-7 per sample, so noise alone practically never moves the bound).
    Nothing can have been measured before the release, so ``t0 <= t_seen - margin``.

    Parameters
    ----------
    q : (n, q_dim) array, last column the time (s)
    y : (n,) array
    noise_std : float or (n,) array
    threshold : float
        In units of ``noise_std``.
    margin : float
        Seconds kept between the bound and the first detection.

    Returns
    -------
    float
        ``inf`` when no sample sees the plume.
    """
    sig = np.broadcast_to(np.asarray(noise_std, dtype=float), np.shape(y))
    seen = y > threshold * sig
    if not np.any(seen):
        return math.inf
    return float(np.min(q[seen, -1]) - margin)


def _parse_bounds(model, bounds) -> tuple[np.ndarray, np.ndarray]:
    p = model.n_params
    lo = np.full(p, -np.inf)
    hi = np.full(p, np.inf)
    if bounds is None:
        return lo, hi
    if isinstance(bounds, Mapping):
        for key, val in bounds.items():
            if key not in model.param_names:
                raise ConfigError(f"bounds has unknown parameter {key!r}; expected names "
                                  f"{list(model.param_names)}")
            try:
                a, b = (float(v) for v in val)
            except (TypeError, ValueError):
                raise ConfigError(f"bounds[{key!r}] must be a (low, high) pair, got {val!r}") from None
            i = model.param_names.index(key)
            lo[i], hi[i] = a, b
    else:
        try:
            a, b = bounds
        except (TypeError, ValueError):
            raise ConfigError("bounds must be a (lower, upper) pair of (p,) arrays or a dict "
                              "{name: (low, high)}") from None
        lo = np.broadcast_to(np.asarray(a, dtype=float), (p,)).copy()
        hi = np.broadcast_to(np.asarray(b, dtype=float), (p,)).copy()
    bad = ~(lo < hi) | np.isnan(lo) | np.isnan(hi)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ConfigError(f"bounds for {model.param_names[i]} must satisfy low < high, got "
                          f"({lo[i]}, {hi[i]})")
    return lo, hi


#: Parameters that must be positive; IPOPT keeps them strictly inside their bounds at every
#: iterate (it does not do that for general constraints g), so they are bounds, not constraints.
_POSITIVE = ("Dxx", "Dyy", "Dzz", "K")


def _pd_constraints(names, th):
    """Symbolic constraints g(theta) >= 0 that keep D positive definite (with the diagonal
    entries > 0 as bounds, see _POSITIVE), and their degree in D (for the margin's scale)."""
    g, gscale = [], []
    idx = {k: i for i, k in enumerate(names)}
    if {"Dxx", "Dyy", "Dzz", "Dxy", "Dxz", "Dyz"} <= idx.keys():
        D = ca.vertcat(ca.horzcat(th[idx["Dxx"]], th[idx["Dxy"]], th[idx["Dxz"]]),
                       ca.horzcat(th[idx["Dxy"]], th[idx["Dyy"]], th[idx["Dyz"]]),
                       ca.horzcat(th[idx["Dxz"]], th[idx["Dyz"]], th[idx["Dzz"]]))
        g += [D[0, 0] * D[1, 1] - D[0, 1] ** 2, ca.det(D)]  # leading minors 2 and 3
        gscale += [2, 3]
    elif {"Dxx", "Dyy", "Dxy"} <= idx.keys():
        dxx, dyy, dxy = th[idx["Dxx"]], th[idx["Dyy"]], th[idx["Dxy"]]
        g += [dxx * dyy - dxy**2]
        gscale += [2]
    return g, gscale


def _tr_step(lam, V, g, delta):
    """Minimiser of the model ``g^T d + 0.5 d^T H d`` subject to ``||d|| <= delta``.

    ``H = V diag(lam) V^T`` (the Gauss–Newton ``J^T J``, prior included). ``d(mu) =
    -V diag(1 / (lam + mu)) V^T g``; ``mu = 0`` (the minimum-norm Gauss–Newton step, directions
    with ``lam <= 1e-13 lam_max`` left out) when that fits, otherwise ``mu > 0`` from
    ``||d(mu)|| = delta`` by bisection on ``log(mu)`` (Moré's trust-region subproblem).
    """
    vg = V.T @ g
    lam_max = float(lam[-1]) if lam.size else 0.0
    ok = lam > 1e-13 * max(lam_max, 0.0)
    d = -V @ np.where(ok, vg / np.where(ok, lam, 1.0), 0.0)
    if not math.isfinite(delta) or math.sqrt(d @ d) <= delta:
        return d
    # secular equation in the eigenbasis: phi(mu) = 1/||d(mu)|| - 1/delta is concave and
    # increasing, so Newton from the left (||d|| > delta) converges monotonically. Plain floats:
    # for p ~ 7 a numpy call per operation costs more than the arithmetic.
    lam_l = lam.tolist()
    lam_c = [max(v, 0.0) for v in lam_l]
    a2 = [v * v for v in vg.tolist()]
    mu = max(1e-300, -min(lam_l) if lam_l else 0.0)
    # directions without a gradient component add nothing (and 0 / den^2 is 0 / 0 where an
    # eigenvalue is exactly zero); along a zero eigenvalue with a component ||d(mu)|| overflows at
    # so small a mu, so Newton then starts at a floor relative to H's scale (left of the root)
    terms = [(a, lc) for a, lc in zip(a2, lam_c) if a > 0.0]
    if any((lc + mu) * (lc + mu) == 0.0 for _a, lc in terms):
        mu = max(mu, 1e-14 * max(lam_max, 1e-300))
    for _ in range(100):
        n2 = n3 = 0.0
        for a, lc in terms:
            den = lc + mu
            t = a / (den * den)
            n2 += t
            n3 += t / den
        nrm = math.sqrt(n2)
        if abs(nrm - delta) <= 1e-10 * delta:
            break
        mu_new = mu - (1.0 / nrm - 1.0 / delta) / (n3 / (nrm**3))
        if not mu_new > mu:
            break
        mu = mu_new
    return -V @ (vg / (np.asarray(lam_c) + mu))


#: Per-model compiled evaluation functions, shared by every Estimator of the same model.
_TERMS_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


#: Samples per compiled block: the JIT-compiled function loops over this many samples in C
#: (and sums their terms); CasADi's map then runs over the blocks. Compiling the loop, rather
#: than mapping the one-sample function in CasADi's virtual machine, halves the evaluation time
#: (measured on the 600-sample benchmark: 85 us against 195 us, optsample bench); padding wastes
#: at most one block.
_BLOCK = 32

#: A block's per-sample terms are written out one after the other (no per-sample call) when the
#: written-out expression has at most this many instructions; above it the generated C would
#: take too long to compile, and the block maps the one-sample function instead.
UNROLL_MAX_INSTRUCTIONS = 12000


def block_sum(one: ca.Function, block: int) -> tuple[list, list]:
    """``(args, outs)`` of ``(d, *rest) -> sum over the block's columns i of one(d[:, i], *rest)``,
    ``d`` of ``one.size1_in(0)`` rows and ``block`` columns, the sum taken in column order.

    Written out one sample after the other as one SX expression, with the subexpressions of
    ``rest`` alone computed once (``casadi.cse``), when that stays at most
    ``UNROLL_MAX_INSTRUCTIONS``: the same operations as a map of ``one``, so the same numbers,
    about twice as fast compiled (docs/performance.md). A larger expression (its C would take
    minutes to compile) is CasADi's map of ``one``."""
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


def _one_sample(model, former: bool = False):
    """The one-sample functions of the fit, cached per model, built from one residual
    expression: ``(terms, cost)``, ``terms(d, z, s, wind) = [0.5 r^2; vec((dr/dz)^T (dr/dz));
    (dr/dz)^T r; (C / sigma)^2]`` and ``cost(d, z, s, wind) = 0.5 r^2`` with ``d = [q; y; 1 /
    sigma]`` and ``r = (y - C(q, z s)) / sigma``.

    The cost function's instructions are a subset of the terms' (the same SX nodes for ``C`` and
    ``r``; the Jacobian's nodes dropped), so both give the same ``0.5 r^2`` bit for bit. The
    product ``g_i g_j`` is formed once for ``i >= j`` and used for both ``(i, j)`` and ``(j, i)``:
    floating-point multiplication is commutative, so the entries equal those of ``g g^T``
    formed in full, with 21 fewer multiplications for 7 parameters (which keeps the 2-D impulse
    models' block under :data:`UNROLL_MAX_INSTRUCTIONS`, so it is written out).

    ``former=True``: the former construction (``vec(g g^T)`` with all ``p^2`` products, so the
    2-D models' block is a map of the one-sample function), kept for ``optsample bench`` and
    the tests; the same numbers."""
    key = "one-former" if former else "one"
    per_model = _TERMS_CACHE.setdefault(model, {})
    if key in per_model:
        return per_model[key]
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
    jtj = (ca.vec(ggt) if former else
           ca.vertcat(*[ggt[max(i, j), min(i, j)] for j in range(p) for i in range(p)]))
    cost = 0.5 * r**2
    # one stacked output [0.5 r^2; vec(J^T J); J^T r; signal]: one conversion per call
    terms = ca.vertcat(cost, jtj, g * r, (sw * c) ** 2)
    names_in = ["d", "z", "s", "wind"]
    out = (ca.Function("nls_sample_terms", [d, z, s, wind], [terms], names_in, ["terms"]),
           ca.Function("nls_sample_cost", [d, z, s, wind], [cost], names_in, ["cost"]))
    per_model[key] = out
    return out


def _compiled_blocks(model, which: int, name: str, jit, former: bool = False):
    """``(function, compiled, block)`` of :func:`_one_sample`'s function ``which`` summed over
    blocks of ``_BLOCK`` samples (:func:`block_sum`) and JIT-compiled, cached per model; on
    CasADi's virtual machine (``jit=False`` or no working compiler) the one-sample function
    itself, one sample per block. ``former``: see :func:`_one_sample`."""
    key = (name, "jit" if jit is not False else "vm", former)
    per_model = _TERMS_CACHE.setdefault(model, {})
    if key in per_model:
        return per_model[key]
    one = _one_sample(model, former)[which]
    fn, compiled, block = one, False, 1
    if jit is not False:
        args, outs = block_sum(one, _BLOCK)
        fn, compiled = _jit_or_vm(name, args, outs, [one.name_in(i) for i in range(one.n_in())],
                                  [one.name_out(0)], jit)
        if compiled:
            block = _BLOCK
        else:
            fn = one
    out = (fn, compiled, block)
    per_model[key] = out
    if key[1] == "jit" and not compiled:
        per_model[(name, "vm", former)] = out
    return out


def _sample_terms(model, jit, former: bool = False):
    """Least-squares terms summed over a block of samples, cached per model: ``(d, z, s,
    wind) -> sum over the block's samples of [0.5 r^2; vec((dr/dz)^T (dr/dz)); (dr/dz)^T r;
    (C / sigma)^2]`` with ``d = [q; y; 1 / sigma]`` of shape ``(q_dim + 2, block)``.

    Returns ``(function, compiled, block)``: compiled, ``block = _BLOCK`` samples; on CasADi's
    virtual machine (``jit=False`` or no working compiler), one sample per block. ``former``:
    the former construction of the same numbers (:func:`_one_sample`)."""
    return _compiled_blocks(model, 0, "nls_block_terms", jit, former)


def _sample_cost(model, jit):
    """The cost alone, ``(d, z, s, wind) -> sum over the block's samples of 0.5 r^2``: the first
    entry of :func:`_sample_terms` (the same number bit for bit: the same instructions for
    ``r``, the same block and order of summation), without the Jacobian, for the trial points
    of :meth:`Estimator._solve_gn`. Returns ``(function, compiled, block)`` as
    :func:`_sample_terms`."""
    return _compiled_blocks(model, 1, "nls_block_cost", jit)


def _accepts(ct: float, cost: float, pred: float, lm: bool) -> bool:
    """The step test of :meth:`Estimator._solve_gn`: a trial cost ``ct`` below ``cost`` with a
    positive predicted decrease ``pred`` (Levenberg–Marquardt), or with a gain ratio
    ``(cost - ct) / pred`` above 1e-4 (trust region)."""
    if not (ct < cost and pred > 0):
        return False
    return lm or (cost - ct) / pred > 1e-4


class _EvalContext:
    """One fit's evaluation of the summed per-sample terms at ``z``, through a CasADi
    ``FunctionBuffer``: the constant inputs (samples, scale, wind) and the output are bound to
    numpy memory once, so an evaluation is one C call with no DM conversion (a ``Function`` call
    with DM arguments costs about 0.1 ms of Python/SWIG overhead, as much as the 600-sample
    evaluation itself). ``cost_fn`` (optional): the cost alone over the same blocks
    (:func:`_sample_cost`), bound to the same input memory. ``Pz``: the prior's information in
    scaled parameters, ``mz``: its mean in scaled parameters, ``None`` without a prior."""

    __slots__ = ("Pz", "mz", "_arrays", "_buf", "_eval", "_z", "_out", "_cbuf", "_ceval", "_cout")

    def __init__(self, fn, dmat, s, wind, Pz, mz, cost_fn=None):
        p = s.size
        # CasADi reads column-major dense memory of exactly nnz doubles per argument
        # (flattened column-major; the flat arrays themselves are bound and kept alive)
        arrays = [np.array(a, dtype=float, order="F").ravel(order="F")
                  for a in (dmat, np.zeros(p), s, wind)]
        for i, a in enumerate(arrays):
            if a.size != fn.nnz_in(i):
                raise RuntimeError(f"input {fn.name_in(i)} has {a.size} entries, expected "
                                   f"{fn.nnz_in(i)}")
        self._out = np.zeros(fn.nnz_out(0))
        self._buf, self._eval = fn.buffer()
        for i, a in enumerate(arrays):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self._out))
        self._cbuf = self._ceval = self._cout = None
        if cost_fn is not None:
            self._cout = np.zeros(1)
            self._cbuf, self._ceval = cost_fn.buffer()
            for i, a in enumerate(arrays):
                self._cbuf.set_arg(i, memoryview(a))
            self._cbuf.set_res(0, memoryview(self._cout))
        self._arrays = arrays  # the buffers point into these: keep them alive
        self._z = arrays[1]
        self.Pz = Pz
        self.mz = mz

    @property
    def has_cost(self) -> bool:
        """Whether :meth:`cost` is available (a compiled cost-only function was given)."""
        return self._cbuf is not None

    def evaluate(self, z) -> np.ndarray:
        """The stacked terms ``[cost; vec(J^T J); J^T r; signal]`` at ``z`` (a fresh array)."""
        self._z[:] = z
        self._eval()
        if self._buf.ret():
            raise RuntimeError("evaluation of the least-squares terms failed")
        return self._out.copy()

    def cost(self, z) -> float:
        """The data cost ``0.5 sum r^2`` at ``z``: the first entry of :meth:`evaluate`, bit for
        bit, several times cheaper (no Jacobian)."""
        self._z[:] = z
        self._ceval()
        if self._cbuf.ret():
            raise RuntimeError("evaluation of the least-squares cost failed")
        return float(self._cout[0])


class Estimator:
    """A reusable nonlinear least-squares estimator; its CasADi graphs are built once.

    Parameters
    ----------
    model : PlumeModel
    wind : (wind_dim,) array, optional
        Known constant wind (m/s); zero when omitted.
    noise_std : float or (n,) array
        Measurement noise standard deviation; an array must match the samples of every fit.
    method : {"gauss-newton", "levenberg-marquardt", "ipopt"}
    bounds : ((p,), (p,)) pair or dict {name: (low, high)}, optional
        Box bounds in parameter units. Positive definiteness of D and ``t0`` before the first
        sample that sees the plume (:func:`t0_upper_bound`) are always enforced on top.
    prior : Prior, optional
    max_iter : int
    tol : float
        Relative change of the cost below which the iteration stops (with a small step).
    scale : (p,) array, optional
        Parameter scale; by default :func:`parameter_scale` of each fit's start.
    hessian : {"gauss-newton", "exact"}
        IPOPT's Hessian (ignored by the other methods).
    plume_threshold : float
        Detection threshold (in noise stds) for the ``t0`` bound; ``None`` disables that bound.
    ipopt_options : dict, optional
        Extra IPOPT options (``{"tol": 1e-12}``); output is silenced regardless.
    jit : bool, optional
        Compile the per-sample residual/Jacobian terms to C (CasADi JIT with the system's C
        compiler; about 3x faster than CasADi's virtual machine). ``None`` (default): try, and
        fall back to the virtual machine when no compiler works; ``False``: never. Compiled once
        per model and process, shared by all estimators. ``compiled`` says which one is used.
    """

    def __init__(self, model, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
                 prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
                 hessian: str = "gauss-newton", plume_threshold: float | None = 5.0,
                 ipopt_options: Mapping | None = None, jit: bool | None = None) -> None:
        if method not in METHODS:
            raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
        if hessian not in _HESSIANS:
            raise ConfigError(f"hessian must be one of {list(_HESSIANS)}, got {hessian!r}")
        if not (isinstance(max_iter, int | np.integer) and max_iter >= 1):
            raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        if not (np.isfinite(tol) and tol > 0):
            raise ConfigError(f"tol must be > 0, got {tol!r}")
        self.model = model
        self.method = method
        self.hessian = hessian
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.plume_threshold = plume_threshold
        self.wind = model._wind_array(wind)
        sig = np.asarray(noise_std, dtype=float)
        noise_weights(sig, sig.size if sig.ndim else 1)  # validates > 0, finite
        self.noise_std = sig
        self.lower, self.upper = _parse_bounds(model, bounds)
        p = model.n_params
        if prior is not None and not isinstance(prior, Prior):
            raise ConfigError(f"prior must be an optsample.estimation.Prior, got {type(prior).__name__}")
        if prior is not None and prior.n_params != p:
            raise ConfigError(f"prior must have {p} parameters, got {prior.n_params}")
        self.prior = prior
        self._prior_info = np.zeros((p, p)) if prior is None else np.array(prior.information)
        self._prior_mean = np.zeros(p) if prior is None else np.array(prior.mean)
        self.scale = None if scale is None else self._check_scale(scale)
        self.ipopt_options = dict(ipopt_options or {})
        self.jit = jit
        self._build()
        self._ipopt_cache: dict[int, ca.Function] = {}

    # ----------------------------------------------------------------- graphs
    def _check_scale(self, scale) -> np.ndarray:
        s = np.asarray(scale, dtype=float).reshape(-1)
        if s.size != self.model.n_params or not np.all(np.isfinite(s) & (s > 0)):
            raise ConfigError(f"scale must be {self.model.n_params} positive finite numbers, "
                              f"got {np.asarray(scale).tolist()}")
        return s

    def _build(self) -> None:
        m = self.model
        p = m.n_params
        q = ca.SX.sym("q", m.q_dim)
        z = ca.SX.sym("z", p)
        s = ca.SX.sym("s", p)
        wind = ca.SX.sym("wind", m.wind_dim)
        y = ca.SX.sym("y")
        sw = ca.SX.sym("sw")  # 1 / sigma
        c = m.function(q, z * s, wind)
        self._res = ca.Function("nls_residual", [q, z, s, wind, y, sw], [sw * (y - c)],
                                ["q", "z", "s", "wind", "y", "sw"], ["r"])
        self._terms, self.compiled, self._block = _sample_terms(m, self.jit)
        # the cost alone for the trial points, only beside compiled terms of the same block
        # (the same summation order; on the virtual machine a trial keeps the fused call)
        self._cost = None
        if self.compiled:
            cost, cost_compiled, cost_block = _sample_cost(m, self.jit)
            if cost_compiled and cost_block == self._block:
                self._cost = cost
        names = m.param_names
        d2 = ("Dxx", "Dyy", "Dxy")
        self._d2 = (tuple(names.index(k) for k in d2)
                    if set(d2) <= set(names) and "Dzz" not in names else None)
        self._map_cache: OrderedDict[tuple[int, bool], tuple] = OrderedDict()

    def _mapped_terms(self, n: int, former: bool = False
                      ) -> tuple[ca.Function, ca.Function | None, int]:
        """The block terms mapped over ``nb`` blocks of ``self._block`` samples and summed (one
        call per iterate), capacity ``cap = nb * block >= n``, with ``nb`` the next of
        ``round(2^(k/4))`` above the blocks needed: a mission whose sample count grows builds
        a new map (no compilation) only every ~19% growth, and padding (zero weight) wastes at
        most that, or one block. Also the cost alone mapped the same way (None when it is not
        compiled, see :meth:`_build`). Returns ``(terms, cost, cap)``. ``former``: the former
        terms' construction and no cost-only function (:func:`_one_sample`; compiled terms
        only)."""
        B = self._block
        need = max(1, -(-n // B))
        k = max(0, math.ceil(4 * math.log2(need) - 1e-9))
        nb = max(need, round(2 ** (k / 4)))
        cap = nb * B
        fns = self._map_cache.get((cap, former))
        if fns is None:
            terms = _sample_terms(self.model, self.jit, former=True)[0] if former else self._terms
            cost = None if former else self._cost
            fns = (terms.map(f"nls_terms_{cap}", "serial", nb, [1, 2, 3], [0]),
                   None if cost is None else cost.map(f"nls_cost_{cap}", "serial", nb, [1, 2, 3], [0]))
            self._map_cache[(cap, former)] = fns
            if len(self._map_cache) > 64:
                self._map_cache.popitem(last=False)
        else:
            self._map_cache.move_to_end((cap, former))
        return fns[0], fns[1], cap

    def _ipopt_solver(self, n: int) -> tuple[ca.Function, int]:
        cap = 1 << max(0, int(math.ceil(math.log2(max(n, 1)))))
        if cap in self._ipopt_cache:
            return self._ipopt_cache[cap], cap
        m = self.model
        p = m.n_params
        z = ca.MX.sym("z", p)
        s = ca.MX.sym("s", p)
        Q = ca.MX.sym("q", m.q_dim, cap)
        Y = ca.MX.sym("y", 1, cap)
        SW = ca.MX.sym("sw", 1, cap)
        W = ca.MX.sym("wind", m.wind_dim)
        par = ca.vertcat(s, ca.vec(Q), Y.T, SW.T, W)
        res_map = self._res.map("nls_residual_map", "serial", cap, [1, 2, 3], [])  # share z, s, wind
        r = res_map(Q, z, s, W, Y, SW)
        th = z * s
        dm = th - self._prior_mean
        f_data = 0.5 * ca.sumsqr(r)
        f = f_data + 0.5 * ca.dot(dm, ca.mtimes(ca.DM(self._prior_info), dm))
        gl, gscale = _pd_constraints(m.param_names, th)
        g = ca.vertcat(*gl) if gl else ca.MX(0, 1)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.tol": 1e-12, "ipopt.max_iter": self.max_iter * 10,
                "ipopt.mu_strategy": "adaptive",  # monotone mu wanders on the 3-D model
                "error_on_fail": False,
                # a trial point outside the positive-definite cone evaluates to NaN; IPOPT then
                # cuts its step, which is the intended behaviour, so no warning for it
                "show_eval_warnings": False}
        for key, val in self.ipopt_options.items():
            opts[key if "." in key or key in ("print_time",) else "ipopt." + key] = val
        if self.hessian == "gauss-newton":
            lam_f = ca.MX.sym("lam_f")
            lam_g = ca.MX.sym("lam_g", g.shape[0])
            Jr = ca.jacobian(r, z)
            sps = ca.DM(self._prior_info) * ca.mtimes(s, s.T)
            H = lam_f * (ca.mtimes(Jr.T, Jr) + sps)
            if g.shape[0]:
                H = H + ca.hessian(ca.dot(lam_g, g), z)[0]
            opts["hess_lag"] = ca.Function("nlp_hess_l", [z, par, lam_f, lam_g], [ca.triu(H)],
                                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        solver = ca.nlpsol("estimator_ipopt", "ipopt", {"x": z, "p": par, "f": f, "g": g}, opts)
        self._ipopt_cache[cap] = solver
        self._gscale = gscale
        return solver, cap

    # -------------------------------------------------------------- numerics
    def _objective(self, z, s, ctx):
        """Cost, Gauss–Newton Hessian ``H = J^T J + P_z``, gradient, data cost and signal at z."""
        out = ctx.evaluate(z)
        p = z.size
        if ctx.mz is None:  # no prior: the same numbers as with P = 0, fewer numpy calls
            H = out[1:1 + p * p].reshape(p, p)
            c_data = float(out[0])
            return c_data, 0.5 * (H + H.T), out[1 + p * p:1 + p * p + p], c_data, float(out[-1])
        dm = z - ctx.mz
        Pz = ctx.Pz
        Pdm = Pz @ dm
        c_data = float(out[0])
        cost = c_data + 0.5 * float(dm @ Pdm)
        H = out[1:1 + p * p].reshape(p, p) + Pz
        g = out[1 + p * p:1 + p * p + p] + Pdm
        return cost, 0.5 * (H + H.T), g, c_data, float(out[-1])

    def _context(self, s, data):
        if len(data) == 5:  # lag-aware: (q_all, y, sw, lag, rows), optsample.estimation.lag
            from optsample.estimation.lag import LagContext

            q_all, y, sw, lag, rows = data
            return LagContext(self.model, q_all, lag, rows, y.ravel(), sw.ravel(), s, self.wind,
                              s[:, None] * self._prior_info * s[None, :],
                              None if self.prior is None else self._prior_mean / s)
        qT, y, sw = data
        n = y.size
        # inside optsample.fastpath.legacy_paths: the former terms, a fused call at every trial
        fn, cost_fn, cap = self._mapped_terms(n, former=self.compiled and not fast())
        dmat = np.vstack([qT, y.reshape(1, -1), sw.reshape(1, -1)])
        if cap > n:  # padding: copies of the first sample with zero weight (contribute 0)
            pad = np.repeat(dmat[:, :1], cap - n, axis=1)
            pad[-2:, :] = 0.0
            dmat = np.hstack([dmat, pad])
        Pz = s[:, None] * self._prior_info * s[None, :]
        return _EvalContext(fn, dmat, s, self.wind, Pz,
                            None if self.prior is None else self._prior_mean / s, cost_fn)

    # -------------------------------------------------------------- the fit
    def fit(self, q, y, theta0, *, weights=None, lag=None) -> Estimate:
        """Fit the model to samples ``(q, y)`` from the start (or warm start) ``theta0``.

        Parameters
        ----------
        q : (n, q_dim) array
            Sample points ``[x, y, t]`` (m, m, s), eq. (3.10).
        y : (n,) array
            Measured concentrations. Non-finite samples (NaN/inf in ``y`` or ``q``) are dropped,
            counted in ``n_dropped`` and warned about.
        theta0 : (p,) array or dict
            Start; the previous estimate inside a mission. Clipped into the bounds.
        weights : (n,) array of finite numbers >= 0, optional
            Each sample's squared residual is multiplied by its weight (its noise std divided by
            ``sqrt(weight)``; 0 leaves it out of the cost): the weighted step that the
            iteratively reweighted robust fit (:mod:`optsample.estimation.robust`) repeats.
        lag : :class:`~optsample.estimation.lag.LagOperator` over the n rows, optional
            The sensor's lag, modelled: the predicted reading is ``L C(Q, theta)`` along each
            agent's sequence. Rows with a non-finite ``y`` (dropouts) then stay in the sequence
            (they advance the lag) without a residual, and are not warned about. None: the plain
            fit (6.1), unchanged.

        Returns
        -------
        Estimate
            ``success=False`` with a message when the solver fails (it does not raise).

        Raises
        ------
        ConfigError
            Bad shapes, an inadmissible ``theta0``, or fewer samples than parameters.
        DataError
            Fewer finite samples than parameters once the non-finite ones are dropped, or t0
            bounds that end before the first sample that sees the plume (conditions of the data,
            a :class:`~optsample.errors.SolverError`).
        """
        m = self.model
        p = m.n_params
        q = m._q_array(q)
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.size != q.shape[0]:
            raise ConfigError(f"y must have one entry per row of q ({q.shape[0]}), got {y.size}")
        sig = self.noise_std
        if sig.ndim and sig.size != y.size:
            raise ConfigError(f"noise_std has {sig.size} entries but there are {y.size} samples")
        keep = np.isfinite(y) & np.all(np.isfinite(q), axis=1)
        n_dropped = int(np.sum(~keep))
        q_all = q
        if lag is not None:
            if self.method == "ipopt":
                raise ConfigError("method 'ipopt' has no lag model; expected 'gauss-newton' or "
                                  "'levenberg-marquardt'")
            if getattr(lag, "n", None) != y.size:
                raise ConfigError(f"lag must be a LagOperator over the {y.size} samples, got "
                                  f"{type(lag).__name__} of {getattr(lag, 'n', '?')}")
            if not np.all(np.isfinite(q)):
                raise ConfigError("q must be finite for a lag-aware fit (every sample advances the lag)")
        elif n_dropped:
            warnings.warn(f"fit: dropped {n_dropped} of {y.size} samples with NaN or inf values",
                          RuntimeWarning, stacklevel=2)
        q, y = q[keep], y[keep]
        sig = sig[keep] if sig.ndim else np.full(y.size, float(sig))
        if weights is not None:
            w = np.asarray(weights, dtype=float).reshape(-1)
            if w.size != keep.size or not np.all(np.isfinite(w) & (w >= 0)):
                raise ConfigError(f"weights must be {keep.size} finite numbers >= 0 (one per "
                                  f"sample), got shape {np.shape(weights)}")
            with np.errstate(divide="ignore"):
                sig = sig / np.sqrt(w[keep])  # 1 / sig = 0 where the weight is 0
        n = y.size
        if n < p:
            # fewer rows than parameters is bad input; too few left after dropping non-finite
            # samples is a condition of the data (optsample.errors)
            err = ConfigError if keep.size < p else DataError
            raise err(f"fit needs at least {p} finite samples (one per parameter "
                      f"{list(m.param_names)}), got {n}")
        theta0 = m.check_theta(theta0, name="theta0")
        s = self.scale if self.scale is not None else parameter_scale(m, theta0)
        lo, hi = self.lower.copy(), self.upper.copy()
        if self.plume_threshold is not None and "t0" in m.param_names:
            it0 = m.param_names.index("t0")
            hi[it0] = min(hi[it0], t0_upper_bound(q, y, sig, threshold=self.plume_threshold))
            if not lo[it0] < hi[it0]:
                raise DataError(f"bounds for t0 ({lo[it0]}, {self.upper[it0]}) leave no release time "
                                f"before the first sample that sees the plume (t0 <= {hi[it0]:g})")
        theta_start = np.clip(theta0, lo, hi)
        if not m.is_admissible(theta_start):
            raise ConfigError(f"theta0 clipped into the bounds is not admissible: {theta_start.tolist()}")
        data = (np.ascontiguousarray(q.T), y.reshape(1, -1), (1.0 / sig).reshape(1, -1))
        if lag is not None:
            data = (q_all, data[1], data[2], lag, keep)
        try:
            if self.method == "ipopt":
                z, n_iter, ok, msg = self._solve_ipopt(theta_start / s, s, lo, hi, data)
                at_z = None
            else:
                z, n_iter, ok, msg, at_z = self._solve_gn(theta_start / s, s, lo / s, hi / s, data,
                                                          lm=self.method == "levenberg-marquardt")
        except (RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            z, n_iter, ok, msg, at_z = theta_start / s, 0, False, f"solver failed: {exc}", None
        return self._result(z, s, data, n_iter, ok, msg, n, n_dropped, at_z)

    def _result(self, z, s, data, n_iter, ok, msg, n, n_dropped, at_z=None) -> Estimate:
        """The Estimate at z; ``at_z`` is :meth:`_objective` at z when the solver has it (the
        same numbers a new evaluation would give: the same function at the same point)."""
        m = self.model
        p = m.n_params
        theta = z * s
        if at_z is None:
            at_z = self._objective(z, s, self._context(s, data))
        cost, H, _g, c_data, _sig = at_z
        if not (np.isfinite(cost) and np.all(np.isfinite(H))):
            ok, msg = False, msg + "; non-finite residuals at the result"
            H = np.nan_to_num(H)
        Pz = s[:, None] * self._prior_info * s[None, :]
        Fz_data = H - Pz
        cov = s[:, None] * crlb(H) * s[None, :]
        ratio = 2.0 * c_data / (n - p) if n > p else np.inf
        if np.isfinite(ratio) and ratio > 0:
            cov_res = s[:, None] * crlb(Fz_data / ratio + Pz) * s[None, :]
        else:
            cov_res = np.full((p, p), np.inf)
        fim = H / (s[:, None] * s[None, :])
        return Estimate(theta=theta, covariance=cov, covariance_residual=cov_res, success=bool(ok),
                        message=msg, n_iter=int(n_iter), cost=cost, method=self.method,
                        n_samples=int(n), n_dropped=int(n_dropped), param_names=m.param_names,
                        fim=0.5 * (fim + fim.T))

    def _admissible(self, z, s, lo, hi) -> bool:
        if not ((z >= lo).all() and (z <= hi).all()):
            return False
        if self._d2 is not None:  # 2-D dispersion tensor: the model's check, inlined (hot loop)
            i, j, k = self._d2
            dxx, dyy, dxy = z[i] * s[i], z[j] * s[j], z[k] * s[k]
            return bool(dxx > 0 and dyy > 0 and dxx * dyy - dxy * dxy > 0 and np.isfinite(z).all())
        return self.model.is_admissible(z * s)

    def _solve_gn(self, z, s, lo, hi, data, *, lm: bool):
        """Trust-region Gauss–Newton or Levenberg–Marquardt in scaled parameters.

        Returns ``(z, n_iter, success, message, objective at z)``; every trial point is
        evaluated once (cost, ``J^T J`` and ``J^T r`` in one call), except after a rejected
        trial: then the cost alone first, and the fused call only for a trial that is accepted
        (:meth:`_cheap_trial`; the same iterates and decisions)."""
        ctx = self._context(s, data)
        n = data[1].size
        cur = self._objective(z, s, ctx)  # the objective at z, handed to _result at the end
        cost, H, g, _c, signal = cur
        if not (np.isfinite(cost) and np.all(np.isfinite(H)) and np.all(np.isfinite(g))):
            return z, 0, False, "non-finite residual or Jacobian at the start", cur
        tiny = np.finfo(float).tiny
        cheap = _CHEAP_TRIALS and getattr(ctx, "has_cost", False)
        rejected_last = False
        delta = max(float(np.linalg.norm(z)), 1.0)
        lam = 1e-3 * max(float(np.max(np.diag(H))), tiny)
        nu = 2.0
        for it in range(1, self.max_iter + 1):
            # In noise stds: when the predicted concentration and its change per relative change
            # of any parameter stay below 1e-6 of the noise at every sample (sums below n 1e-12),
            # the predicted plume misses the samples and the cost is flat.
            if signal <= n * 1e-12 and np.trace(H - ctx.Pz) <= n * 1e-12:
                return z, it - 1, False, ("the model predicts nothing at the samples (zero "
                                          "Jacobian): the start does not see the plume; try "
                                          "global_start"), cur
            if np.abs(g).max() <= 1e-14 * (1.0 + cost):
                return z, it - 1, True, "converged: gradient zero", cur
            if not lm:
                # Gauss-Newton step inside a trust region of radius delta (scaled parameters):
                # the J^T J model is only trusted near z.
                eig, V = np.linalg.eigh(H)
            accepted = False
            for _ in range(60):
                if lm:
                    # Levenberg's damping lam * I in the scaled parameters (all of order one,
                    # which is what the scaling is for); lam starts at 1e-3 max diag(H)
                    # (Nielsen) and follows his gain-ratio rule.
                    dz = np.linalg.solve(H + lam * np.eye(H.shape[0]), -g)
                else:
                    dz = _tr_step(eig, V, g, delta)
                zt = np.clip(z + dz, lo, hi)
                dzt = zt - z
                pred = -(g @ dzt) - 0.5 * float(dzt @ H @ dzt)
                ct = np.inf
                if self._admissible(zt, s, lo, hi):
                    if cheap and rejected_last:
                        # after a rejection, the cost alone; the fused call only where the trial
                        # passes the acceptance test below (see _cheap_trial for why the
                        # decisions are those of a fused call)
                        ct, trial = self._cheap_trial(zt, s, ctx, cost, pred, lm)
                    else:
                        # the Jacobian comes with the trial (one fused call): most trials are
                        # accepted and then need it anyway
                        trial = self._objective(zt, s, ctx)
                        if math.isfinite(trial[0]) and np.isfinite(trial[1]).all():
                            ct = trial[0]
                rho = (cost - ct) / pred if pred > 0 else -np.inf
                ok = _accepts(ct, cost, pred, lm)
                rejected_last = not ok
                if lm:
                    if ok:
                        lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                        nu = 2.0
                        accepted = True
                        break
                    lam *= nu
                    nu *= 2.0
                    if lam > 1e16 * max(float(np.max(np.diag(H))), 1.0):
                        break
                else:
                    nrm = math.sqrt(dz @ dz)  # = np.linalg.norm(dz), fewer calls
                    if rho < 0.25:
                        delta = 0.25 * nrm
                    elif rho > 0.75 and nrm >= 0.95 * delta:
                        delta = min(2.0 * delta, 1e6)
                    if ok:
                        accepted = True
                        break
                    if delta <= 1e-14 * (1.0 + np.linalg.norm(z)):
                        break
            if not accepted:
                ev, Vv = np.linalg.eigh(H)
                gn = _tr_step(ev, Vv, g, np.inf)
                pred = -(g @ gn) - 0.5 * float(gn @ H @ gn)
                if pred <= 10 * self.tol * max(cost, tiny):
                    return z, it - 1, True, "converged: no further decrease possible", cur
                return z, it - 1, False, ("Levenberg-Marquardt could not decrease the cost" if lm
                                          else "trust region collapsed without decreasing the cost"), cur
            step = zt - z
            dcost = cost - ct
            z = zt
            cur = trial
            cost, H, g, _c, signal = cur
            if not (np.isfinite(H).all() and np.isfinite(g).all()):
                return z, it, False, "non-finite residual or Jacobian", cur
            step_max, z_max = np.abs(step).max(), np.abs(z).max()
            small_step = step_max <= 1e-4 * (1.0 + z_max)
            if (dcost <= self.tol * max(cost, tiny) and small_step) or \
                    step_max <= 1e-12 * (1.0 + z_max):
                return z, it, True, "converged", cur
        return z, self.max_iter, False, f"no convergence in max_iter={self.max_iter} iterations", cur

    def _cheap_trial(self, zt, s, ctx, cost, pred, lm):
        """``(ct, trial)`` at the trial point ``zt``: its cost from the cost-only function, and
        the fused evaluation (:meth:`_objective`) only when the trial passes the acceptance test
        of :meth:`_solve_gn` with that cost (``trial`` is None otherwise).

        The iteration's decisions are the same as with a fused call at every trial: the cost is
        the fused call's first entry bit for bit (tests/test_fit_speed.py), and a trial that
        fails the test changes the state the same way whatever its cost (Levenberg–Marquardt:
        ``lambda`` and ``nu`` grow regardless; the trust region: a rejected trial has
        ``rho < 0.25``, so the radius becomes ``0.25 ||dz||``). So only an accepted trial needs
        ``J^T J`` and its finiteness check (a non-finite ``J^T J`` makes it rejected, cost inf,
        as before)."""
        cc = self._trial_cost(zt, ctx)
        if not math.isfinite(cc):
            return np.inf, None
        if not _accepts(cc, cost, pred, lm):
            return cc, None
        trial = self._objective(zt, s, ctx)
        if math.isfinite(trial[0]) and np.isfinite(trial[1]).all():
            return trial[0], trial
        return np.inf, trial

    def _trial_cost(self, z, ctx) -> float:
        """The cost of :meth:`_objective` at z (the same operations), without ``J^T J``."""
        c_data = ctx.cost(z)
        if ctx.mz is None:
            return c_data
        dm = z - ctx.mz
        Pdm = ctx.Pz @ dm
        return c_data + 0.5 * float(dm @ Pdm)

    def _solve_ipopt(self, z0, s, lo, hi, data):
        qT, y, sw = data
        n = y.size
        solver, cap = self._ipopt_solver(n)
        pad = cap - n
        Q = np.hstack([qT, np.repeat(qT[:, :1], pad, axis=1)]) if pad else qT
        Y = np.concatenate([y.ravel(), np.zeros(pad)])
        SW = np.concatenate([sw.ravel(), np.zeros(pad)])  # zero weight: padded samples count 0
        par = np.concatenate([s, Q.ravel(order="F"), Y, SW, self.wind])
        ng = solver.size1_out("g")
        gscale = np.asarray(self._gscale, dtype=float)
        # g >= margin * (scale of the constrained quantity), e.g. det D >= 1e-8 * (s_D)^2
        names = self.model.param_names
        sD = max((s[names.index(k)] for k in ("Dxx", "Dyy", "K") if k in names), default=1.0)
        lbg = _PD_MARGIN * sD ** gscale if ng else np.zeros(0)
        lbx = lo / s
        for k in _POSITIVE:
            if k in names:
                i = names.index(k)
                lbx[i] = max(lbx[i], _PD_MARGIN)
        sol = solver(x0=z0, p=par, lbx=lbx, ubx=hi / s, lbg=lbg, ubg=np.full(ng, np.inf))
        stats = solver.stats()
        z = np.asarray(sol["x"]).reshape(-1)
        msg = str(stats.get("return_status", ""))
        # one rule for every solve (optsample.solver_status): "Solved_To_Acceptable_Level" is an
        # unconverged stop, a failed fit with the status in the message
        ok = solve_converged(stats)
        if not self.model.is_admissible(z * s):
            return z0, int(stats.get("iter_count", 0)), False, f"ipopt ended inadmissible ({msg})"
        return z, int(stats.get("iter_count", 0)), ok, msg


def fit(model, q, y, theta0, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
        prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
        loss: str = "linear", f_scale: float = 1.0, censored=None, saturated=None,
        censored_mode: str = "bound", **options) -> Estimate:
    """Fit ``model`` to samples ``(q, y)``, eq. (6.1). One-off form of :class:`Estimator`.

    Parameters
    ----------
    model : PlumeModel
    q : (n, model.q_dim) array
        Sample points, rows ``[x, y, t]`` (m, m, s), eq. (3.10).
    y : (n,) array
        Measured concentrations.
    theta0 : (p,) array or dict keyed by parameter name
        Start.
    wind : (2,) array, optional
        Known constant wind (m/s).
    noise_std : float or (n,) array
        Measurement noise standard deviation.
    method : {"gauss-newton", "levenberg-marquardt", "ipopt"}
    bounds, prior, max_iter, tol, scale, **options
        See :class:`Estimator`.
    loss : {"linear", "huber", "soft_l1", "cauchy"}
        Robust loss on the noise-normalised residuals, as ``scipy.optimize.least_squares`` names
        them; anything but ``"linear"``, or ``censored`` / ``saturated`` given, fits with
        :class:`optsample.estimation.robust.RobustEstimator` (iteratively reweighted
        Levenberg–Marquardt; ``method`` is then ignored, ``"ipopt"`` refused).
    f_scale : float
        The loss's soft threshold, in noise standard deviations.
    censored, saturated : (n,) bool arrays, optional
        Readings below a detection limit / at a saturation; ``censored_mode`` ``"drop"`` or
        ``"bound"`` (one-sided residuals), see :mod:`optsample.estimation.robust`.

    Returns
    -------
    Estimate

    Notes
    -----
    Inside a loop, make one :class:`Estimator` and call its ``fit``: this function builds the
    graphs every time it is called.

    Examples
    --------
    Noise-free samples of the Table 7.1 plume, a start 10 % off: the fit recovers the truth.

    >>> import numpy as np
    >>> import optsample
    >>> model = optsample.plume_model("advection-diffusion-2d")
    >>> theta = np.array([0.07, 0.07, -0.01, 5e6, 80.0, 80.0, 30.0])
    >>> x, y, t = np.meshgrid(np.linspace(65, 95, 5), np.linspace(65, 95, 5), [400.0, 900.0, 1400.0])
    >>> q = np.column_stack([x.ravel(), y.ravel(), t.ravel()])
    >>> est = optsample.fit(model, q, model.value(q, theta), theta * 1.1, noise_std=1.0,
    ...                     method="levenberg-marquardt")
    >>> bool(est.success), bool(np.allclose(est.theta, theta, rtol=1e-6))
    (True, True)
    """
    if loss != "linear" or censored is not None or saturated is not None:
        from optsample.estimation.robust import robust_fit

        if method == "ipopt":
            raise ConfigError(f"method 'ipopt' has no robust loss or censoring; got loss={loss!r}")
        return robust_fit(model, q, y, theta0, wind=wind, noise_std=noise_std, loss=loss,
                          f_scale=f_scale, censored=censored, saturated=saturated,
                          censored_mode=censored_mode, bounds=bounds, prior=prior, scale=scale,
                          **{k: v for k, v in options.items() if k == "plume_threshold"})
    est = Estimator(model, wind=wind, noise_std=noise_std, method=method, bounds=bounds,
                    prior=prior, max_iter=max_iter, tol=tol, scale=scale, **options)
    return est.fit(q, y, theta0)
