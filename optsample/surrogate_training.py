"""Training of the Chapter 8 surrogate: canonical inlet jets through the world's solvers, fitted by RBFs.

Computes :mod:`optsample.world.jet`'s canonical jets at ``t = TAU d / V`` with the project's flow
and transport solvers, fits the RBF coefficients of :mod:`optsample.models.surrogate` by least
squares (8.11)-(8.12) on the region ``REGION_X x REGION_Y`` (inlet widths) and writes
``optsample/data/surrogate_jet.json`` (``python -m optsample.surrogate_training``); also measures
the surrogate against the Problem 2 rooms' plumes (:func:`room_fit_errors`). Set-up, reasons and
errors: ``docs/surrogate.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from optsample.estimation.windowed import WallSearchEstimator
from optsample.models import plume_model
from optsample.models.rbf import GaussianGrid, RbfFit, fit_gridded
from optsample.models.surrogate import (
    Boundary,
    SurrogateCoefficients,
    boundary_point,
    lambda_coordinates,
    load_coefficients,
    wall_jet_profiles,
)
from optsample.runner import map_runs
from optsample.world.jet import (
    BOX_HALF_WIDTH,
    BOX_LENGTH,
    CELLS_PER_D,
    OUTLET_WIDTH,
    TAU,
    JetRun,
    cache_version,
    jet_config,
    jet_field,
)

__all__ = ["REGION_X", "REGION_Y", "training_runs", "region_samples", "fit_surrogate", "train_bundled",
           "wall_fit", "room_fit_errors", "room_figure"]

#: The region the surrogate describes, in inlet widths: along the jet from the inlet's wall ...
REGION_X = (0.0, 10.0)
#: ... and across it, from the inlet's axis.
REGION_Y = (-5.0, 5.0)


def _jet_task(task) -> list[JetRun]:
    """One (V, d) pair's runs over the diffusivities (module level: the process pool pickles it)."""
    configs, cache_dir, use_cache = task
    return [jet_field(cfg, cache_dir=cache_dir, use_cache=use_cache) for cfg in configs]


def training_runs(speeds: Sequence[float], widths: Sequence[float], diffusivities: Sequence[float],
                  viscosity: float, *, cells_per_d: int = CELLS_PER_D, tau: float = TAU,
                  workers: int = 1, cache_dir=None, use_cache: bool = True,
                  progress: bool = False, **box) -> list[JetRun]:
    """The canonical jets over ``speeds x widths x diffusivities`` at one viscosity.

    One :func:`optsample.runner.map_runs` task per ``(V, d)`` pair (one flow for its
    diffusivities); runs ordered speed, width, diffusivity (the last fastest). ``box``:
    ``box_length``, ``box_half_width`` for :func:`jet_config`.
    """
    tasks = []
    for v in speeds:
        for d in widths:
            configs = [jet_config(v, d, k, viscosity, cells_per_d=cells_per_d, tau=tau, **box)
                       for k in diffusivities]
            tasks.append((configs, cache_dir, use_cache))
    out = map_runs(_jet_task, tasks, workers=workers, progress=progress, desc="jets")
    return [run for group in out for run in group]


# ------------------------------------------------------------------------------- the fit

#: The bundled training grid: inlet speeds (m/s), widths (m), diffusivities (m^2/s), the viscosity
#: (m^2/s); the widths are not geometric, so the nine (V, d) pairs give nine distinct V d / nu.
SPEEDS = (0.25, 0.5, 1.0)
WIDTHS = (10.0, 16.0, 22.0)
DIFFUSIVITIES = (0.25, 0.5, 1.0)
VISCOSITY = 0.5
#: Runs left out of the fit, (V, d, D), chosen before any fit.
HELD_OUT = ((0.5, 16.0, 0.5), (0.25, 16.0, 1.0), (1.0, 10.0, 0.25))
#: Centres (x / d and y / d: lo, hi, n), counts in ln(V d / nu) and ln(nu / D), width, bases:
#: the settings with the smallest training error (docs/surrogate.md).
CENTRES_XY = ((-1.0, 11.0, 13), (-6.0, 6.0, 13))
N_RE, N_SC = 9, 3
SIGMA = 1.0
NORMALISED = True
#: Tikhonov term relative to the mean diagonal of Phi^T Phi (singular to round-off without it).
RIDGE = 1e-9


def run_groups(run: JetRun) -> tuple[float, float]:
    """``(V d / nu, nu / D)`` of a run."""
    c = run.config
    return c["speed"] * c["width"] / c["viscosity"], c["viscosity"] / c["diffusivity"]


def region_samples(run: JetRun, region=(REGION_X, REGION_Y)
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The run's ``Pi1`` on its cell centres inside the region: ``(x/d (nx,), y/d (ny,), Pi1 (nx, ny))``.

    ``Pi1 = C d nu / q0`` with ``q0 = c_in V d^2`` and ``c_in = 1``: ``C / (V d / nu)`` (8.3).
    """
    d = run.config["width"]
    xd, yd = run.x / d, run.y / d
    (x_lo, x_hi), (y_lo, y_hi) = region
    ix = (xd >= x_lo) & (xd <= x_hi)
    iy = (yd >= y_lo) & (yd <= y_hi)
    re, _ = run_groups(run)
    pi1 = run.c[np.ix_(iy, ix)].T / re
    return xd[ix], yd[iy], pi1


@dataclass(frozen=True, eq=False)
class SurrogateTraining:
    """A fitted surrogate and its errors.

    Attributes
    ----------
    coefficients : SurrogateCoefficients
    fit : RbfFit
    train_errors, held_out_errors : dict
        Relative L2 error of ``Pi1`` over the region, per run ``"V=..,d=..,D=.."``.
    """

    coefficients: SurrogateCoefficients
    fit: RbfFit
    train_errors: dict
    held_out_errors: dict


def _key(run: JetRun) -> tuple[float, float, float]:
    c = run.config
    return (c["speed"], c["width"], c["diffusivity"])


def _label(run: JetRun) -> str:
    return "V={:g},d={:g},D={:g}".format(*_key(run))


def _prediction(coefficients, run: JetRun, region=(REGION_X, REGION_Y)):
    """The run's ``Pi1`` on the region's cell centres and the surrogate's, both ``(nx, ny)``."""
    x, y, pi1 = region_samples(run, region)
    mx, my = np.meshgrid(x, y, indexing="ij")
    lam = lambda_coordinates(mx.ravel(), my.ravel(), *run_groups(run))
    return pi1, (coefficients.grid.design_matrix(lam) @ coefficients.theta).reshape(pi1.shape)


def fit_surrogate(runs: Sequence[JetRun], held_out: Sequence[JetRun] = (), *,
                  centres_xy=CENTRES_XY, n_re: int = N_RE, n_sc: int = N_SC, sigma: float = SIGMA,
                  normalised: bool = NORMALISED, ridge: float = RIDGE,
                  region=(REGION_X, REGION_Y)) -> SurrogateTraining:
    """RBF coefficients of ``Pi1`` by least squares (8.11)-(8.12) on ``runs``; errors on both sets.

    The runs share one grid in units of ``d`` (:func:`~optsample.models.rbf.fit_gridded`); the flow
    groups' centres span the training runs; ``region`` (inlet widths, ``((x_lo, x_hi), (y_lo,
    y_hi))``) is where the data are taken and the errors measured.
    """
    runs = list(runs)
    groups = np.array([run_groups(r) for r in runs])
    re_lo, re_hi = float(groups[:, 0].min()), float(groups[:, 0].max())
    sc_lo, sc_hi = float(groups[:, 1].min()), float(groups[:, 1].max())
    (xlo, xhi, nx), (ylo, yhi, ny) = centres_xy
    grid = GaussianGrid((xlo, ylo, np.log(re_lo), np.log(sc_lo)),
                        (xhi, yhi, np.log(re_hi), np.log(sc_hi)), (nx, ny, n_re, n_sc), sigma,
                        normalised)
    samples = [region_samples(r, region) for r in runs]
    xd, yd = samples[0][0], samples[0][1]
    for s in samples:
        if s[0].shape != xd.shape or not np.allclose(s[0], xd) or not np.allclose(s[1], yd):
            raise ValueError("training runs must share one grid in units of d (same cells_per_d)")
    fit = fit_gridded(grid, [xd, yd], [s[2] for s in samples], np.log(groups), ridge=ridge)
    coeffs = SurrogateCoefficients(grid=grid, theta=fit.theta, tau=float(runs[0].config["tau"]),
                                   reynolds_range=(re_lo, re_hi), schmidt_range=(sc_lo, sc_hi))

    def errors(group):
        out = {}
        for r in group:
            pi1, pred = _prediction(coeffs, r, region)
            out[_label(r)] = float(np.linalg.norm(pred - pi1) / np.linalg.norm(pi1))
        return out

    return SurrogateTraining(coefficients=coeffs, fit=fit, train_errors=errors(runs),
                             held_out_errors=errors(held_out))


def train_bundled(*, workers: int = 1, cache_dir=None, progress: bool = False) -> SurrogateTraining:
    """Compute and fit the bundled training grid without :data:`HELD_OUT`; ``meta`` records how."""
    runs = training_runs(SPEEDS, WIDTHS, DIFFUSIVITIES, VISCOSITY, workers=workers,
                         cache_dir=cache_dir, progress=progress)
    held_keys = {tuple(map(float, h)) for h in HELD_OUT}
    train = [r for r in runs if _key(r) not in held_keys]
    held = [r for r in runs if _key(r) in held_keys]
    result = fit_surrogate(train, held)
    held_err = list(result.held_out_errors.values())
    meta = {
        "made_by": "python -m optsample.surrogate_training (see docs/surrogate.md)",
        "canonical_jet": {"box_length_d": BOX_LENGTH, "box_half_width_d": BOX_HALF_WIDTH,
                          "outlet_width_d": OUTLET_WIDTH, "cells_per_d": CELLS_PER_D,
                          "tau": TAU, "scheme": "hybrid", "limiter": "van_leer",
                          "release_concentration": 1.0, "cache_version": cache_version()},
        "region_d": {"x": list(REGION_X), "y": list(REGION_Y)},
        "training_grid": {"speeds": list(SPEEDS), "widths": list(WIDTHS),
                          "diffusivities": list(DIFFUSIVITIES), "viscosity": VISCOSITY},
        "held_out": [list(h) for h in HELD_OUT],
        "ridge": RIDGE,
        # JSON has no infinity: a singular Phi^T Phi is recorded as null
        "condition_number": (result.fit.condition if np.isfinite(result.fit.condition) else None),
        "condition_number_with_ridge": result.fit.condition_ridged, "n_data": result.fit.n_data,
        "train_rel_l2": result.train_errors, "held_out_rel_l2": result.held_out_errors,
        "held_out_rel_l2_max": max(held_err) if held_err else None,
    }
    coeffs = dataclasses.replace(result.coefficients, meta=meta)
    return dataclasses.replace(result, coefficients=coeffs)


# ----------------------------------------------------------------- against the rooms' plumes
def wall_fit(wall_model, q: np.ndarray, c: np.ndarray, s_grid: np.ndarray, *,
             background: bool = True) -> tuple[np.ndarray, float]:
    """Fit a wall model to ``c`` (n,) at ``q`` (n, 3): best ``s`` of ``s_grid`` (m) with linear
    ``q0, background >= 0``, then bounded least squares; ``((s, q0, background), rel. L2 error)``."""
    from scipy.optimize import least_squares

    G = wall_jet_profiles(wall_model, q[:, :2], s_grid)
    if background:
        q0, b, rss = WallSearchEstimator.linear(G, c)
    else:
        gg = np.einsum("kn,kn->k", G, G)
        q0 = np.maximum(G @ c / gg, 0.0)
        b = np.zeros_like(q0)
        rss = np.sum((q0[:, None] * G - c) ** 2, axis=1)
    k = int(np.argmin(rss))

    def full(th):
        return np.array([th[0], th[1], th[2] if background else 0.0])

    def res(th):
        return wall_model.value(q, full(th)) - c

    def jac(th):
        j = wall_model.jacobian(q, full(th))
        return j if background else j[:, :2]

    x_start = [s_grid[k], q0[k], b[k]] if background else [s_grid[k], q0[k]]
    lo = [-np.inf, 0.0, 0.0] if background else [-np.inf, 0.0]
    r = least_squares(res, x_start, jac=jac, bounds=(lo, np.inf), method="trf", max_nfev=200)
    return full(r.x), float(np.linalg.norm(r.fun) / np.linalg.norm(c))


def _room(study_path: str, cache_dir):
    """A Problem 2 study's room, cell centres, their mesh, the cells the sensors reach, the outline
    and the surrogate's options."""
    from optsample.config import load_yaml
    from optsample.world.rooms import build_room

    cfg = load_yaml(study_path)
    built = build_room(cfg["room"], cache_dir=cache_dir)
    occ = built.walls
    margin = float(cfg.get("no_fly", {}).get("margin_m", 8.0))
    size = float(cfg.get("formation", {}).get("size", 8.0))
    reach = occ.inflate(max(margin - 0.5 * size, 0.0))
    xc, yc = occ.cell_centres()
    x0r, x1r, y0r, y1r = (float(v) for v in occ.extent)
    outline = ((x0r, y0r), (x1r, y0r), (x1r, y1r), (x0r, y1r))
    opts = {k: v for k, v in dict(cfg["models"]["surrogate"]["options"]).items() if k != "boundary"}
    return built, xc, yc, np.meshgrid(xc, yc), ~reach.blocked, outline, opts


def _free_fit(free_m, q: np.ndarray, c: np.ndarray, outline):
    """The best of Levenberg-Marquardt fits of the free surrogate to ``c`` from a 3 x 3 grid of
    starts over the rectangle ``outline``, each pointing to its centre: scipy's result."""
    from scipy.optimize import least_squares

    (x0r, y0r), (x1r, y1r) = outline[0], outline[2]
    cx, cy = 0.5 * (x0r + x1r), 0.5 * (y0r + y1r)
    best = None
    for gx in np.linspace(x0r, x1r, 3):
        for gy in np.linspace(y0r, y1r, 3):
            psi = float(np.arctan2(cy - gy, cx - gx)) if (gx, gy) != (cx, cy) else 0.0
            r = least_squares(lambda th: free_m.value(q, th) - c, [gx, gy, psi, 100.0],
                              method="lm", jac=lambda th: free_m.jacobian(q, th), max_nfev=100)
            if best is None or r.cost < best.cost:
                best = r
    return best


def room_fit_errors(study_path: str, times: Sequence[float] = (1200.0, 2400.0), *,
                    near_d: float = 3.0, cache_dir=None) -> list[dict]:
    """How well the surrogate describes a Problem 2 room's computed plume, free and on the wall.

    Fits ``free`` ``(x0, y0, direction, q0)``, ``wall`` ``(s, q0)`` and ``wall + bg`` ``(s, q0,
    background)`` to the noise-free plume at each of ``times`` (s) on two regions: ``"sampled"``
    (cells the sensors reach) and ``"near"`` (within ``near_d`` inlet widths of the inlet); the
    regions and fits are described in ``docs/surrogate.md``.

    Returns one dict per (time, region, fit): relative L2 error, fitted inlet position (m), its
    distance from the true inlet (m), and a constant field's error for scale.
    """
    built, _, _, (X, Y), sampled, outline, opts = _room(study_path, cache_dir)
    fld = built.field
    free_m = plume_model("surrogate", **opts)
    wall_m = plume_model("surrogate", **opts, boundary=outline)
    wall = Boundary.of(outline)
    inlet = np.asarray(fld.inlets["contaminated"], dtype=float)
    d = float(opts.get("inlet_width", 16.0))
    s_grid = np.arange(0.0, wall.perimeter, 4.0)
    out = []
    for t in times:
        for region in ("sampled", "near"):
            keep = sampled.copy()
            if region == "near":
                keep &= np.hypot(X - inlet[0], Y - inlet[1]) <= near_d * d
            xy = np.column_stack([X[keep], Y[keep]])
            q = np.column_stack([xy, np.full(len(xy), float(t))])
            c = np.asarray(fld.concentration(xy, float(t)), dtype=float)
            norm = float(np.linalg.norm(c))
            const = float(np.linalg.norm(c - c.mean()) / norm)
            best = _free_fit(free_m, q, c, outline)
            rows = [("free", float(np.linalg.norm(best.fun) / norm), best.x[:2])]
            for label, with_bg in (("wall", False), ("wall + bg", True)):
                th, err = wall_fit(wall_m, q, c, s_grid, background=with_bg)
                rows.append((label, err, boundary_point(wall, np.array([th[0]]))[0][0]))
            for label, err, pos in rows:
                out.append({"room": str(built.config["name"]), "t": float(t), "region": region,
                            "n_cells": int(len(c)), "fit": label, "rel_l2": err,
                            "inlet_xy": [float(pos[0]), float(pos[1])],
                            "inlet_error_m": float(np.hypot(*(np.asarray(pos) - inlet))),
                            "constant_rel_l2": const})
    return out


def room_figure(study_paths: Sequence[str], path: str, t: float = 1200.0, *, cache_dir=None) -> None:
    """Per study: the room's plume at ``t`` (s), the wall + background fit over the sampled cells
    and their difference (plotting imported here)."""
    from optsample import plotting
    from optsample.plotting.surrogate import plot_surrogate_vs_computed

    fig, axes = plotting.subplots(len(study_paths), 3, figsize=(14, 4.2 * len(study_paths)),
                                  squeeze=False)
    for row, study in zip(axes, study_paths):
        built, xc, yc, (X, Y), keep, outline, opts = _room(study, cache_dir)
        fld, occ = built.field, built.walls
        model = plume_model("surrogate", **opts, boundary=outline)
        q = np.column_stack([X[keep], Y[keep], np.full(int(keep.sum()), t)])
        th, err = wall_fit(model, q, np.asarray(fld.concentration(q[:, :2], t)),
                           np.arange(0.0, Boundary.of(outline).perimeter, 4.0))
        free = ~occ.blocked
        qa = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, t)])
        computed = np.where(free, np.asarray(fld.concentration(qa[:, :2], t)).reshape(X.shape), 0.0)
        fitted = np.where(free, model.value(qa, th).reshape(X.shape), 0.0)
        pos = boundary_point(Boundary.of(outline), np.array([th[0]]))[0][0]
        inlet = np.asarray(fld.inlets["contaminated"], dtype=float)
        plot_surrogate_vs_computed(xc, yc, computed, fitted, row)
        row[0].set_title(f"{built.config['name']}: computed plume, t = {t:g} s", fontsize=9)
        row[1].set_title(f"wall + background fit ({100 * err:.0f} % on the sampled cells): inlet "
                         f"x at ({pos[0]:.0f}, {pos[1]:.0f}) m, true ^ ({inlet[0]:.0f}, "
                         f"{inlet[1]:.0f}) m", fontsize=9)
        for ax in row:
            ax.set_xlabel("x (m)")
        row[0].set_ylabel("y (m)")
        for ax in row[:2]:
            ax.plot(*inlet, "r^", ms=9)
            ax.plot(*pos, "wx", ms=9, mew=2)
    fig.subplots_adjust(hspace=0.35, wspace=0.3)
    fig.savefig(path, dpi=90)
    plotting.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m optsample.surrogate_training``: recompute (or load from the cache) and refit."""
    parser = argparse.ArgumentParser(
        prog="python -m optsample.surrogate_training",
        description="Compute the canonical jets and write the surrogate's coefficient file.")
    default_out = Path(__file__).resolve().parent / "data" / "surrogate_jet.json"
    parser.add_argument("--out", default=str(default_out), help="coefficient file to write")
    parser.add_argument("--workers", type=int, default=1, help="processes for the jets")
    parser.add_argument("--cache-dir", default=None, help="cache folder (default as the rooms')")
    parser.add_argument("--figure", default=None, metavar="PNG",
                        help="also draw the surrogate against the first held-out run")
    parser.add_argument("--figure-only", action="store_true",
                        help="no fit: draw --figure from the coefficient file --out")
    parser.add_argument("--rooms", nargs="+", default=None, metavar="STUDY",
                        help="no fit: the surrogate's errors against these Problem 2 studies' "
                             "rooms (free and on the wall), see room_fit_errors; with --figure "
                             "also the wall fit against each room's plume (room_figure)")
    args = parser.parse_args(argv)
    if args.rooms:
        print(f"{'room':6s}{'t (s)':>7s} {'region':8s}{'cells':>6s} {'fit':10s}{'rel L2':>8s}"
              f"{'inlet at (m)':>18s}{'off by (m)':>11s}{'constant':>10s}")
        for path in args.rooms:
            for r in room_fit_errors(path, cache_dir=args.cache_dir):
                print(f"{r['room']:6s}{r['t']:7.0f} {r['region']:8s}{r['n_cells']:6d} {r['fit']:10s}"
                      f"{100 * r['rel_l2']:7.0f}%  ({r['inlet_xy'][0]:6.1f}, {r['inlet_xy'][1]:6.1f})"
                      f"{r['inlet_error_m']:11.1f}{100 * r['constant_rel_l2']:9.0f}%", flush=True)
        if args.figure:
            room_figure(args.rooms, args.figure, cache_dir=args.cache_dir)
            print(f"wrote {args.figure}")
        return 0
    if args.figure_only:
        if not args.figure:
            parser.error("--figure-only needs --figure PNG")
        _figure(load_coefficients(args.out), args.figure, args.cache_dir)
        print(f"wrote {args.figure}")
        return 0
    t0 = time.perf_counter()
    result = train_bundled(workers=args.workers, cache_dir=args.cache_dir, progress=True)
    Path(args.out).write_text(json.dumps(result.coefficients.to_dict(), indent=1) + "\n")
    print(f"wrote {args.out} ({result.coefficients.grid.size} coefficients) in "
          f"{time.perf_counter() - t0:.0f} s; condition number {result.fit.condition:.3g}, "
          f"{result.fit.condition_ridged:.3g} with the ridge")
    for label, errs in (("train", result.train_errors), ("held-out", result.held_out_errors)):
        for k, v in errs.items():
            print(f"  {label:8s} {k:24s} relative L2 error {100 * v:5.2f} %")
    if args.figure:
        _figure(result.coefficients, args.figure, args.cache_dir)
        print(f"wrote {args.figure}")
    return 0


def _figure(coefficients, path: str, cache_dir) -> None:
    """The surrogate against the first held-out run, around the inlet (plotting imported here)."""
    from optsample import plotting
    from optsample.plotting.surrogate import plot_surrogate_vs_computed

    v, d, k = HELD_OUT[0]
    run = jet_field(jet_config(v, d, k, VISCOSITY), cache_dir=cache_dir)
    x, y, _ = region_samples(run)
    re, sc = run_groups(run)
    pi1, pred = _prediction(coefficients, run)
    fig, axes = plotting.subplots(1, 3, figsize=(13, 4), sharey=True)
    plot_surrogate_vs_computed(x, y, (pi1 * re).T, (pred * re).T, axes,
                               title=f"held-out canonical jet V={v:g} m/s, d={d:g} m, D={k:g} m^2/s"
                                     f" (Re {re:g}, Sc {sc:g}, t V/d = {TAU:g}); C / c_in")
    fig.savefig(path, dpi=110)
    plotting.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
