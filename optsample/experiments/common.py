"""What the experiments share: small builders from a study's sections, and their statistics.

:func:`rate_grid`, :func:`wilson_interval`, :func:`region`, :func:`formation`, :func:`controller`,
:func:`t0_window`, :func:`mission_end`, :func:`analytic_plume`, :func:`seek_metrics`,
:func:`realistic_sensor` (``docs/experiments.md``, "Shared helpers").
"""

from __future__ import annotations

import math

import numpy as np

from optsample.errors import ConfigError

__all__ = ["GRID", "rate_grid", "wilson_interval", "region", "formation", "controller",
           "t0_window", "mission_end", "analytic_plume", "seek_metrics", "realistic_sensor"]

#: What a rate grid of the schema must be.
GRID = "[lowest, highest, count] (log-spaced)"


def rate_grid(value, name: str) -> np.ndarray:
    """``np.geomspace(lowest, highest, count)`` of ``value = [lowest, highest, count]``.

    Raises
    ------
    ConfigError
        Naming ``name`` unless 0 < lowest <= highest and count is an integer >= 1.
    """
    lo, hi, n = value
    if not (float(hi) >= float(lo) > 0 and float(n) == int(n) and int(n) >= 1):
        raise ConfigError(f"{name} must be {GRID} with 0 < lowest <= highest and an integer "
                          f"count >= 1, got {value!r}")
    return np.geomspace(float(lo), float(hi), int(n))


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (Wilson 1927; e.g. Agresti and
    Coull 1998, eq. 2): ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``. ``z = 1.96``
    gives the 95 % interval. ``n = 0``: (0, 1)."""
    k, n = int(k), int(n)
    if n < 0 or not (0 <= k <= n):
        raise ValueError(f"wilson_interval needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = float(z) ** 2
    centre = p + z2 / (2 * n)
    half = float(z) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    den = 1 + z2 / n
    return max(0.0, (centre - half) / den), min(1.0, (centre + half) / den)


def region(cfg: dict):
    """The :class:`~optsample.world.region.Region` of a study's ``region`` section (a rectangle)."""
    from optsample.world.region import Region

    r = cfg["region"]
    return Region.rectangle(r["x_max"] - r["x_min"], r["y_max"] - r["y_min"],
                            origin=(r["x_min"], r["y_min"]))


def formation(cfg: dict):
    """The :class:`~optsample.robots.Formation` of Problem 1's ``formation`` section: ``shape``
    of side (square, triangle), circumradius (polygon) or spacing (line) ``size`` m, with
    ``n_agents`` for the polygon and the line."""
    from optsample.robots import Formation

    f = cfg["formation"]
    if f["shape"] == "square":
        return Formation.square(f["size"])
    if f["shape"] == "triangle":
        return Formation.triangle(f["size"])
    if f["shape"] == "polygon":
        return Formation.polygon(int(f["n_agents"]), f["size"])
    return Formation.line(int(f["n_agents"]), f["size"])


def controller(cfg: dict, form, graph: str):
    """The :class:`~optsample.robots.FormationController` of ``form`` on the communication graph
    named ``graph`` (ring, complete, chain, star) with the gains of the ``controller`` section."""
    from optsample.robots import CommunicationGraph, FormationController

    c = cfg["controller"]
    return FormationController(form, getattr(CommunicationGraph, graph)(form.n_agents),
                               gamma=c["gamma"], alpha=c["alpha"], k=c["k"], d=c["d"],
                               v_max=c["v_max"], omega_max=c["omega_max"])


def t0_window(cfg: dict) -> tuple[float, float]:
    """The release-time window of the global start: the study's ``fit.global_start.t0_min/max``
    where set, else derived from the mission (sampling start to mission end; the search then cuts
    it at the first detection). Never a constant that happens to bracket the truth."""
    g = cfg["fit"]["global_start"]
    lo = float(cfg["mission"]["t_start"]) if g["t0_min"] is None else float(g["t0_min"])
    hi = mission_end(cfg) if g["t0_max"] is None else float(g["t0_max"])
    return lo, hi


def mission_end(cfg: dict) -> float:
    """Time (s) of a mission's last sample step end: ``t_start + steps * Ts``."""
    m = cfg["mission"]
    return float(m["t_start"]) + float(m["Ts"]) * int(m["steps"])


def analytic_plume(cfg: dict) -> dict:
    """The objects of a study with Problem 1's analytic plume (``plume`` and ``region``):
    ``model`` (the fitted form), ``truth`` (:class:`~optsample.world.analytic.ImpulsePlumeField`,
    the model's form: the thesis's inverse crime, Sec. 7.1), ``theta`` (the true parameters in the
    model's order), ``wind`` (2,) m/s and ``extent`` ``(x_min, x_max, y_min, y_max)`` m.

    Raises
    ------
    ConfigError
        For a study without these sections (the rooms of Problem 2).
    """
    from optsample.models import plume_model
    from optsample.world.analytic import ImpulsePlumeField

    pl, r = cfg.get("plume"), cfg.get("region")
    if not isinstance(pl, dict) or "truth" not in pl or not isinstance(r, dict):
        raise ConfigError(f"a study with an analytic plume (problem1, greedy_vs_horizon, "
                          f"static_vs_moving) is needed, got kind {cfg.get('kind')!r}")
    try:
        model = plume_model(pl["model"], normalisation=pl["normalisation"])
        wind = np.array(pl["wind"], dtype=float)
        tr = pl["truth"]
        truth = ImpulsePlumeField(tr["Dxx"], tr["Dyy"], tr["Dxy"], tr["C0"], tr["x0"], tr["y0"],
                                  tr["t0"], velocity=(0.0, 0.0) if pl["model"] == "diffusion-2d"
                                  else (float(wind[0]), float(wind[1])),
                                  normalisation=pl["normalisation"])
        theta = np.array([float(tr[k]) for k in model.param_names])
        extent = (r["x_min"], r["x_max"], r["y_min"], r["y_max"])
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"the plume or region section is incomplete ({exc})") from None
    return {"model": model, "truth": truth, "theta": theta, "wind": wind, "extent": extent}


def seek_metrics(centre, t, source, radius: float, speed: float) -> dict:
    """Source-seeking numbers of a path: ``centre`` (m+1, 2) m at times ``t`` (m+1,) s, the
    true ``source`` (2,) m (for reporting only), the success ``radius`` m and the strategies'
    speed m/s: ``reached`` (ever within the radius), ``time_to_source_s`` (first time within),
    ``time_over_straight`` (that time over the straight-line travel time from the start to the
    radius), ``final_distance_m``."""
    c = np.asarray(centre, dtype=float)
    d = np.hypot(*(c - np.asarray(source, dtype=float)[None, :]).T)
    inside = np.flatnonzero(d <= radius)
    tt = float(t[inside[0]] - t[0]) if len(inside) else None
    straight = max(float(d[0]) - radius, 0.0) / speed
    return {"reached": bool(len(inside)), "time_to_source_s": tt,
            "time_over_straight": (tt / straight if tt is not None and straight > 0 else None),
            "final_distance_m": float(d[-1])}


def realistic_sensor(noise_std: float = 0.01) -> dict:
    """A MOX-like sensor for the rooms (release concentration = 1): the given noise, a detection
    limit of 5 noise stds reported as zero, a 10 s lag (MOX sensors respond in seconds to tens of
    seconds), 1 % gross outliers of 0.5 (half the release concentration), 5 % dropouts."""
    return {"noise_std": noise_std, "detection_limit": 5.0 * noise_std, "below_limit": "zero",
            "lag_tau": 10.0, "outlier_rate": 0.01, "outlier_size": 0.5, "dropout_rate": 0.05}
