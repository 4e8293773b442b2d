"""The receding-horizon NLP, built once: CasADi graph, parameter layout, bounds, solvers.

:class:`HorizonProblem` is what :class:`~optsample.planning.horizon.HorizonPlanner` solves
(the NLP: docs/horizon.md). What changes between steps is a parameter
(:meth:`HorizonProblem.parameter_layout`, :meth:`HorizonProblem.parameters`); the bounds enter as
``lbg``/``ubg`` (:meth:`HorizonProblem.constraint_bounds`). Named graphs: ``rhc_eval(u, p) ->
(logdet, effort, g, states, q)`` and the ``nlpsol`` Functions.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from optsample.errors import ConfigError
from optsample.estimation import fim_expression, logdet_expression, parameter_scale, scale_fim
from optsample.estimation.ldl import ldl
from optsample.planning.horizon_settings import SOLVERS, HorizonSettings
from optsample.robots.formation import Formation
from optsample.robots.unicycle import unicycle_step, unicycle_step_rk4

__all__ = ["HorizonProblem", "gauss_newton_logdet_hessian"]

#: Constraint violation (m, or m^2 for no-fly zones) accepted as feasible.
FEAS_TOL = 1e-6
#: Relative (and absolute, m) slack on the reach k v_max Ts when dropping unreachable bounds.
_REACH_SLACK = 1e-3
#: sqpmethod's ``convexify_margin``: smallest eigenvalue of the convexified Hessian.
_CONVEXIFY_MARGIN = 1e-6
#: sqpmethod's ``max_iter_eig`` for the eigen-* convexifications (see solver_function).
_MAX_ITER_EIG = 2000


def gauss_newton_logdet_hessian(F, u):
    """Gauss--Newton (Fisher-metric) Hessian of ``-log det F(u)``: PSD by construction.

    ``H_ij = tr(F^-1 dF_i F^-1 dF_j)`` written as ``C^T C`` (derivation in docs/horizon.md); the
    term ``-tr(F^-1 d2F_ij)`` of the exact Hessian is left out.

    Parameters
    ----------
    F : casadi SX (p, p), symmetric positive definite for every ``u`` (only its lower triangle is
        read).
    u : casadi SX (n,) the decision variables.

    Returns
    -------
    casadi SX (n, n), ``C^T C``.
    """
    p, n = int(F.shape[0]), int(u.numel())
    low = [(i, j) for j in range(p) for i in range(j, p)]
    J = ca.jacobian(ca.vertcat(*[F[i, j] for i, j in low]), u)  # (p(p+1)/2, n)
    L, d = ldl(F)  # F = L diag(d) L^T, the factorisation of logdet_expression
    # Linv = L^-1 (unit lower-triangular), by forward substitution column by column
    Linv = [[ca.SX(0)] * p for _ in range(p)]
    for c in range(p):
        Linv[c][c] = ca.SX(1)
        for i in range(c + 1, p):
            acc = ca.SX(0)
            for k in range(c, i):
                acc = acc - L[i][k] * Linv[k][c]
            Linv[i][c] = acc
    M = ca.SX(p, p)
    for i in range(p):
        inv_sd = 1 / ca.sqrt(d[i])
        for c in range(i + 1):
            M[i, c] = Linv[i][c] * inv_sd
    root2 = float(np.sqrt(2.0))
    cols = []
    for col in range(n):
        A = ca.SX(p, p)
        for r, (i, j) in enumerate(low):
            A[i, j] = J[r, col]
            if i != j:
                A[j, i] = J[r, col]
        Bm = M @ A @ M.T
        cols.append(ca.vertcat(*[Bm[i, j] * (1.0 if i == j else root2) for i, j in low]))
    C = ca.horzcat(*cols)
    return C.T @ C


class HorizonProblem:
    """The horizon NLP of one model, formation and settings, built once.

    Parameters
    ----------
    model : PlumeModel
    formation : Formation
    settings : HorizonSettings

    Attributes
    ----------
    radius : float
        The formation's radius ``max_i |o_i|``, m.
    wind : (wind_dim,) array
        The default known wind, m/s.
    n_samples : int
        S, the parameter samples the NLP carries (1 for the local criterion).
    """

    def __init__(self, model, formation: Formation, settings: HorizonSettings,
                 n_samples: int = 1) -> None:
        self.model = model
        self.formation = formation
        self.settings = settings
        self.n_samples = int(n_samples)
        self.radius = float(np.max(np.linalg.norm(formation.offsets, axis=1)))
        w = settings.wind
        self.wind = np.zeros(model.wind_dim) if w is None else w
        if self.wind.size != model.wind_dim:
            raise ConfigError(f"wind must have {model.wind_dim} entries, got {self.wind.size}")
        graph = self._graph(ca.SX)
        self._nlp = graph["nlp"]
        self._hess_parts = graph["hess_parts"]
        self._n_g = int(self._nlp["g"].shape[0])
        U, P = self._nlp["x"], self._nlp["p"]
        self._eval = ca.Function("rhc_eval", [U, P], graph["eval"],
                                 ["u", "p"], ["logdet", "effort", "g", "states", "q"])
        self._solvers: dict[str, ca.Function] = {}

    @property
    def n_params(self) -> int:
        return self.model.n_params

    @property
    def n_agents(self) -> int:
        return self.formation.n_agents

    def parameter_layout(self) -> dict[str, tuple[int, int]]:
        """Slices ``{name: (start, stop)}`` of the NLP parameter vector ``p``.

        ``theta`` (p), ``scale`` (p), ``fim_past`` (p*p, scaled FIM of the samples so far,
        column-major, regularisation not included), ``state`` (3: centre X, Y in m, heading in
        rad), ``t`` (1, s: time of the latest sample), ``wind`` (wind_dim, m/s), ``u_prev``
        (2: last applied [v, omega]), ``formation_heading`` (1, rad: the orientation of the
        formation's offsets when ``formation_rotation="fixed"``; unused otherwise).
        """
        p = self.n_params
        S = self.n_samples
        sizes = [("theta", p * S), ("scale", p), ("fim_past", p * p * S), ("state", 3), ("t", 1),
                 ("wind", self.model.wind_dim), ("u_prev", 2), ("formation_heading", 1)]
        out, k = {}, 0
        for key, n in sizes:
            out[key] = (k, k + n)
            k += n
        return out

    def _graph(self, sym) -> dict:
        """The NLP's expressions in ``sym`` (``casadi.SX``: every operation inlined, what the
        Python solvers use; ``casadi.MX``: the model's Jacobian stays one mapped Function, so the
        derivatives CasADi generates from it are small (the C export, ``graph="mx"``))."""
        st = self.settings
        N, p, S = st.horizon, self.n_params, self.n_samples
        layout = self.parameter_layout()
        P = sym.sym("p", layout["formation_heading"][1])

        def part(key):
            a, b = layout[key]
            return P[a:b]

        theta, fims = part("theta"), part("fim_past")
        thetas = [theta[k * p:(k + 1) * p] for k in range(S)]
        F_pasts = [ca.reshape(fims[k * p * p:(k + 1) * p * p], p, p) for k in range(S)]
        U = sym.sym("u", 2 * N)  # [v_1, omega_1, ..., v_N, omega_N]
        X, Q = self._rollout(U, part("state"), part("t"), part("formation_heading"))
        logdet, F_tot = self._criterion(sym, Q, thetas, F_pasts, part("scale"), part("wind"))
        effort = st.effort_weight / N * (ca.sumsqr(U[0::2] / st.v_max)
                                         + ca.sumsqr(U[1::2] / st.omega_max))
        g = [ca.vec(X[1:, 0:2].T)]  # region: X_1, Y_1, X_2, ... (2N)
        for z in st.no_fly:
            g.append((X[1:, 0] - z.x) ** 2 + (X[1:, 1] - z.y) ** 2)
        if st.accel_max is not None or st.omega_accel_max is not None:
            g.append(U - ca.vertcat(part("u_prev"), U[:-2]))
        G = ca.vertcat(*g)
        return {"nlp": {"x": U, "p": P, "f": -(logdet - effort), "g": G},
                "hess_parts": (U, P, F_tot, effort), "eval": [logdet, effort, G, X, Q]}

    def _rollout(self, U, state0, t0, psi_f):
        """The centre's states ``X`` (N + 1, 3) under the controls ``U`` and the formation's
        sample points ``Q`` (N * n_agents, 3) of ``[x, y, t]``, (4.8) and (5.1)."""
        st = self.settings
        step = unicycle_step if st.discretisation == "exact" else unicycle_step_rk4
        offsets = self.formation.offsets
        x = state0
        states, q_rows = [x], []
        for k in range(st.horizon):
            x = step(x, U[2 * k:2 * k + 2], st.Ts)
            states.append(x)
            psi = x[2] if st.formation_rotation == "heading" else psi_f
            c, s = ca.cos(psi), ca.sin(psi)
            tk = t0 + (k + 1) * st.Ts
            for i in range(self.n_agents):
                ox, oy = float(offsets[i, 0]), float(offsets[i, 1])
                q_rows.append(ca.horzcat(x[0] + c * ox - s * oy, x[1] + s * ox + c * oy, tk))
        return ca.horzcat(*states).T, ca.vertcat(*q_rows)

    def _criterion(self, sym, Q, thetas, F_pasts, scale, wind):
        """The maximised log det (the local one, or the robust ED / smoothed maximin over the
        S samples) and the estimate's total FIM ``F_past + delta I + sum_k F_k``."""
        st, p, S = self.settings, self.n_params, self.n_samples
        F_tots = [0.5 * (Fp + Fp.T) + st.regularisation * sym.eye(p)
                  + fim_expression(self.model, Q, th, wind, noise_std=st.noise_std, scale=scale)
                  for th, Fp in zip(thetas, F_pasts)]
        if sym is ca.SX:
            lds = [logdet_expression(F) for F in F_tots]
        else:  # one SX Function of the 7 x 7 matrix: its derivatives stay small functions too
            Fs = ca.SX.sym("F", p, p)
            ld_fn = ca.Function("rhc_logdet", [Fs], [logdet_expression(Fs)])
            lds = [ld_fn(F) for F in F_tots]
        if S == 1:
            return lds[0], F_tots[0]
        if st.criterion == "ED":
            return sum(lds) / S, F_tots[0]
        # smoothed minimum, shifted by the estimate's log det (docs/robust.md)
        acc = sum(ca.exp(-st.smoothing * (ld - lds[0])) for ld in lds) / S
        return lds[0] - ca.log(acc) / st.smoothing, F_tots[0]

    def solver_function(self, solver: str = "sqpmethod", *, name: str | None = None,
                        graph: str = "sx", hessian: str | None = None) -> ca.Function:
        """The CasADi ``nlpsol`` Function of this planner's NLP (built once per solver, cached).

        Parameters
        ----------
        solver : {"ipopt", "sqpmethod"}
            ``"sqpmethod"`` uses ``qrqp`` for its QPs (exact Hessian, regularised): the combination
            the C export can carry whole (export it as ``osm_rhc``).
        name : str, optional
            The Function's name (default ``"rhc_ipopt"`` / ``"rhc_sqp"``).
        graph : {"sx", "mx"}
            ``"sx"`` (default, fastest from Python) inlines every operation; ``"mx"`` keeps the
            model's Jacobian as one mapped Function, for a small generated Hessian (the C
            export's ``osm_rhc``). The same NLP up to rounding.
        hessian : str, optional
            sqpmethod's Hessian strategy (default the settings' ``sqp_hessian``).

        Returns
        -------
        casadi.Function
            ``(x0[2N], p[P], lbx, ubx, lbg, ubg, lam_x0, lam_g0) -> (x, f, g, lam_x, lam_g, lam_p)``
            with ``x = [v_1, omega_1, ..., v_N, omega_N]``, ``p`` laid out as
            :meth:`parameter_layout` (fill it with :meth:`parameters`), ``f = -(log det - effort)``,
            bounds from :meth:`control_bounds` and :meth:`constraint_bounds`; sqpmethod's ``lam_p`` is
            NaN (not computed).
        """
        st = self.settings
        hessian = hessian or st.sqp_hessian
        if solver not in SOLVERS:
            raise ConfigError(f"solver must be one of {list(SOLVERS)}, got {solver!r}")
        if graph not in ("sx", "mx"):
            raise ConfigError(f"graph must be 'sx' or 'mx', got {graph!r}")
        key = (f"{solver}:{name}:{graph}"
               + (f":{hessian}" if solver == "sqpmethod" else ""))
        if key in self._solvers:
            return self._solvers[key]
        if solver == "ipopt":
            opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                    "ipopt.max_iter": st.max_iter, "ipopt.tol": 1e-6,
                    "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
                    # every solve starts near a solution (the shifted previous plan): a small
                    # initial barrier parameter saves about a third of the iterations
                    "ipopt.mu_init": 1e-3,
                    "error_on_fail": False}
        else:
            opts = {"qpsol": "qrqp", "print_time": False, "print_header": False,
                    "print_iteration": False, "print_status": False,
                    "qpsol_options": {"print_iter": False, "print_header": False,
                                      "print_info": False, "error_on_fail": False},
                    "max_iter": st.max_iter, "tol_pr": 1e-6, "tol_du": 1e-6,
                    "calc_lam_p": False,
                    "error_on_fail": False}
            if hessian == "gauss-newton":
                opts["hess_lag"] = self._gauss_newton_function()
            elif hessian == "limited-memory":
                opts["hessian_approximation"] = "limited-memory"
            else:
                opts.update({"convexify_strategy": hessian,
                             "convexify_margin": _CONVEXIFY_MARGIN,
                             # the default 200 QR sweeps run out at N = 10 (docs/horizon.md)
                             "max_iter_eig": _MAX_ITER_EIG})
        if st.jit:
            # compile the NLP's functions (the Hessian of the Lagrangian dominates a solve) to C
            opts.update({"jit": True, "compiler": "shell",
                         "jit_options": {"flags": ["-O1"], "verbose": False}})
        opts.update(st.solver_options.get(solver, {}))
        nlp = self._nlp if graph == "sx" else self._graph(ca.MX)["nlp"]
        fn = ca.nlpsol(name or ("rhc_ipopt" if solver == "ipopt" else "rhc_sqp"), solver,
                       nlp, opts)
        self._solvers[key] = fn
        return fn

    def _gauss_newton_function(self) -> ca.Function:
        """sqpmethod's ``hess_lag``: ``lam_f`` times the Gauss--Newton Hessian of ``-log det``
        (:func:`gauss_newton_logdet_hessian`) plus the exact Hessian of the effort term; the
        constraints' curvature is left out. Symmetric PSD (dense ``2N x 2N``)."""
        U, P, F_tot, effort = self._hess_parts
        lam_f = ca.SX.sym("lam_f")
        lam_g = ca.SX.sym("lam_g", self._n_g)
        H = gauss_newton_logdet_hessian(F_tot, U) + ca.hessian(effort, U)[0]
        H = ca.densify(0.5 * (H + H.T))
        return ca.Function("rhc_hess_gn", [U, P, lam_f, lam_g], [lam_f * H],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def parameters(self, state, t: float, theta_hat, fim, *, wind=None, u_prev=None,
                   scale=None, formation_heading: float = 0.0, theta_samples=None,
                   fim_samples=None) -> np.ndarray:
        """The NLP parameter vector (layout :meth:`parameter_layout`).

        Parameters
        ----------
        state : (3,) centre [X, Y, psi] in m, m, rad.
        t : time of the latest sample, s.
        theta_hat : (p,) current estimate (eq. (3.9) order).
        fim : (p, p) FIM of the samples so far at ``theta_hat``, UNSCALED (it is scaled here).
        wind : (2,) m/s, default the planner's.
        u_prev : (2,) last applied [v, omega], default zeros.
        scale : (p,) parameter scale, default ``parameter_scale(model, theta_hat)``.
        formation_heading : orientation of the formation's offsets, rad (``"fixed"`` rotation).
        theta_samples, fim_samples : (S, p) and (S, p, p) unscaled, the robust criterion's
            parameter samples and the past samples' FIM at each (needed when S > 1).
        """
        p = self.n_params
        th = np.asarray(theta_hat, dtype=float).reshape(-1)
        if th.size != p:
            raise ConfigError(f"theta_hat must have {p} entries, got {th.size}")
        s = parameter_scale(self.model, th) if scale is None else np.asarray(scale, float)
        F = np.zeros((p, p)) if fim is None else np.asarray(fim, dtype=float)
        if F.shape != (p, p):
            raise ConfigError(f"fim must have shape ({p}, {p}), got {F.shape}")
        Fs = scale_fim(F, s)
        x0 = np.asarray(state, dtype=float).reshape(-1)
        if x0.size != 3:
            raise ConfigError(f"state must be [X, Y, heading], got {x0.size} entries")
        w = self.wind if wind is None else np.asarray(wind, dtype=float).reshape(-1)
        up = np.zeros(2) if u_prev is None else np.asarray(u_prev, dtype=float).reshape(-1)
        if self.n_samples > 1:
            if theta_samples is None or fim_samples is None:
                raise ConfigError(f"criterion {self.settings.criterion!r} needs theta_samples and "
                                  f"fim_samples ({self.n_samples} each)")
            ths = np.asarray(theta_samples, dtype=float)
            fss = np.asarray(fim_samples, dtype=float)
            if ths.shape != (self.n_samples, p) or fss.shape != (self.n_samples, p, p):
                raise ConfigError(f"theta_samples must be ({self.n_samples}, {p}) and fim_samples "
                                  f"({self.n_samples}, {p}, {p}), got {ths.shape} and {fss.shape}")
            th = ths.reshape(-1)
            Fvec = np.concatenate([scale_fim(Fk, s).reshape(-1, order="F") for Fk in fss])
        else:
            Fvec = Fs.reshape(-1, order="F")
        return np.concatenate([th, s, Fvec, x0, [float(t)], w, up, [float(formation_heading)]])

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lbx, ubx)`` of the controls, (2N,) each: ``+-v_max``, ``+-omega_max``."""
        st = self.settings
        ub = np.tile([st.v_max, st.omega_max], st.horizon)
        return -ub, ub

    def constraint_bounds(self, state, *, drop_unreachable: bool = True
                          ) -> tuple[np.ndarray, np.ndarray]:
        """``(lbg, ubg)`` of the region, no-fly and acceleration constraints for a start ``state``.

        A bound the start itself violates is relaxed to the start's value (docs/horizon.md). A
        region or no-fly bound of step ``k`` further from the start than ``k v_max Ts`` (the most
        the centre can travel) is returned as ``-inf``/``+inf``: it cannot be active, and
        ``qrqp`` cycles on such far rows (docs/horizon.md). ``drop_unreachable=False`` keeps
        every bound finite (the bounds the ``regularize`` retry is given).
        """
        st = self.settings
        N = st.horizon
        m = st.margin + self.radius
        x0, y0, x1, y1 = st.region
        cx, cy = float(state[0]), float(state[1])
        lo = np.array([min(x0 + m, cx), min(y0 + m, cy)])
        hi = np.array([max(x1 - m, cx), max(y1 - m, cy)])
        # |centre_k - centre_0| <= k v_max Ts, for the exact step and RK4 alike
        reach = (np.arange(1, N + 1) * st.v_max * st.Ts * (1.0 + _REACH_SLACK)
                 + _REACH_SLACK)[:, None]
        c = np.array([cx, cy])
        if not drop_unreachable:
            reach = np.full_like(reach, np.inf)
        lbg = [np.where(c - lo > reach, -np.inf, lo).reshape(-1)]
        ubg = [np.where(hi - c > reach, np.inf, hi).reshape(-1)]
        for z in st.no_fly:
            need = (z.radius + m) ** 2
            have = (cx - z.x) ** 2 + (cy - z.y) ** 2
            far = np.sqrt(have) - (z.radius + m) > reach[:, 0]
            lbg.append(np.where(far, -np.inf, min(need, have)))
            ubg.append(np.full(N, np.inf))
        if st.accel_max is not None or st.omega_accel_max is not None:
            a = np.inf if st.accel_max is None else st.accel_max * st.Ts
            b = np.inf if st.omega_accel_max is None else st.omega_accel_max * st.Ts
            lim = np.tile([a, b], N)
            lbg.append(-lim)
            ubg.append(lim)
        return np.concatenate(lbg), np.concatenate(ubg)

    def evaluate(self, controls, params) -> dict:
        """Objective parts, constraints and rollout of ``controls`` ((N, 2) or (2N,)) at ``params``."""
        u = np.asarray(controls, dtype=float).reshape(-1)
        out = self._eval(u, params)
        return {"logdet": float(out[0]), "effort": float(out[1]),
                "g": np.asarray(out[2]).reshape(-1), "states": np.asarray(out[3]),
                "q": np.asarray(out[4])}

    def violation(self, g, lbg, ubg) -> float:
        if g.size == 0:
            return 0.0
        with np.errstate(invalid="ignore"):
            v = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
        return float(np.max(v))
