"""A global start for the fit: coarse search over the release point and time.

:func:`global_start` searches a grid of ``(x0, y0, t0)``, the linearly entering amount (``C0``
or ``q0``) in closed form, ``C0* = max(0, sum_i w_i g_i y_i / sum_i w_i g_i^2)``, and refines
around the best point. Why a local solve needs it and how the sums are evaluated:
docs/estimation.md.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optsample.checks import integer
from optsample.errors import ConfigError, DataError
from optsample.estimation.data import t0_upper_bound
from optsample.estimation.fisher import noise_weights
from optsample.estimation.kernels import block_sum
from optsample.jitcache import jit_or_vm
from optsample.memo import per_object

__all__ = ["global_start"]


def _range(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a (low, high) pair, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"{name} must be finite with low <= high, got ({lo}, {hi})")
    return lo, hi


#: Samples and grid points per compiled call (samples padded with zero weight, the grid with
#: copies of its last point); large blocks keep the Python calls few.
_BLOCK = 128
_GRID_BLOCK = 32


def _unrolled_block(model):
    """``(d, theta, wind) -> sums`` for one grid point and a block of ``_BLOCK`` samples: the
    one-sample sums added over the block (:func:`optsample.estimation.kernels.block_sum`: written
    out with ``theta``'s subexpressions once for a small model, a map for a large one; the same
    numbers either way, tests/test_estimation_kernels.py)."""
    qd = model.q_dim
    d = ca.SX.sym("d", qd + 2)
    th = ca.SX.sym("theta", model.n_params)
    wind = ca.SX.sym("wind", model.wind_dim)
    g = model.function(d[:qd], th, wind)
    wg = d[qd + 1] * g
    one = ca.Function("global_start_sample", [d, th, wind], [ca.vertcat(wg * d[qd], wg * g)],
                      ["d", "theta", "wind"], ["sums"])
    args, outs = block_sum(one, _BLOCK)
    return ca.Function("global_start_samples", args, outs, ["d", "theta", "wind"], ["sums"])


@per_object
def _grid_block(model):
    """``(d, theta, wind) -> sums``: for a block of ``_BLOCK`` samples ``d = [q; y; w]``
    ``(q_dim + 2, _BLOCK)`` and ``_GRID_BLOCK`` grid points ``theta`` ``(p, _GRID_BLOCK)``, the
    ``(2, _GRID_BLOCK)`` sums ``[sum_i w_i g_i y_i; sum_i w_i g_i^2]``, ``g_i = C(q_i; theta)``.
    JIT-compiled to C once per model and process (CasADi's virtual machine when no C compiler
    works)."""
    block = _unrolled_block(model)
    db = ca.MX.sym("d", model.q_dim + 2, _BLOCK)
    wb = ca.MX.sym("wind", model.wind_dim)
    tg = ca.MX.sym("theta", model.n_params, _GRID_BLOCK)
    sums = block.map("global_start_grid_map", "serial", _GRID_BLOCK, [0, 2], [])(db, tg, wb)
    return jit_or_vm("global_start_block", [db, tg, wb], [sums], ["d", "theta", "wind"],
                     ["sums"], None)[0]


class _BlockSums:
    """The per-block sums of grid points already evaluated, for samples that are a prefix of
    the next call's (a mission appends samples). A sum is reused only for a full block
    bit-for-bit equal, at the same grid point and wind, so the totals equal a fresh evaluation's."""

    #: Grid points kept (about 16 bytes per point and block); beyond it the cache restarts.
    MAX_POINTS = 20000

    def __init__(self) -> None:
        self.data = np.zeros((0, _BLOCK, 0))  # (full blocks, _BLOCK, q_dim + 2)
        self.wind = b""
        self.sums: dict[bytes, np.ndarray] = {}  # theta bytes -> (full blocks, 2, 1)

    def common_prefix(self, data: np.ndarray, wind: np.ndarray) -> int:
        """Full blocks shared with ``data`` (nb, _BLOCK, q_dim + 2); drops the rest."""
        wb = wind.tobytes()
        m = min(len(self.data), len(data))
        if wb != self.wind or self.data.shape[2:] != data.shape[2:] or len(self.sums) > self.MAX_POINTS:
            m = 0
        else:
            same = np.all(self.data[:m] == data[:m], axis=(1, 2))
            m = int(np.argmin(same)) if not same.all() else m
        if m < len(self.data) or wb != self.wind:
            self.data = self.data[:m]
            self.sums = {k: v[:m] for k, v in self.sums.items()} if m else {}
            self.wind = wb
        return m


@per_object
def _block_sums(model) -> _BlockSums:
    """The model's :class:`_BlockSums` (forgotten with the model)."""
    return _BlockSums()


def _grid_sums(model, q, y, w, wind, thetas):
    """``(gy, gg)``, each (K,): the weighted sums at every grid column, block by block with
    :func:`_grid_block`, reusing the block sums of earlier calls (:class:`_BlockSums`)."""
    fn = _grid_block(model)
    n = y.size
    qd = model.q_dim
    B, KB = _BLOCK, _GRID_BLOCK
    nb = max(1, -(-n // B))
    n_full = n // B
    data = np.zeros((nb * B, qd + 2))  # row i: sample i, [q, y, w]; padding: weight 0
    data[:n, :qd] = q
    data[n:, :qd] = q[:1]
    data[:n, qd] = y
    data[:n, qd + 1] = w
    data = data.reshape(nb, B, qd + 2)  # block j, C order = the (q_dim + 2, B) column-major block
    cache = _block_sums(model)
    shared = min(cache.common_prefix(data, wind), n_full)
    K = thetas.shape[1]
    keys = [thetas[:, k].tobytes() for k in range(K)]
    done = [min(len(cache.sums[key]), shared) if key in cache.sums else 0 for key in keys]
    block_sums: list = [None] * K
    for start in sorted(set(done)):
        cols = [k for k in range(K) if done[k] == start]
        m = len(cols)
        pad = -(-m // KB) * KB
        th = np.empty((pad, thetas.shape[0]))  # row k: grid point k (column-major (p, KB) blocks)
        th[:m] = thetas[:, cols].T
        th[m:] = th[m - 1]
        out = np.zeros((nb - start, pad, 2))
        buf, evaluate = fn.buffer()
        wind_arg = np.ascontiguousarray(wind, dtype=float)
        buf.set_arg(2, memoryview(wind_arg))
        failed = 0
        for g0 in range(0, pad, KB):
            buf.set_arg(1, memoryview(th[g0:g0 + KB]))
            for j in range(start, nb):
                buf.set_arg(0, memoryview(data[j]))
                buf.set_res(0, memoryview(out[j - start, g0:g0 + KB]))
                evaluate()
                failed |= buf.ret()
        if failed:
            raise RuntimeError("evaluation of the global-start grid failed")
        for i, k in enumerate(cols):
            old = cache.sums[keys[k]][:start] if start else np.zeros((0, 2))
            block_sums[k] = np.concatenate([old, out[:, i, :]])
    for k in range(K):
        cache.sums[keys[k]] = block_sums[k][:n_full]
    if len(cache.data) < n_full:
        cache.data = data[:n_full].copy()
    # (K, 2): each point's block sums added in block order (a reduction over a non-contiguous
    # axis adds in order, point by point)
    totals = np.stack(block_sums).sum(axis=1)
    return totals[:, 0], totals[:, 1]


def _grid_costs(model, q, y, w, wind, thetas):
    """Closed-form amount and cost for each column of ``thetas`` (p, K), the amount's row set
    to 1 (the basis ``g``)."""
    gy, gg = _grid_sums(model, q, y, w, wind, thetas)
    with np.errstate(divide="ignore", invalid="ignore"):
        amount = np.where(gg > 0, np.maximum(gy / np.where(gg > 0, gg, 1.0), 0.0), 0.0)
    cost = 0.5 * (float(w @ y**2) - amount * (2 * gy - amount * gg))
    return amount, cost


def global_start(model, q, y, *, theta_ref, wind=None, noise_std, x_range, y_range, t0_range,
                 n_xy: int = 21, n_t0: int = 7, refine: int = 2,
                 plume_threshold: float = 5.0) -> np.ndarray:
    """A start for :func:`fit` from a coarse search over ``(x0, y0, t0)``, amount in closed form.

    Parameters
    ----------
    model : PlumeModel
        A model with parameters ``x0``, ``y0``, ``t0`` and an amount ``C0`` (or ``q0``) that enters
        linearly (the impulse responses (3.7), the continuous sources (6.7)).
    q : (n, q_dim) array
        Sample points ``[x, y, t]`` (m, m, s).
    y : (n,) array
        Measurements; non-finite samples are ignored.
    theta_ref : (p,) array or dict
        Reference parameters (e.g. the prior); every parameter other than the release point,
        time and amount is taken from it.
    wind : (2,) array, optional
        Known wind (m/s).
    noise_std : float or (n,) array
        Noise standard deviation (weights ``1 / noise_std^2``).
    x_range, y_range : (low, high)
        Where the source may be (m), e.g. the surveillance region.
    t0_range : (low, high)
        Where the release time may be (s); the upper end is cut at the first sample that sees the
        plume (:func:`t0_upper_bound`).
    n_xy, n_t0 : int
        Grid points per position axis and in time on the coarse grid (>= 2).
    refine : int
        Refinement rounds; each searches a grid of ``7 x 7 x 5`` points spanning one coarse cell
        either side of the best point so far.
    plume_threshold : float
        Detection threshold in noise stds for the ``t0`` cut.

    Returns
    -------
    (p,) array
        ``theta_ref`` with ``x0``, ``y0``, ``t0`` and the amount replaced by the best grid point.

    Raises
    ------
    ConfigError
        Bad arguments (ranges, grid sizes, a model without the parameters, no samples).
    DataError
        No finite sample, or a ``t0_range`` that starts after the first sample that sees the
        plume (conditions of the data, a :class:`~optsample.errors.SolverError`).
    """
    names = model.param_names
    need = [k for k in ("x0", "y0", "t0") if k not in names]
    lin = "C0" if "C0" in names else ("q0" if "q0" in names else None)
    if need or lin is None:
        raise ConfigError(f"global_start needs parameters x0, y0, t0 and C0 (or q0); model "
                          f"{model.name!r} has {list(names)}")
    ref = model.check_theta(theta_ref, name="theta_ref")
    q = model._q_array(q)
    y = np.asarray(y, dtype=float).reshape(-1)
    if y.size != q.shape[0]:
        raise ConfigError(f"y must have one entry per row of q ({q.shape[0]}), got {y.size}")
    w_all = noise_weights(noise_std, y.size)
    keep = np.isfinite(y) & np.all(np.isfinite(q), axis=1)
    q, y, w = q[keep], y[keep], w_all[keep]
    if y.size == 0:
        # no samples at all is bad input; none finite among them is a condition of the data
        raise (ConfigError if keep.size == 0 else DataError)(
            "global_start needs at least one finite sample, got none")
    n_xy, n_t0 = integer("n_xy", n_xy, 2), integer("n_t0", n_t0, 2)
    refine = integer("refine", refine, 0)
    xr, yr, tr = _range("x_range", x_range), _range("y_range", y_range), _range("t0_range", t0_range)
    t_hi = min(tr[1], t0_upper_bound(q, y, 1.0 / np.sqrt(w), threshold=plume_threshold))
    if t_hi < tr[0]:
        raise DataError(f"t0_range {tr} lies after the first sample that sees the plume "
                        f"(t0 must be <= {t_hi:g})")
    tr = (tr[0], t_hi)
    wind = model._wind_array(wind)
    ix, iy, it, il = (names.index(k) for k in ("x0", "y0", "t0", lin))

    def search(xs, ys, ts):
        X, Y, T = np.meshgrid(xs, ys, ts, indexing="ij")
        thetas = np.repeat(ref[:, None], X.size, axis=1)
        thetas[ix], thetas[iy], thetas[it], thetas[il] = X.ravel(), Y.ravel(), T.ravel(), 1.0
        amount, cost = _grid_costs(model, q, y, w, wind, thetas)
        k = int(np.argmin(cost))
        return thetas[ix, k], thetas[iy, k], thetas[it, k], amount[k]

    xs = np.linspace(*xr, n_xy)
    ys = np.linspace(*yr, n_xy)
    ts = np.linspace(*tr, n_t0)
    best = search(xs, ys, ts)
    hx, hy, ht = xs[1] - xs[0], ys[1] - ys[0], ts[1] - ts[0]
    for _ in range(refine):
        bx, by, bt, _a = best
        xs = np.clip(np.linspace(bx - hx, bx + hx, 7), *xr)
        ys = np.clip(np.linspace(by - hy, by + hy, 7), *yr)
        ts = np.clip(np.linspace(bt - ht, bt + ht, 5), *tr)
        best = search(xs, ys, ts)
        hx, hy, ht = hx / 3, hy / 3, ht / 2
    out = ref.copy()
    out[ix], out[iy], out[it] = best[0], best[1], best[2]
    out[il] = best[3] if best[3] > 0 else ref[il]
    return out
