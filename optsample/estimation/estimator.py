"""The plain nonlinear least-squares estimator of eq. (6.1), reusable: :class:`Estimator`.

The cost is ``0.5 sum_i ((y_i - C(Q_i, theta)) / sigma_i)^2`` plus, with a :class:`Prior`,
``0.5 (theta - m)^T P (theta - m)``; the inverse FIM (6.2) at its minimiser is the Cramér–Rao
covariance (6.3). Methods ``"gauss-newton"`` and ``"levenberg-marquardt"``
(:func:`optsample.estimation.solver.least_squares`) or ``"ipopt"`` (CasADi ``nlpsol``), all in
scaled parameters ``z = theta / s``. The methods, admissibility and the IPOPT capacity padding
are discussed in docs/estimation.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.estimation.data import FitData, check_settings, fit_data, fit_start, parse_bounds
from optsample.estimation.fisher import parameter_scale
from optsample.estimation.kernels import BoundTerms, sample_terms
from optsample.estimation.lag import LagContext
from optsample.estimation.prior import Prior
from optsample.estimation.result import Estimate, estimate_at
from optsample.estimation.solver import Evaluation, least_squares
from optsample.solver_status import converged as solve_converged

__all__ = ["METHODS", "Estimator"]

METHODS = ("gauss-newton", "levenberg-marquardt", "ipopt")
_HESSIANS = ("gauss-newton", "exact")
#: Relative margin kept from the open boundary of the positive-definite cone (ipopt constraints).
_PD_MARGIN = 1e-8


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
        Compile the per-sample terms to C (:func:`optsample.jitcache.jit_or_vm`). ``None``
        (default): try, else the virtual machine; ``False``: never. ``compiled`` says which.
    """

    def __init__(self, model, *, wind=None, noise_std, method: str = "gauss-newton", bounds=None,
                 prior: Prior | None = None, max_iter: int = 100, tol: float = 1e-10, scale=None,
                 hessian: str = "gauss-newton", plume_threshold: float | None = 5.0,
                 ipopt_options: Mapping | None = None, jit: bool | None = None) -> None:
        if method not in METHODS:
            raise ConfigError(f"method must be one of {list(METHODS)}, got {method!r}")
        if hessian not in _HESSIANS:
            raise ConfigError(f"hessian must be one of {list(_HESSIANS)}, got {hessian!r}")
        self.noise_std = check_settings(noise_std, max_iter, tol)
        self.model = model
        self.method = method
        self.hessian = hessian
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.plume_threshold = plume_threshold
        self.wind = model._wind_array(wind)
        self.lower, self.upper = parse_bounds(model, bounds)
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

    @property
    def compiled(self) -> bool:
        """Whether the least-squares terms run compiled C (else CasADi's virtual machine)."""
        return sample_terms(self.model, self.jit)[1]

    def _check_scale(self, scale) -> np.ndarray:
        s = np.asarray(scale, dtype=float).reshape(-1)
        if s.size != self.model.n_params or not np.all(np.isfinite(s) & (s > 0)):
            raise ConfigError(f"scale must be {self.model.n_params} positive finite numbers, "
                              f"got {np.asarray(scale).tolist()}")
        return s

    def _build(self) -> None:
        m = self.model
        sample_terms(m, self.jit)  # compiled now, not at the first fit
        names = m.param_names
        d2 = ("Dxx", "Dyy", "Dxy")
        self._d2 = (tuple(names.index(k) for k in d2)
                    if set(d2) <= set(names) and "Dzz" not in names else None)

    def _residual(self) -> ca.Function:
        """``(q, z, s, wind, y, sw) -> sw (y - C(q, z s))``, one sample (for IPOPT's graph)."""
        m = self.model
        q = ca.SX.sym("q", m.q_dim)
        z = ca.SX.sym("z", m.n_params)
        s = ca.SX.sym("s", m.n_params)
        wind = ca.SX.sym("wind", m.wind_dim)
        y = ca.SX.sym("y")
        sw = ca.SX.sym("sw")  # 1 / sigma
        c = m.function(q, z * s, wind)
        return ca.Function("nls_residual", [q, z, s, wind, y, sw], [sw * (y - c)],
                           ["q", "z", "s", "wind", "y", "sw"], ["r"])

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
        res_map = self._residual().map("nls_residual_map", "serial", cap, [1, 2, 3], [])  # share z, s, wind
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
    def _objective(self, data: FitData, s: np.ndarray):
        """``(objective, flat)`` for :func:`~optsample.estimation.solver.least_squares`
        in scaled parameters: the data's terms (:class:`~optsample.estimation.kernels.BoundTerms`,
        or the lagged :class:`~optsample.estimation.lag.LagContext`) plus the prior. The
        Evaluation's ``info`` is ``(data cost, signal)``."""
        if data.lag is not None:
            terms = LagContext(self.model, data.q_all, data.lag, data.keep, data.y, data.sw, s,
                               self.wind)
        else:
            terms = BoundTerms(self.model, data.q, data.y, data.sw, s, self.wind, self.jit)
        p = s.size
        Pz = s[:, None] * self._prior_info * s[None, :]
        mz = None if self.prior is None else self._prior_mean / s

        def objective(z) -> Evaluation:
            out = terms.evaluate(z)
            c_data = float(out[0])
            H = out[1:1 + p * p].reshape(p, p)
            g = out[1 + p * p:1 + p * p + p]
            if mz is None:  # no prior: the same numbers as with P = 0, fewer numpy calls
                return Evaluation(c_data, 0.5 * (H + H.T), g, (c_data, float(out[-1])))
            dm = z - mz
            Pdm = Pz @ dm
            H = H + Pz
            return Evaluation(c_data + 0.5 * float(dm @ Pdm), 0.5 * (H + H.T), g + Pdm,
                              (c_data, float(out[-1])))

        n = data.n

        def flat(ev: Evaluation) -> str | None:
            # In noise stds: when the predicted concentration and its change per relative change
            # of any parameter stay below 1e-6 of the noise at every sample (sums below n 1e-12),
            # the predicted plume misses the samples and the cost is flat.
            if ev.info[1] <= n * 1e-12 and np.trace(ev.hessian - Pz) <= n * 1e-12:
                return ("the model predicts nothing at the samples (zero Jacobian): the start "
                        "does not see the plume; try global_start")
            return None

        return objective, flat

    def _solve(self, data: FitData, theta_start, s, lo, hi):
        """``(z, n_iter, success, message, objective at z or None)`` from ``theta_start``."""
        try:
            if self.method == "ipopt":
                return (*self._solve_ipopt(theta_start / s, s, lo, hi, data), None)
            objective, flat = self._objective(data, s)
            los, his = lo / s, hi / s
            res = least_squares(objective, theta_start / s, los, his, method=self.method,
                                admissible=lambda z: self._admissible(z, s, los, his),
                                max_iter=self.max_iter, tol=self.tol, flat=flat)
            return res.x, res.n_iter, res.success, res.message, res.at
        except (RuntimeError, np.linalg.LinAlgError, FloatingPointError) as exc:
            return theta_start / s, 0, False, f"solver failed: {exc}", None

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
        if lag is not None and self.method == "ipopt":
            raise ConfigError("method 'ipopt' has no lag model; expected 'gauss-newton' or "
                              "'levenberg-marquardt'")
        data = fit_data(m, q, y, self.noise_std, weights=weights, lag=lag)
        theta_start, lo, hi = fit_start(m, data, theta0, self.lower, self.upper,
                                        self.plume_threshold)
        s = self.scale if self.scale is not None else parameter_scale(m, theta0)  # of theta0, unclipped
        z, n_iter, ok, msg, at_z = self._solve(data, theta_start, s, lo, hi)
        return self._result(z, s, data, n_iter, ok, msg, at_z)

    def _result(self, z, s, data: FitData, n_iter, ok, msg, at_z=None) -> Estimate:
        """The Estimate at z; ``at_z`` is the objective at z when the solver has it (the same
        numbers a new evaluation would give: the same function at the same point)."""
        m = self.model
        if at_z is None:
            at_z = self._objective(data, s)[0](z)
        Pz = s[:, None] * self._prior_info * s[None, :]
        return estimate_at(z * s, at_z.hessian, Pz, s, cost=at_z.cost, data_cost=at_z.info[0],
                           dof=data.n - m.n_params, success=ok, message=msg, n_iter=int(n_iter),
                           method=self.method, n_samples=data.n, n_dropped=int(data.n_dropped),
                           param_names=m.param_names)

    def _admissible(self, z, s, lo, hi) -> bool:
        if not ((z >= lo).all() and (z <= hi).all()):
            return False
        if self._d2 is not None:  # 2-D dispersion tensor: the model's check, inlined (hot loop)
            i, j, k = self._d2
            dxx, dyy, dxy = z[i] * s[i], z[j] * s[j], z[k] * s[k]
            return bool(dxx > 0 and dyy > 0 and dxx * dyy - dxy * dxy > 0 and np.isfinite(z).all())
        return self.model.is_admissible(z * s)

    def _solve_ipopt(self, z0, s, lo, hi, data):
        qT, y, sw = np.ascontiguousarray(data.q.T), data.y, data.sw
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
        ok = solve_converged(stats)  # the one rule of optsample.solver_status
        if not self.model.is_admissible(z * s):
            return z0, int(stats.get("iter_count", 0)), False, f"ipopt ended inadmissible ({msg})"
        return z, int(stats.get("iter_count", 0)), ok, msg
