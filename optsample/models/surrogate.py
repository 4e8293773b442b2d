"""The Chapter 8 surrogate of an inlet plume: pi groups, Gaussian RBFs, similarity transform.

``Pi1 = C d nu / q0 = f(x / d, y / d, V d / nu, nu / D)`` (8.8), from the pi groups (8.1)-(8.7)
(:data:`DIMENSIONS`, :data:`PI_GROUPS`, exponent vectors of m, s, kg); ``f`` a sum of Gaussian RBFs
(:mod:`optsample.models.rbf`, (8.9)-(8.12)) with coefficients from the file
:mod:`optsample.surrogate_training` writes; room coordinates to the jet's by the similarity
transform (8.13)-(8.15) (:func:`to_local`). Planar inlet rate ``q0 = c_in V d^2``.

``theta = (x0, y0, direction, q0)``; ``d, V, nu, D`` are fixed options inside the training range.
With ``boundary`` (the room's outline) the inlet sits on the wall: ``theta = (s, q0, background)``
(:class:`Boundary`, :func:`boundary_point`). Main names: :func:`surrogate_model`,
:func:`surrogate` (the registered ``"surrogate"``), :func:`wall_jet_profiles`. Why these choices,
and the measured errors: ``docs/surrogate.md`` and ``docs/models.md``.
"""

from __future__ import annotations

import importlib.resources
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from optsample.checks import positive
from optsample.errors import ConfigError
from optsample.models.base import PlumeModel, build_model
from optsample.models.rbf import GaussianGrid

__all__ = ["DIMENSIONS", "BASE_UNITS", "REPEATING", "PI_GROUPS", "PARAMS_SURROGATE",
           "COEFFICIENT_FILE", "group_dimension", "pi_groups", "lambda_coordinates",
           "to_local", "PARAMS_BOUNDARY", "Boundary", "boundary_point", "wall_jet_profiles",
           "SurrogateCoefficients", "load_coefficients", "surrogate_model",
           "surrogate"]

#: The base dimensions the exponent vectors count: metres, seconds, kilograms.
BASE_UNITS = ("m", "s", "kg")
#: Step 2 of Sec. 8.1: the dimensions of every variable of (8.1) as exponents of (m, s, kg).
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "C": (-3, 0, 1),   # concentration, kg/m^3
    "x": (1, 0, 0),    # position, m
    "y": (1, 0, 0),
    "d": (1, 0, 0),    # inlet width, m
    "q0": (0, -1, 1),  # inlet rate, kg/s
    "D": (2, -1, 0),   # diffusivity, m^2/s
    "V": (1, -1, 0),   # inlet speed, m/s
    "nu": (2, -1, 0),  # kinematic viscosity, m^2/s
}
#: Step 4: the repeating variables.
REPEATING = ("d", "q0", "nu")
#: Step 5, eqs. (8.3)-(8.7): each pi group as exponents of the variables.
PI_GROUPS: dict[str, dict[str, int]] = {
    "Pi1": {"C": 1, "d": 1, "nu": 1, "q0": -1},  # (8.3)
    "Pi2": {"x": 1, "d": -1},                    # (8.4)
    "Pi3": {"y": 1, "d": -1},                    # (8.5)
    "Pi4": {"V": 1, "d": 1, "nu": -1},           # (8.6), the inlet Reynolds number
    "Pi5": {"D": 1, "nu": -1},                   # (8.7), the inverse Schmidt number
}
#: ``(X0, Y0)`` of (8.13) are named ``x0, y0``, every model's source position (seekers look them up).
PARAMS_SURROGATE = ("x0", "y0", "direction", "q0")
#: The parameters of the model on the room's boundary (``boundary`` given).
PARAMS_BOUNDARY = ("s", "q0", "background")
#: The bundled coefficient file (in ``optsample/data``).
COEFFICIENT_FILE = "surrogate_jet.json"


def group_dimension(group: Mapping[str, int]) -> np.ndarray:
    """Exponents of (m, s, kg) of a product of powers of the variables of (8.1): ``(3,)`` ints."""
    out = np.zeros(3, dtype=int)
    for name, power in group.items():
        out += int(power) * np.array(DIMENSIONS[name], dtype=int)
    return out


def pi_groups(*, C, x, y, d, q0, D, V, nu) -> dict[str, object]:
    """The five pi groups (8.3)-(8.7) of the given variables (numbers, arrays or CasADi symbols)."""
    values = {"C": C, "x": x, "y": y, "d": d, "q0": q0, "D": D, "V": V, "nu": nu}
    return {name: math.prod(values[var] ** p for var, p in powers.items())
            for name, powers in PI_GROUPS.items()}


def lambda_coordinates(x_over_d, y_over_d, reynolds, schmidt):
    """The surrogate's input ``lambda = (x/d, y/d, ln Pi4, ln(1/Pi5))`` of (8.8), numpy ``(N, 4)``."""
    x = np.asarray(x_over_d, dtype=float).reshape(-1)
    y = np.asarray(y_over_d, dtype=float).reshape(-1)
    n = max(x.size, y.size)
    return np.column_stack([np.broadcast_to(x, n), np.broadcast_to(y, n),
                            np.full(n, math.log(reynolds)), np.full(n, math.log(schmidt))])


def to_local(X, Y, X0, Y0, direction):
    """The similarity transform (8.13)-(8.15): room coordinates to the jet's local ``(x, y)``.

    numpy or CasADi; ``direction`` the jet axis's angle from the room's +x axis, rad.
    """
    cos, sin = (ca.cos, ca.sin) if isinstance(direction, (ca.SX, ca.MX)) else (np.cos, np.sin)
    dx, dy = X - X0, Y - Y0
    return dx * cos(direction) + dy * sin(direction), -dx * sin(direction) + dy * cos(direction)


@dataclass(frozen=True, eq=False)
class Boundary:
    """A room's outer wall as a closed polygon, walked counter-clockwise by arc length.

    Attributes
    ----------
    vertices : (k, 2) array, m
        The corners, counter-clockwise (a clockwise list is reversed), the last joined to the first.
    lengths : (k + 1,) array, m
        Arc length at each vertex from the first, ``lengths[-1]`` the perimeter.
    tangents, normals : (k, 2) arrays
        Unit tangent of each edge and its inward normal (the tangent turned by +90 degrees).
    """

    vertices: np.ndarray
    lengths: np.ndarray
    tangents: np.ndarray
    normals: np.ndarray

    @classmethod
    def of(cls, vertices, name: str = "boundary") -> Boundary:
        """From ``[[x, y], ...]`` (at least 3 corners, no repeated corner); ConfigError otherwise."""
        try:
            v = np.asarray(vertices, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} must be a list of [x, y] corners, got {vertices!r}") from None
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
            raise ConfigError(f"{name} must be at least 3 finite [x, y] corners, got {vertices!r}")
        area = 0.5 * float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
        if abs(area) <= 0:
            raise ConfigError(f"{name} encloses no area: {vertices!r}")
        if area < 0:
            v = v[::-1].copy()
        edges = np.roll(v, -1, axis=0) - v
        lens = np.hypot(edges[:, 0], edges[:, 1])
        if np.any(lens <= 0):
            raise ConfigError(f"{name} repeats a corner: {vertices!r}")
        t = edges / lens[:, None]
        return cls(vertices=v, lengths=np.concatenate([[0.0], np.cumsum(lens)]), tangents=t,
                   normals=np.column_stack([-t[:, 1], t[:, 0]]))

    @property
    def perimeter(self) -> float:
        """The polygon's length, m."""
        return float(self.lengths[-1])

    def locate(self, s) -> tuple[np.ndarray, np.ndarray]:
        """Arc lengths ``s`` (m) taken modulo the perimeter, and the edge each falls on."""
        u = np.mod(np.asarray(s, dtype=float), self.perimeter)
        u = np.where(u >= self.perimeter, u - self.perimeter, u)  # np.mod of a tiny negative s
        return u, np.clip(np.searchsorted(self.lengths, u, side="right") - 1, 0,
                          len(self.vertices) - 1)


def boundary_point(boundary: Boundary, s):
    """The point of the wall at arc length ``s`` and the inward normal there.

    ``s`` (m) modulo the perimeter: numpy ``(n,)`` gives ``(n, 2)`` points and normals; a CasADi
    scalar gives ``(X0, Y0, nx, ny)`` expressions, piecewise linear in ``s``.
    """
    P, L, T, N = boundary.vertices, boundary.lengths, boundary.tangents, boundary.normals
    per = float(L[-1])
    if isinstance(s, (ca.SX, ca.MX)):
        # in [0, per): for a tiny negative s, s / per can round to -0 (u < 0) or u to per
        u = s - per * ca.floor(s / per)
        u = ca.fmax(ca.if_else(u >= per, u - per, u), 0.0)
        X0 = Y0 = nx = ny = 0
        for k in range(len(P)):
            ind = (u >= L[k]) * (u < L[k + 1])
            X0 = X0 + ind * (P[k, 0] + (u - L[k]) * T[k, 0])
            Y0 = Y0 + ind * (P[k, 1] + (u - L[k]) * T[k, 1])
            nx = nx + ind * N[k, 0]
            ny = ny + ind * N[k, 1]
        return X0, Y0, nx, ny
    u, k = boundary.locate(s)
    pts = P[k] + (u - L[k])[..., None] * T[k]
    return pts, N[k]


@dataclass(frozen=True, eq=False)
class SurrogateCoefficients:
    """The fitted RBF coefficients of ``Pi1`` and what they were fitted on.

    Attributes
    ----------
    grid : GaussianGrid
        Centres and width in ``lambda`` (see :func:`lambda_coordinates`).
    theta : (m,) array
        The coefficients (8.12).
    tau : float
        The stated dimensionless time ``t V / d`` of the training field.
    reynolds_range, schmidt_range : (float, float)
        The training set's range of ``V d / nu`` and ``nu / D``.
    meta : dict
        How the file was made, the held-out errors, the training grid (plain data).
    """

    grid: GaussianGrid
    theta: np.ndarray
    tau: float
    reynolds_range: tuple[float, float]
    schmidt_range: tuple[float, float]
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain data for JSON."""
        return {"format": "optsample-surrogate-1",
                "inputs": ["x/d", "y/d", "ln(V d / nu)", "ln(nu / D)"],
                "output": "Pi1 = C d nu / q0 with q0 = c_in V d^2",
                "grid": {"lo": list(self.grid.lo), "hi": list(self.grid.hi), "n": list(self.grid.n),
                         "sigma": self.grid.sigma, "normalised": self.grid.normalised},
                "tau": self.tau, "reynolds_range": list(self.reynolds_range),
                "schmidt_range": list(self.schmidt_range), "meta": self.meta,
                "theta": [float(f"{t:.10g}") for t in self.theta]}

    @classmethod
    def from_dict(cls, data: Mapping, where: str = "surrogate coefficients") -> SurrogateCoefficients:
        """Read :meth:`to_dict`'s form (ConfigError naming the missing or bad field)."""
        try:
            g = data["grid"]
            grid = GaussianGrid(tuple(g["lo"]), tuple(g["hi"]), tuple(g["n"]), float(g["sigma"]),
                                bool(g.get("normalised", False)))
            theta = np.asarray(data["theta"], dtype=float)
            out = cls(grid=grid, theta=theta, tau=float(data["tau"]),
                      reynolds_range=tuple(map(float, data["reynolds_range"])),
                      schmidt_range=tuple(map(float, data["schmidt_range"])),
                      meta=dict(data.get("meta", {})))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: missing or bad field ({exc})") from None
        if theta.size != grid.size:
            raise ConfigError(f"{where}: theta has {theta.size} entries, the grid {grid.size}")
        return out


@lru_cache(maxsize=8)
def load_coefficients(name: str = COEFFICIENT_FILE) -> SurrogateCoefficients:
    """Coefficients from a JSON file: a bundled name in ``optsample/data`` or a path."""
    path = Path(name)
    if path.is_file():
        text = path.read_text()
    else:
        res = importlib.resources.files("optsample") / "data" / name
        if not res.is_file():
            raise ConfigError(f"coefficients must name a file in optsample/data or a path, got "
                              f"{name!r}")
        text = res.read_text()
    return SurrogateCoefficients.from_dict(json.loads(text), where=str(name))


def _jet_table(coefficients: SurrogateCoefficients, re: float, sc: float) -> np.ndarray:
    """The RBF coefficients with the fixed flow groups summed out: ``(n_x, n_y)``."""
    return coefficients.grid.contract(coefficients.theta, {2: math.log(re), 3: math.log(sc)})


def surrogate_model(coefficients: SurrogateCoefficients, *, inlet_width: float = 16.0,
                    inlet_speed: float = 0.5, viscosity: float = 0.5, diffusivity: float = 0.5,
                    boundary=None, name: str = "surrogate",
                    options: Mapping | None = None) -> PlumeModel:
    """The surrogate plume model of given coefficients.

    ``C(X, Y) = q0 / (d nu) f(x / d, y / d, V d / nu, nu / D)``, ``(x, y)`` by (8.15), ``theta =
    (x0, y0, direction, q0)`` in m, m, rad, (concentration unit) m^3/s; ``q = (X, Y, t)`` (``t``
    and the wind unused).

    Parameters
    ----------
    coefficients : SurrogateCoefficients
    inlet_width, inlet_speed, viscosity, diffusivity : float
        ``d`` m, ``V`` m/s, ``nu`` m^2/s, ``D`` m^2/s (fixed).
    boundary : sequence of [x, y], optional
        The room's outer wall (m): the parameters become ``(s, q0, background)`` in m,
        (concentration unit) m^3/s, concentration unit, ``C = q0 / (d nu) f(...) + background``.

    Raises
    ------
    ConfigError
        A value that is not > 0, or ``V d / nu`` or ``nu / D`` outside the training range.
    """
    d = positive("inlet_width", inlet_width)
    v = positive("inlet_speed", inlet_speed)
    nu = positive("viscosity", viscosity)
    k = positive("diffusivity", diffusivity)
    re, sc = v * d / nu, nu / k
    for label, val, (lo, hi) in (("inlet Reynolds number V d / nu", re, coefficients.reynolds_range),
                                 ("Schmidt number nu / D", sc, coefficients.schmidt_range)):
        if not (lo * (1 - 1e-9) <= val <= hi * (1 + 1e-9)):
            raise ConfigError(f"surrogate: {label} = {val:g} is outside the training range "
                              f"[{lo:g}, {hi:g}]; change inlet_width, inlet_speed, viscosity or "
                              "diffusivity, or train on a wider grid")
    grid = coefficients.grid
    table_dm = ca.DM(_jet_table(coefficients, re, sc))
    scale = 1.0 / (d * nu)

    def jet(x, y):
        gx = grid.factor(0, x / d)
        gy = grid.factor(1, y / d)
        return scale * ca.mtimes(gx.T, ca.mtimes(table_dm, gy))

    opts = {"inlet_width": d, "inlet_speed": v, "viscosity": nu, "diffusivity": k}
    desc = (f"Chapter 8 RBF surrogate of an inlet jet (d = {d:g} m, V = {v:g} m/s, "
            f"Re = {re:.3g}, Sc = {sc:.3g}, tau = {coefficients.tau:g})")
    if boundary is None:
        def body(q, theta, wind):
            x, y = to_local(q[0], q[1], theta[0], theta[1], theta[2])
            return theta[3] * jet(x, y)

        params, typical = PARAMS_SURROGATE, (10.0, 10.0, 1.0, 100.0)
    else:
        wall = Boundary.of(boundary, name="boundary")
        opts["boundary"] = tuple(tuple(map(float, p)) for p in wall.vertices)

        def body(q, theta, wind):
            X0, Y0, nx, ny = boundary_point(wall, theta[0])
            dx, dy = q[0] - X0, q[1] - Y0
            # (8.13)-(8.15) with cos psi = nx, sin psi = ny: psi is the inward normal's angle
            return theta[1] * jet(dx * nx + dy * ny, -dx * ny + dy * nx) + theta[2]

        params, typical = PARAMS_BOUNDARY, (10.0, 100.0, 0.1)
        desc += f", inlet on a wall of {len(wall.vertices)} corners, {wall.perimeter:g} m long"
    opts.update(options or {})
    return build_model(
        name=name, param_names=params, q_names=("x", "y", "t"), wind_names=("Vx", "Vy"),
        expression=body, equation="(8.8)-(8.15), Chapter 8 surrogate",
        typical_scale=typical, options=opts, description=desc)


def surrogate(inlet_width: float = 16.0, inlet_speed: float = 0.5, viscosity: float = 0.5,
              diffusivity: float = 0.5, coefficients: str = COEFFICIENT_FILE,
              boundary=None) -> PlumeModel:
    """The registered ``"surrogate"`` model: :func:`surrogate_model` with coefficients from a file.

    Parameters
    ----------
    inlet_width, inlet_speed, viscosity, diffusivity, boundary
        See :func:`surrogate_model` (``boundary`` a tuple of ``(x, y)`` corners: hashable).
    coefficients : str
        A file name in ``optsample/data`` (default the bundled one) or a path.
    """
    coeffs = load_coefficients(str(coefficients))
    return surrogate_model(coeffs, inlet_width=inlet_width, inlet_speed=inlet_speed,
                           viscosity=viscosity, diffusivity=diffusivity, boundary=boundary,
                           options={"coefficients": str(coefficients)})


def wall_jet_profiles(model: PlumeModel, xy, s_values) -> np.ndarray:
    """The unit-rate jet of a model on the room's wall at many inlet positions, in numpy.

    ``C(X, Y; s, q0, background) = q0 G(X, Y; s) + background``: ``G`` for every ``s`` of
    ``s_values`` (K,) m at ``xy`` (n, 2) m, ``(K, n)``, in numpy (a wall search calls it often).
    """
    opts = model.options
    if "boundary" not in opts:
        raise ConfigError(f"wall_jet_profiles needs a model on the room's wall (option boundary), "
                          f"got {model!r}")
    d, nu = float(opts["inlet_width"]), float(opts["viscosity"])
    coefficients = load_coefficients(str(opts.get("coefficients", COEFFICIENT_FILE)))
    grid = coefficients.grid
    table = _jet_table(coefficients, float(opts["inlet_speed"]) * d / nu,
                       nu / float(opts["diffusivity"]))
    wall = Boundary.of(opts["boundary"])
    pts, normals = boundary_point(wall, np.asarray(s_values, dtype=float).reshape(-1))
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    dx = xy[None, :, 0] - pts[:, None, 0]
    dy = xy[None, :, 1] - pts[:, None, 1]
    nx, ny = normals[:, None, 0], normals[:, None, 1]
    xl, yl = dx * nx + dy * ny, -dx * ny + dy * nx
    K, n = xl.shape
    gx = grid.factor(0, xl.reshape(-1) / d).reshape(K, n, -1)
    gy = grid.factor(1, yl.reshape(-1) / d).reshape(K, n, -1)
    return np.einsum("kni,ij,knj->kn", gx, table, gy) / (d * nu)
