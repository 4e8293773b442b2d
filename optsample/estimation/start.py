"""A global start for the fit: coarse search over the release point and time.

A local least-squares solve started from the thesis's a-priori source (1, 1), about 110 m from the
truth, stays there: samples that see the plume carry no gradient towards a source whose predicted
plume does not overlap them (THESIS_NOTES.md). The amount released (``C0``, or ``q0`` for the
continuous source) enters the model linearly, so for every candidate ``(x0, y0, t0)`` on a grid
its best value is the closed-form weighted projection

    ``C0* = max(0, sum_i w_i g_i y_i / sum_i w_i g_i^2)``,  ``g_i = C(Q_i; C0 = 1, ...)``,

and the candidate's cost is ``0.5 sum_i w_i (y_i - C0* g_i)^2``. The best grid point is refined on
finer grids around it. The other parameters are taken from ``theta_ref`` (e.g. the prior).
"""

from __future__ import annotations

import numpy as np

from optsample.errors import ConfigError, DataError
from optsample.estimation.fisher import noise_weights
from optsample.estimation.nls import t0_upper_bound

__all__ = ["global_start"]


def _range(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be a (low, high) pair, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ConfigError(f"{name} must be finite with low <= high, got ({lo}, {hi})")
    return lo, hi


def _grid_costs(model, q, y, w, wind, thetas, i_lin):
    """Closed-form amount and cost for each column of ``thetas`` (p, K)."""
    n = q.shape[0]
    K = thetas.shape[1]
    fn = model.function.map("global_start_grid", "serial", n, [1, 2], [])  # theta, wind shared
    G = np.asarray(fn(q.T, thetas, wind)).reshape(n, K, order="F")  # basis with amount = 1
    gy = (w * y) @ G
    gg = w @ G**2
    with np.errstate(divide="ignore", invalid="ignore"):
        amount = np.where(gg > 0, np.maximum(gy / np.where(gg > 0, gg, 1.0), 0.0), 0.0)
    cost = 0.5 * (float(w @ y**2) - amount * (2 * gy - amount * gg))
    return amount, cost


def global_start(model, q, y, *, theta_ref, wind=None, noise_std, x_range, y_range, t0_range,
                 n_xy: int = 21, n_t0: int = 7, refine: int = 2, plume_threshold: float = 5.0
                 ) -> np.ndarray:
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
    for name, val in (("n_xy", n_xy), ("n_t0", n_t0)):
        if not (isinstance(val, int | np.integer) and val >= 2):
            raise ConfigError(f"{name} must be an integer >= 2, got {val!r}")
    if not (isinstance(refine, int | np.integer) and refine >= 0):
        raise ConfigError(f"refine must be an integer >= 0, got {refine!r}")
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
        amount, cost = _grid_costs(model, q, y, w, wind, thetas, il)
        k = int(np.argmin(cost))
        return thetas[ix, k], thetas[iy, k], thetas[it, k], amount[k]

    xs = np.linspace(*xr, n_xy)
    ys = np.linspace(*yr, n_xy)
    ts = np.linspace(*tr, n_t0)
    best = search(xs, ys, ts)
    hx, hy, ht = xs[1] - xs[0], ys[1] - ys[0], ts[1] - ts[0]
    for _ in range(int(refine)):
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
