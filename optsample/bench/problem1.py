"""Benchmark section ``problem1``: the median wall time of one Problem 1 mission (the study's
greedy strategy from (20, 20)) and the share of it spent fitting and planning.

Never pass/fail: the machine is shared and noisy; these are medians over a few missions.
"""

from __future__ import annotations

import statistics
from pathlib import Path

__all__ = ["run"]


def _config(quick: bool) -> dict:
    from optsample.config import load_yaml, resolve
    from optsample.experiments import problem1

    here = Path(__file__).resolve().parents[2] / "studies" / "problem1_table72.yaml"
    user = load_yaml(here) if here.exists() else {}
    if not user:
        try:
            import importlib.resources

            text = importlib.resources.files("optsample.studies").joinpath(
                "problem1_table72.yaml").read_text()
            from optsample.config import loads_yaml

            user = loads_yaml(text)
        except (ModuleNotFoundError, FileNotFoundError):
            user = {}
    cfg = resolve(problem1.defaults(), user)
    if quick:
        cfg["mission"]["steps"] = 500
    return cfg


def run(quick: bool) -> dict:
    """Median over missions (1 in quick form, 3 otherwise, after none: the first mission is a
    real one, CasADi graphs included) of the wall time, fit time and plan time."""
    from optsample.experiments.problem1 import run_one

    cfg = _config(quick)
    repeat = 1 if quick else 3
    walls, fits, plans = [], [], []
    for i in range(repeat):
        rec = run_one({"cfg": cfg, "strategy": "greedy", "start": [20.0, 20.0],
                       "seed": int(cfg["seed"]) + i, "keep_log": False})
        walls.append(rec["wall_time_s"])
        fits.append(rec["fit_time_s"])
        plans.append(rec["plan_time_s"])
    wall = statistics.median(walls)
    fit = statistics.median(fits)
    plan = statistics.median(plans)
    n_steps = int(cfg["mission"]["steps"])
    return {
        "mission_steps": n_steps,
        "missions_timed": repeat,
        "mission_wall_time_s_median": wall,
        "fit_time_s_median": fit,
        "plan_time_s_median": plan,
        "fit_share": fit / wall if wall > 0 else float("nan"),
        "plan_share": plan / wall if wall > 0 else float("nan"),
        "other_share (sampling, control, bookkeeping)": max(0.0, 1 - (fit + plan) / wall),
        "plan_time_per_step_ms": 1e3 * plan / n_steps,
    }
