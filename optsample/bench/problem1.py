"""Benchmark section ``problem1``: one greedy mission of ``studies/problem1_table72.yaml`` as the
study runs it, its wall and CPU times, and the share of its CPU time per part (:data:`PARTS`,
from ``cProfile``); docs/performance.md.
"""

from __future__ import annotations

import cProfile
import pstats
import statistics
import time

__all__ = ["run", "profile_shares", "PARTS"]

#: Profile parts: label -> (function name, path fragment) pairs whose cumulative time counts.
PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "global start": (("global_start", "estimation/start.py"),),
    "local fits": (("fit", "estimation/estimator.py"),),
    "FIM updates (6.2)": (("fisher_information", "estimation/fisher.py"),
                          ("fim_increment", "estimation/fisher.py")),
    "log det FIM": (("logdet_scaled", "estimation/fisher.py"),),
    "planning": (("plan_step", "mission/steps.py"),),
    "controller (4.1)/(4.8)/(5.6)": (("move_fleet", "mission/steps.py"),),
    "sampling (truth + noise)": (("take_sample", "mission/steps.py"),),
    "region projection": (("move_centre", "mission/steps.py"),),
}


def _config(quick: bool) -> dict:
    """The default study's resolved configuration (500 steps in quick form)."""
    from optsample.study import load_study

    cfg = load_study("problem1_table72").config
    if quick:
        cfg["mission"]["steps"] = 500
    return cfg


def _mission(cfg: dict) -> tuple[dict, float, float]:
    """(run record, wall s, CPU s) of the benchmark's mission."""
    from optsample.experiments.problem1 import run_one

    task = {"cfg": cfg, "strategy": "greedy", "start": [20.0, 20.0], "seed": int(cfg["seed"]),
            "keep_log": False}
    w0, c0 = time.perf_counter(), time.process_time()
    rec = run_one(task)
    return rec, time.perf_counter() - w0, time.process_time() - c0


def profile_shares(cfg: dict) -> dict[str, float]:
    """Share of one mission's CPU time per part of :data:`PARTS` (and "other"), from a cProfile
    run with the CPU clock."""
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    _mission(cfg)
    prof.disable()
    stats = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = max(v[3] for (f, _l, name), v in stats.items() if name == "run_one")
    shares: dict[str, float] = {}
    for label, keys in PARTS.items():
        ct = sum(v[3] for (f, _l, name), v in stats.items()
                 if any(name == fn and f.replace("\\", "/").endswith(path) for fn, path in keys))
        shares[label] = ct / total if total > 0 else float("nan")
    shares["other (bookkeeping, set-up)"] = max(0.0, 1.0 - sum(shares.values()))
    return shares


def run(quick: bool) -> dict:
    """Timed missions after one untimed one, and a profile of one more."""
    cfg = _config(quick)
    rounds = 1 if quick else 3
    _mission(cfg)  # JIT compilations, once per process
    timed = [_mission(cfg) for _ in range(rounds)]
    rec = timed[-1][0]
    out: dict = {
        "mission_steps": int(cfg["mission"]["steps"]),
        "rounds": rounds,
        "wall_s_median": statistics.median(t[1] for t in timed),
        "cpu_s_median": statistics.median(t[2] for t in timed),
        "fits": rec["n_fits"],
        "first trusted step": rec["first_trusted_step"],
    }
    for label, share in profile_shares(cfg).items():
        out[f"share: {label}"] = share
    return out
