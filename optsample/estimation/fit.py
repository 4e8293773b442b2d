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
    the Lagrangian (``hessian="exact"``). Silent.

All work in scaled parameters ``z = theta / s`` (:func:`parameter_scale` of the start, or the
``scale`` given), so ``C0 ~ 1e6`` beside ``D ~ 0.07`` does not ruin the conditioning.

Graphs are built once per :class:`Estimator`: the residual/Jacobian function when it is made, an
IPOPT solver once per capacity (samples are padded with zero weight to the next power of two, so a
mission that adds samples every few steps rebuilds it only ``log2(n)`` times).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.fisher import crlb, noise_weights, parameter_scale
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate

__all__ = ["METHODS", "Estimator", "fit", "t0_upper_bound"]

METHODS = ("gauss-newton", "levenberg-marquardt", "ipopt")
_HESSIANS = ("gauss-newton", "exact")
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


def _pd_constraints(names, th):
    """Symbolic constraints g(theta) >= 0 that keep the model admissible, with their scales."""
    g, gscale = [], []
    idx = {k: i for i, k in enumerate(names)}
    if {"Dxx", "Dyy", "Dzz", "Dxy", "Dxz", "Dyz"} <= idx.keys():
        D = ca.vertcat(ca.horzcat(th[idx["Dxx"]], th[idx["Dxy"]], th[idx["Dxz"]]),
                       ca.horzcat(th[idx["Dxy"]], th[idx["Dyy"]], th[idx["Dyz"]]),
                       ca.horzcat(th[idx["Dxz"]], th[idx["Dyz"]], th[idx["Dzz"]]))
        g += [D[0, 0], D[0, 0] * D[1, 1] - D[0, 1] ** 2, ca.det(D)]  # 3x3 leading minors
        gscale += [1, 2, 3]
    elif {"Dxx", "Dyy", "Dxy"} <= idx.keys():
        dxx, dyy, dxy = th[idx["Dxx"]], th[idx["Dyy"]], th[idx["Dxy"]]
        g += [dxx, dyy, dxx * dyy - dxy**2]
        gscale += [1, 1, 2]
    if "K" in idx:
        g.append(th[idx["K"]])
        gscale.append(1)
    return g, gscale


def _tr_step(S, Vt, uTb, delta):
    """Minimiser of ||A d - b|| subject to ||d|| <= delta, from the thin SVD of A.

    ``d(lam) = V diag(S / (S^2 + lam)) U^T b``; lam = 0 (the minimum-norm Gauss-Newton step) when
    that fits, otherwise lam > 0 from ``||d(lam)|| = delta`` by bisection on log(lam).
    """
    tol_s = 1e-13 * (S[0] if S.size else 0.0)
    inv = np.where(S > tol_s, 1.0 / np.where(S > tol_s, S, 1.0), 0.0)
    d = Vt.T @ (inv * uTb)
    if not np.isfinite(delta) or np.linalg.norm(d) <= delta:
        return d

    def step(lam):
        return Vt.T @ (S / (S**2 + lam) * uTb)

    lo_l, hi_l = 1e-30, max(float(S[0]) ** 2, 1e-300) * 1e12
    for _ in range(200):
        mid = math.sqrt(lo_l * hi_l)
        if np.linalg.norm(step(mid)) > delta:
            lo_l = mid
        else:
            hi_l = mid
        if hi_l / lo_l < 1 + 1e-10:
            break
    return step(hi_l)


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
    """

    def __init__(self, model, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
                 prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
                 hessian: str = "gauss-newton", plume_threshold: float | None = 5.0,
                 ipopt_options: Mapping | None = None) -> None:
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
        c, dc = m.jacobian_function(q, z * s, wind)
        r = sw * (y - c)
        dr_dz = -sw * dc * s.T
        args, names = [q, z, s, wind, y, sw], ["q", "z", "s", "wind", "y", "sw"]
        # one sample each; CasADi maps them over horizontally stacked samples when called
        self._res = ca.Function("nls_residual", args, [r], names, ["r"])
        self._resjac = ca.Function("nls_residual_jacobian", args, [r, dr_dz], names, ["r", "dr_dz"])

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
                "ipopt.acceptable_tol": 1e-10, "error_on_fail": False}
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
    def _eval(self, z, s, data, jac: bool):
        qT, y, sw = data
        if jac:
            r, J = self._resjac(qT, z, s, self.wind, y, sw)
            n = qT.shape[1]
            return (np.asarray(r).reshape(-1),
                    np.asarray(J).reshape(self.model.n_params, n, order="F").T)
        return np.asarray(self._res(qT, z, s, self.wind, y, sw)).reshape(-1), None

    def _prior_terms(self, s):
        """Square-root factor R of the scaled prior information and the scaled mean."""
        P = s[:, None] * self._prior_info * s[None, :]
        lam, V = np.linalg.eigh(P)
        keep = lam > 1e-14 * max(lam.max(), 1.0) if lam.size else lam > 0
        R = (np.sqrt(lam[keep])[:, None] * V[:, keep].T)
        return R, self._prior_mean / s

    def _cost(self, r, z, R, mz) -> float:
        rp = R @ (z - mz)
        return 0.5 * (float(r @ r) + float(rp @ rp))

    # -------------------------------------------------------------- the fit
    def fit(self, q, y, theta0) -> Estimate:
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

        Returns
        -------
        Estimate
            ``success=False`` with a message when the solver fails (it does not raise).

        Raises
        ------
        ConfigError
            Bad shapes, an inadmissible ``theta0``, or fewer finite samples than parameters.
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
        if n_dropped:
            warnings.warn(f"fit: dropped {n_dropped} of {y.size} samples with NaN or inf values",
                          RuntimeWarning, stacklevel=2)
        q, y = q[keep], y[keep]
        sig = sig[keep] if sig.ndim else np.full(y.size, float(sig))
        n = y.size
        if n < p:
            raise ConfigError(f"fit needs at least {p} finite samples (one per parameter "
                              f"{list(m.param_names)}), got {n}")
        theta0 = m.check_theta(theta0, name="theta0")
        s = self.scale if self.scale is not None else parameter_scale(m, theta0)
        lo, hi = self.lower.copy(), self.upper.copy()
        if self.plume_threshold is not None and "t0" in m.param_names:
            it0 = m.param_names.index("t0")
            hi[it0] = min(hi[it0], t0_upper_bound(q, y, sig, threshold=self.plume_threshold))
            if not lo[it0] < hi[it0]:
                raise ConfigError(f"bounds for t0 ({lo[it0]}, {self.upper[it0]}) leave no release time "
                                  f"before the first sample that sees the plume (t0 <= {hi[it0]:g})")
        theta_start = np.clip(theta0, lo, hi)
        if not m.is_admissible(theta_start):
            raise ConfigError(f"theta0 clipped into the bounds is not admissible: {theta_start.tolist()}")
        data = (np.ascontiguousarray(q.T), y.reshape(1, -1), (1.0 / sig).reshape(1, -1))
        try:
            if self.method == "ipopt":
                z, n_iter, ok, msg = self._solve_ipopt(theta_start / s, s, lo, hi, data)
            else:
                z, n_iter, ok, msg = self._solve_gn(theta_start / s, s, lo / s, hi / s, data,
                                                    lm=self.method == "levenberg-marquardt")
        except (RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            z, n_iter, ok, msg = theta_start / s, 0, False, f"solver failed: {exc}"
        return self._result(z, s, data, n_iter, ok, msg, n, n_dropped)

    def _result(self, z, s, data, n_iter, ok, msg, n, n_dropped) -> Estimate:
        m = self.model
        p = m.n_params
        theta = z * s
        R, mz = self._prior_terms(s)
        r, J = self._eval(z, s, data, jac=True)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            ok, msg = False, msg + "; non-finite residuals at the result"
            r = np.nan_to_num(r)
            J = np.nan_to_num(J)
        cost = self._cost(r, z, R, mz)
        Pz = s[:, None] * self._prior_info * s[None, :]
        Fz_data = J.T @ J
        cov_z = crlb(Fz_data + Pz)
        cov = s[:, None] * cov_z * s[None, :]
        ratio = float(r @ r) / (n - p) if n > p else np.inf
        if np.isfinite(ratio) and ratio > 0:
            cov_res = s[:, None] * crlb(Fz_data / ratio + Pz) * s[None, :]
        else:
            cov_res = np.full((p, p), np.inf)
        fim = (Fz_data + Pz) / (s[:, None] * s[None, :])
        return Estimate(theta=theta, covariance=cov, covariance_residual=cov_res, success=bool(ok),
                        message=msg, n_iter=int(n_iter), cost=cost, method=self.method,
                        n_samples=int(n), n_dropped=int(n_dropped), param_names=m.param_names,
                        fim=0.5 * (fim + fim.T))

    def _admissible(self, z, s, lo, hi) -> bool:
        return bool(np.all(z >= lo) and np.all(z <= hi) and self.model.is_admissible(z * s))

    def _solve_gn(self, z, s, lo, hi, data, *, lm: bool):
        """Gauss–Newton (line search) or Levenberg–Marquardt in scaled parameters."""
        R, mz = self._prior_terms(s)
        r, J = self._eval(z, s, data, jac=True)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return z, 0, False, "non-finite residual or Jacobian at the start"
        cost = self._cost(r, z, R, mz)
        lam, nu = None, 2.0
        delta = max(float(np.linalg.norm(z)), 1.0)
        tiny = np.finfo(float).tiny
        for it in range(1, self.max_iter + 1):
            A = np.vstack([J, R]) if R.size else J
            b = -np.concatenate([r, R @ (z - mz)]) if R.size else -r
            grad = A.T @ (-b)
            # in noise stds: when the predicted concentration and its change per relative
            # change of any parameter stay below 1e-6 of the noise at every sample, the
            # predicted plume misses the samples and the cost is flat
            c_w = data[2].ravel() * data[1].ravel() - r
            if np.max(np.abs(c_w)) <= 1e-6 and np.max(np.abs(J)) <= 1e-6:
                return z, it - 1, False, ("the model predicts nothing at the samples (zero "
                                          "Jacobian): the start does not see the plume; try "
                                          "global_start")
            if np.max(np.abs(grad)) <= 1e-14 * (1.0 + cost):
                return z, it - 1, True, "converged: gradient zero"
            if not lm:
                # Gauss-Newton step inside a trust region (scaled inf-norm-free 2-norm radius
                # delta): the J^T J model is only trusted near z (Moré's recipe).
                U, S, Vt = np.linalg.svd(A, full_matrices=False)
                uTb = U.T @ b
                accepted = False
                for _ in range(60):
                    dz = _tr_step(S, Vt, uTb, delta)
                    zt = np.clip(z + dz, lo, hi)
                    ct = np.inf
                    if self._admissible(zt, s, lo, hi):
                        rt, _ = self._eval(zt, s, data, jac=False)
                        if np.all(np.isfinite(rt)):
                            ct = self._cost(rt, zt, R, mz)
                    dzt = zt - z
                    pred = -(grad @ dzt) - 0.5 * float(np.sum((A @ dzt) ** 2))
                    rho = (cost - ct) / pred if pred > 0 else -np.inf
                    nrm = float(np.linalg.norm(dz))
                    if rho < 0.25:
                        delta = 0.25 * nrm
                    elif rho > 0.75 and nrm >= 0.95 * delta:
                        delta = min(2.0 * delta, 1e6)
                    if ct < cost and rho > 1e-4:
                        accepted = True
                        break
                    if delta <= 1e-14 * (1.0 + np.linalg.norm(z)):
                        break
                if not accepted:
                    gn = _tr_step(S, Vt, uTb, np.inf)
                    pred = 0.5 * float(np.sum((A @ gn) ** 2))
                    if pred <= 10 * self.tol * max(cost, tiny):
                        return z, it - 1, True, "converged: no further decrease possible"
                    return z, it - 1, False, "trust region collapsed without decreasing the cost"
            else:
                JtJ = A.T @ A
                # Levenberg's damping lam * I in the scaled parameters (they are all of order
                # one, which is what the scaling is for); lam starts at 1e-3 max diag(J^T J)
                # (Nielsen) and follows his gain-ratio rule.
                dd = np.ones(JtJ.shape[0])
                if lam is None:
                    lam = 1e-3 * max(float(np.max(np.diag(JtJ))), tiny)
                accepted = False
                for _ in range(60):
                    dz = np.linalg.solve(JtJ + lam * np.diag(dd), -grad)
                    zt = np.clip(z + dz, lo, hi)
                    ct = np.inf
                    if self._admissible(zt, s, lo, hi):
                        rt, _ = self._eval(zt, s, data, jac=False)
                        if np.all(np.isfinite(rt)):
                            ct = self._cost(rt, zt, R, mz)
                    dzt = zt - z
                    pred = -(grad @ dzt) - 0.5 * float(np.sum((A @ dzt) ** 2))
                    if ct < cost and pred > 0:
                        rho = (cost - ct) / pred
                        lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                        nu = 2.0
                        accepted = True
                        break
                    lam *= nu
                    nu *= 2.0
                    if lam > 1e16:
                        break
                if not accepted:
                    gn = np.linalg.lstsq(A, b, rcond=1e-13)[0]
                    pred = 0.5 * float(np.sum((A @ gn) ** 2))
                    if pred <= 10 * self.tol * max(cost, tiny):
                        return z, it - 1, True, "converged: no further decrease possible"
                    return z, it - 1, False, "Levenberg-Marquardt could not decrease the cost"
            step = zt - z
            dcost = cost - ct
            z, cost = zt, ct
            r, J = self._eval(z, s, data, jac=True)
            if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
                return z, it, False, "non-finite residual or Jacobian"
            small_step = np.max(np.abs(step)) <= 1e-4 * (1.0 + np.max(np.abs(z)))
            if (dcost <= self.tol * max(cost, tiny) and small_step) or \
                    np.max(np.abs(step)) <= 1e-12 * (1.0 + np.max(np.abs(z))):
                return z, it, True, "converged"
        return z, self.max_iter, False, f"no convergence in max_iter={self.max_iter} iterations"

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
        sol = solver(x0=z0, p=par, lbx=lo / s, ubx=hi / s, lbg=lbg, ubg=np.full(ng, np.inf))
        stats = solver.stats()
        z = np.asarray(sol["x"]).reshape(-1)
        ok = bool(stats.get("success", False))
        msg = str(stats.get("return_status", ""))
        if not self.model.is_admissible(z * s):
            return z0, int(stats.get("iter_count", 0)), False, f"ipopt ended inadmissible ({msg})"
        return z, int(stats.get("iter_count", 0)), ok, msg


def fit(model, q, y, theta0, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
        prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
        **options) -> Estimate:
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

    Returns
    -------
    Estimate

    Notes
    -----
    Inside a loop, make one :class:`Estimator` and call its ``fit``: this function builds the
    graphs every time it is called.
    """
    est = Estimator(model, wind=wind, noise_std=noise_std, method=method, bounds=bounds,
                    prior=prior, max_iter=max_iter, tol=tol, scale=scale, **options)
    return est.fit(q, y, theta0)
