"""The plume-model object: a symbolic CasADi expression with exact sensitivities.

A :class:`PlumeModel` holds two SX functions built once by :func:`build_model`, ``plume(q, theta,
wind) -> c`` and ``plume_jac(q, theta, wind) -> (c, dc_dtheta)``: callable numerically (mapped
over stacked columns), embedded in MX or SX graphs by the planners, and exported as C.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from optsample.errors import ConfigError

__all__ = ["PlumeModel", "build_model", "did_you_mean"]


def did_you_mean(value: object, choices: Sequence[str]) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``choices`` to ``value``, or ``""``."""
    close = difflib.get_close_matches(str(value), list(choices), n=1, cutoff=0.5)
    return f"; did you mean {close[0]!r}?" if close else ""


#: A model's symbolic body: (q, theta, wind) SX columns -> SX scalar.
Expression = Callable[[ca.SX, ca.SX, ca.SX], ca.SX]
#: A model's admissibility check on theta: returns an error message, or None when admissible.
ThetaCheck = Callable[[np.ndarray, Sequence[str]], "str | None"]


@dataclass(frozen=True, eq=False)
class PlumeModel:
    """A locally averaged plume model with exact (AD) sensitivities.

    Attributes
    ----------
    name : str
        Registry name, e.g. ``"advection-diffusion-2d"``.
    param_names : tuple of str
        Names of theta's entries, in order (2-D impulse response: eq. (3.9)).
    q_names : tuple of str
        Names of a sample point's coordinates, ``("x", "y", "t")`` in 2-D (eq. (3.10)).
    wind_names : tuple of str
        Names of the known wind's components, ``("Vx", "Vy")`` (ignored by models without wind).
    function : casadi.Function
        ``plume(q, theta, wind) -> c``.
    jacobian_function : casadi.Function
        ``plume_jac(q, theta, wind) -> (c, dc_dtheta)``, ``dc_dtheta`` a ``(1, n_params)`` row.
    equation : str
        The thesis's equation number, or a description of where the form comes from.
    options : mapping
        The options the model was built with (e.g. ``{"normalisation": "thesis"}``).
    typical_scale : (n_params,) array
        Typical magnitudes of the parameters (solver scaling when no better reference is given).
    """

    name: str
    param_names: tuple[str, ...]
    q_names: tuple[str, ...]
    wind_names: tuple[str, ...]
    function: ca.Function
    jacobian_function: ca.Function
    equation: str
    options: Mapping[str, object] = field(default_factory=dict)
    typical_scale: np.ndarray = field(default_factory=lambda: np.ones(0))
    description: str = ""
    _check: ThetaCheck | None = field(default=None, repr=False)

    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return len(self.param_names)

    @property
    def q_dim(self) -> int:
        """Coordinates of one sample point (3 in 2-D: x, y, t)."""
        return len(self.q_names)

    @property
    def wind_dim(self) -> int:
        """Components of the known wind."""
        return len(self.wind_names)

    def theta_array(self, theta: np.ndarray | Mapping[str, float], *, name: str = "theta"
                    ) -> np.ndarray:
        """``theta`` as a float array in ``param_names`` order; a dict is keyed by name.

        Raises
        ------
        ConfigError
            On a wrong length, an unknown or missing name, or a non-finite value.
        """
        if isinstance(theta, Mapping):
            unknown = [k for k in theta if k not in self.param_names]
            if unknown:
                raise ConfigError(
                    f"{name} has unknown parameter {unknown[0]!r}; expected names "
                    f"{list(self.param_names)}")
            missing = [k for k in self.param_names if k not in theta]
            if missing:
                raise ConfigError(f"{name} is missing parameter {missing[0]!r}")
            arr = np.array([float(theta[k]) for k in self.param_names])
        else:
            arr = np.asarray(theta, dtype=float).reshape(-1)
            if arr.size != self.n_params:
                raise ConfigError(
                    f"{name} must have {self.n_params} entries {list(self.param_names)}, "
                    f"got {arr.size}")
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ConfigError(f"{name}.{self.param_names[i]} must be finite, got {arr[i]}")
        return arr

    def check_theta(self, theta: np.ndarray | Mapping[str, float], *, name: str = "theta"
                    ) -> np.ndarray:
        """Validate ``theta`` (shape, finiteness, admissibility) and return it as an array.

        Raises
        ------
        ConfigError
            When theta is not admissible, e.g. a dispersion tensor that is not positive definite;
            the message names the value.
        """
        arr = self.theta_array(theta, name=name)
        if self._check is not None:
            msg = self._check(arr, self.param_names)
            if msg is not None:
                raise ConfigError(f"{name}: {msg}")
        return arr

    def is_admissible(self, theta: np.ndarray) -> bool:
        """True when ``theta`` is finite and passes the model's admissibility check."""
        theta = np.asarray(theta, dtype=float).reshape(-1)
        if theta.size != self.n_params or not np.all(np.isfinite(theta)):
            return False
        return self._check is None or self._check(theta, self.param_names) is None

    def _q_array(self, q: np.ndarray) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.ndim == 1:
            arr = arr.reshape(1, -1)
        if arr.ndim != 2 or arr.shape[1] != self.q_dim:
            raise ConfigError(
                f"q must be an (n, {self.q_dim}) array of {list(self.q_names)}, "
                f"got shape {np.shape(q)}")
        return arr

    def _wind_array(self, wind: np.ndarray | None) -> np.ndarray:
        if wind is None:
            return np.zeros(self.wind_dim)
        arr = np.asarray(wind, dtype=float).reshape(-1)
        if arr.size != self.wind_dim:
            raise ConfigError(
                f"wind must have {self.wind_dim} entries {list(self.wind_names)}, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"wind must be finite, got {arr.tolist()}")
        return arr

    def value(self, q: np.ndarray, theta: np.ndarray | Mapping[str, float],
              wind: np.ndarray | None = None) -> np.ndarray:
        """Concentration at the sample points.

        Parameters
        ----------
        q : (n, q_dim) array
            Sample points ``[x, y, t]`` in m, m, s (eq. (3.10)); ``(n, 4)`` in 3-D.
        theta : (n_params,) array or dict
            Parameters in ``param_names`` order (eq. (3.9)).
        wind : (wind_dim,) array, optional
            Known mean wind ``[Vx, Vy]`` in m/s (zero when omitted).

        Returns
        -------
        (n,) array
            Concentration, zero at ``t <= t0``.
        """
        qa = self._q_array(q)
        th = self.check_theta(theta)
        w = self._wind_array(wind)
        if qa.shape[0] == 0:
            return np.zeros(0)
        return np.asarray(self.function(qa.T, th, w)).reshape(-1)

    def value_and_jacobian(self, q: np.ndarray, theta: np.ndarray | Mapping[str, float],
                           wind: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Concentration ``(n,)`` and its sensitivities ``(n, n_params)`` (exact, by AD)."""
        qa = self._q_array(q)
        th = self.check_theta(theta)
        w = self._wind_array(wind)
        n = qa.shape[0]
        if n == 0:
            return np.zeros(0), np.zeros((0, self.n_params))
        c, jac = self.jacobian_function(qa.T, th, w)
        c = np.asarray(c).reshape(-1)
        jac = np.asarray(jac).reshape(self.n_params, n, order="F").T
        return c, jac

    def jacobian(self, q: np.ndarray, theta: np.ndarray | Mapping[str, float],
                 wind: np.ndarray | None = None) -> np.ndarray:
        """Sensitivities ``dC/dtheta`` at the sample points, ``(n, n_params)`` (exact, by AD)."""
        return self.value_and_jacobian(q, theta, wind)[1]

    def __repr__(self) -> str:
        opts = ", ".join(f"{k}={v!r}" for k, v in self.options.items())
        return f"PlumeModel({self.name!r}{', ' + opts if opts else ''})"


def build_model(*, name: str, param_names: Sequence[str], q_names: Sequence[str],
                wind_names: Sequence[str], expression: Expression, equation: str,
                typical_scale: Sequence[float], options: Mapping[str, object] | None = None,
                check: ThetaCheck | None = None, description: str = "") -> PlumeModel:
    """Build the CasADi functions of a model from its symbolic body, once."""
    q = ca.SX.sym("q", len(q_names))
    theta = ca.SX.sym("theta", len(param_names))
    wind = ca.SX.sym("wind", len(wind_names))
    c = expression(q, theta, wind)
    fn = ca.Function("plume", [q, theta, wind], [c], ["q", "theta", "wind"], ["c"])
    jac = ca.Function("plume_jac", [q, theta, wind], [c, ca.jacobian(c, theta)],
                      ["q", "theta", "wind"], ["c", "dc_dtheta"])
    return PlumeModel(
        name=name, param_names=tuple(param_names), q_names=tuple(q_names),
        wind_names=tuple(wind_names), function=fn, jacobian_function=jac, equation=equation,
        options=dict(options or {}), typical_scale=np.asarray(typical_scale, dtype=float),
        description=description, _check=check)
