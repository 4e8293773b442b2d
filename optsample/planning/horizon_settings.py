"""The receding-horizon planner's settings: one frozen dataclass that validates its fields.

:class:`HorizonSettings`: the fields of :class:`~optsample.planning.horizon.HorizonPlanner`
(documented there) but the model and formation; bad values raise
:class:`~optsample.errors.ConfigError`; ``dataclasses.replace`` copies are validated again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from optsample.checks import integer, non_negative, positive
from optsample.errors import ConfigError

__all__ = ["HorizonSettings", "NoFlyZone", "rectangle_bounds"]

SOLVERS = ("ipopt", "sqpmethod")
DISCRETISATIONS = ("exact", "rk4")
ROTATIONS = ("fixed", "heading")
SQP_HESSIANS = ("auto", "eigen-reflect", "eigen-clip", "regularize", "gauss-newton", "limited-memory")
CRITERIA = ("local", "ED", "maximin")
#: Longest horizon for which ``sqp_hessian="auto"`` picks eigen-reflect (beyond: regularize).
REFLECT_MAX_HORIZON = 10


@dataclass(frozen=True)
class NoFlyZone:
    """A circular no-fly zone: centre ``(x, y)`` in m and ``radius`` in m (> 0)."""

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius"):
            value = float(getattr(self, name))
            if not np.isfinite(value):
                raise ConfigError(f"no_fly.{name} must be finite, got {value}")
            object.__setattr__(self, name, value)
        if not self.radius > 0:
            raise ConfigError(f"no_fly.radius must be > 0, got {self.radius}")


def rectangle_bounds(region) -> tuple[float, float, float, float]:
    """``(x_min, y_min, x_max, y_max)`` in m of a rectangular region.

    Parameters
    ----------
    region : optsample.world.region.Region (axis-aligned rectangle without walls),
        an OccupancyGrid (its extent), a sequence of four numbers, or None (unbounded).

    Raises
    ------
    ConfigError
        For a region that is not an axis-aligned rectangle (this planner's region constraint is a
        box; describe obstacles as circular no-fly zones).
    """
    if region is None:
        return (-np.inf, -np.inf, np.inf, np.inf)
    if hasattr(region, "outer") and hasattr(region, "bounds"):
        if len(getattr(region, "walls", ())) > 0:
            raise ConfigError(
                f"region has {len(region.walls)} walls; the horizon planner expects a rectangle "
                "without walls (give obstacles as no_fly circles)")
        x0, y0, x1, y1 = region.bounds
        outer = np.asarray(region.outer, dtype=float)
        on_box = (np.isclose(outer[:, 0], x0) | np.isclose(outer[:, 0], x1)) & (
            np.isclose(outer[:, 1], y0) | np.isclose(outer[:, 1], y1))
        if outer.shape[0] != 4 or not on_box.all():
            raise ConfigError(
                "region must be an axis-aligned rectangle for the horizon planner, got a polygon "
                f"with vertices {outer.tolist()}")
        return (float(x0), float(y0), float(x1), float(y1))
    if hasattr(region, "extent"):
        x0, x1, y0, y1 = region.extent
        return (float(x0), float(y0), float(x1), float(y1))
    b = np.asarray(region, dtype=float).reshape(-1)
    if b.size != 4 or not (b[2] > b[0] and b[3] > b[1]):
        raise ConfigError(f"region must be (x_min, y_min, x_max, y_max) with max > min, got "
                          f"{b.tolist()}")
    return (float(b[0]), float(b[1]), float(b[2]), float(b[3]))


def _zones(no_fly) -> tuple[NoFlyZone, ...]:
    zones = []
    for k, z in enumerate(no_fly):
        if isinstance(z, NoFlyZone):
            zones.append(z)
            continue
        zz = np.asarray(z, dtype=float).reshape(-1)
        if zz.size != 3:
            raise ConfigError(f"no_fly[{k}] must be (x, y, radius), got {zz.tolist()}")
        zones.append(NoFlyZone(*zz))
    return tuple(zones)


@dataclass(frozen=True, eq=False)  # eq=False: wind and prior_samples are arrays
class HorizonSettings:
    """What the receding-horizon planner is configured with (see ``HorizonPlanner``).

    ``region`` is stored as its bounds ``(x_min, y_min, x_max, y_max)`` (:func:`rectangle_bounds`),
    ``no_fly`` as a tuple of :class:`NoFlyZone`, ``wind`` as a float array or None (the model's
    zero wind), and ``sqp_hessian="auto"`` as the strategy it picks for this horizon.
    """

    Ts: float
    noise_std: float
    v_max: float
    omega_max: float
    horizon: int = 10
    wind: np.ndarray | None = None
    region: tuple = (-np.inf, -np.inf, np.inf, np.inf)
    no_fly: tuple = ()
    margin: float = 0.0
    accel_max: float | None = None
    omega_accel_max: float | None = None
    effort_weight: float = 1e-3
    regularisation: float = 1e-6
    solver: str = "ipopt"
    discretisation: str = "exact"
    max_iter: int = 100
    formation_rotation: str = "fixed"
    fallback_epsilon: float = 1.0
    name: str = "horizon"
    solver_options: dict = field(default_factory=dict)
    jit: bool = False
    sqp_hessian: str = "auto"
    sqp_retry: bool = True
    criterion: str = "local"
    n_samples: int = 9
    smoothing: float = 10.0
    robust_seed: int = 0
    max_rel_std: float = 1.0
    prior_samples: np.ndarray | None = None

    def __post_init__(self) -> None:
        def put(name, value):
            object.__setattr__(self, name, value)

        put("horizon", integer("horizon", self.horizon, 1))
        for name, choices in (("solver", SOLVERS), ("discretisation", DISCRETISATIONS),
                              ("formation_rotation", ROTATIONS), ("sqp_hessian", SQP_HESSIANS),
                              ("criterion", CRITERIA)):
            if getattr(self, name) not in choices:
                raise ConfigError(f"{name} must be one of {list(choices)}, got "
                                  f"{getattr(self, name)!r}")
        put("max_iter", integer("max_iter", self.max_iter, 1))
        for name in ("Ts", "noise_std", "v_max", "omega_max", "regularisation",
                     "fallback_epsilon", "smoothing", "max_rel_std"):
            put(name, positive(name, getattr(self, name)))
        for name in ("accel_max", "omega_accel_max"):
            if getattr(self, name) is not None:
                put(name, positive(name, getattr(self, name)))
        put("effort_weight", non_negative("effort_weight", self.effort_weight))
        put("margin", non_negative("margin", self.margin))
        put("region", rectangle_bounds(self.region))
        put("no_fly", _zones(self.no_fly))
        if self.wind is not None:
            put("wind", np.asarray(self.wind, dtype=float).reshape(-1))
        put("name", str(self.name))
        put("solver_options", dict(self.solver_options or {}))
        put("jit", bool(self.jit))
        put("sqp_retry", bool(self.sqp_retry))
        if self.sqp_hessian == "auto":  # measured: docs/solver-notes.md
            put("sqp_hessian", "eigen-reflect" if self.horizon <= REFLECT_MAX_HORIZON
                else "regularize")
        if self.criterion != "local" and self.sqp_hessian == "gauss-newton":
            raise ConfigError("sqp_hessian 'gauss-newton' is for the local criterion only; "
                              f"got it with criterion {self.criterion!r}")
        if self.prior_samples is not None:
            ps = np.asarray(self.prior_samples, dtype=float)
            if ps.ndim != 2 or not np.isfinite(ps).all():
                raise ConfigError(f"prior_samples must be a finite (S, p) array, got shape "
                                  f"{ps.shape}")
            put("prior_samples", ps)

    @property
    def robust(self) -> bool:
        """True for the robust criteria ("ED", "maximin"): the NLP carries S parameter samples."""
        return self.criterion != "local"

    @property
    def n_criterion_samples(self) -> int:
        """S, the parameter samples the NLP carries: 1 for "local", else ``prior_samples``' rows
        or ``n_samples``."""
        if not self.robust:
            return 1
        if self.prior_samples is not None:
            return int(self.prior_samples.shape[0])
        return int(self.n_samples)

