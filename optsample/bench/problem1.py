"""Benchmark section ``problem1``: one Problem 1 mission (the study's greedy strategy from (20, 20),
seed 0), today's code against the former code path, in the same process, and where the time goes.

* **fast**: the study's configuration and the default (fast) numerical paths: the compiled
  global-start grid with its block sums reused between a mission's searches
  (:mod:`optsample.estimation.start`), the compiled Fisher information of each step's samples
  (:func:`optsample.estimation.fisher_information`), one compiled call per sampling period for the
  formation controller (:meth:`optsample.robots.FormationController.advance`), and once the fit is
  trusted, a fit every ``fit.every_trusted`` samples (and at the end) instead of every
  ``fit.every``.
  Per step, the belief's samples are appended into growing buffers and its FIM and log det
  computed without per-call checks (``fim_increment``, ``logdet_scaled``), and the rectangle
  region is tested by four comparisons; the C functions come from the disk cache
  (:mod:`optsample.jitcache`).
  Before the first accepted estimate only the global searches' rounds fit
  (``fit.warm_from_prior: false``).
* **legacy**: the former paths (:func:`optsample.fastpath.legacy_paths`) and the former schedule
  (``fit.every_trusted: null``, a fit every ``fit.every`` samples throughout; ``fit.
  warm_from_prior: true``, a local fit from the a-priori values between the global searches too)
  on the same mission.

Reported: medians over interleaved rounds (legacy, fast, legacy, fast, ...) of the wall time and
of the process's CPU time (``time.process_time``: on a shared machine the wall time also counts
the other processes' turns, the CPU time much less), the ratios legacy / fast, the largest
difference between the two final estimates in units of the fast estimate's Cramér–Rao std, and
the share of a mission's CPU time per part (a ``cProfile`` run of each path with the CPU clock;
the profiler's own overhead inflates the parts made of many small calls, so the shares are a
guide, the timed rounds are the measurement). The first fast mission is run untimed first, so the
one-off JIT compilations (about 1-2 s per process) are not in the medians.

Never pass/fail: the machine is shared and noisy.
"""

from __future__ import annotations

import copy
import cProfile
import pstats
import statistics
import time
from pathlib import Path

import numpy as np

__all__ = ["run", "profile_shares", "PARTS"]

#: Profile parts: label -> (function name, path fragment) pairs whose cumulative time counts.
PARTS: dict[str, tuple[tuple[str, str], ...]] = {
    "global start": (("global_start", "estimation/start.py"),),
    "local fits": (("fit", "estimation/nls.py"),),
    "FIM updates (6.2)": (("fisher_information", "estimation/fisher.py"),
                          ("fim_increment", "estimation/fisher.py")),
    "log det FIM": (("logdet_spd", "estimation/fisher.py"), ("logdet_scaled", "estimation/fisher.py")),
    "planning": (("plan", "planning/base.py"), ("plan_step", "optsample/mission.py")),
    "controller (4.1)/(4.8)/(5.6)": (("advance", "robots/controller.py"),
                                     ("step", "robots/controller.py")),
    "sampling (truth + noise)": (("measure", "world/field.py"),),
    "region projection": (("_project_centre", "optsample/mission.py"),
                          ("move_centre", "optsample/mission.py")),
}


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


def _legacy_config(cfg: dict) -> dict:
    out = copy.deepcopy(cfg)
    out["fit"]["every_trusted"] = None  # the former schedule: every fit.every samples throughout
    out["fit"]["warm_from_prior"] = True  # and a local fit from the a-priori values in between
    return out


def _mission(cfg: dict, legacy: bool) -> tuple[dict, float, float]:
    """(run record, wall s, CPU s) of the benchmark's mission."""
    from optsample.experiments.problem1 import run_one
    from optsample.fastpath import legacy_paths

    task = {"cfg": _legacy_config(cfg) if legacy else cfg, "strategy": "greedy",
            "start": [20.0, 20.0], "seed": int(cfg["seed"]), "keep_log": False}
    with legacy_paths(legacy):
        w0, c0 = time.perf_counter(), time.process_time()
        rec = run_one(task)
        return rec, time.perf_counter() - w0, time.process_time() - c0


def profile_shares(cfg: dict, legacy: bool) -> dict[str, float]:
    """Share of one mission's CPU time per part of :data:`PARTS` (and "other"), from a cProfile
    run with the CPU clock."""
    prof = cProfile.Profile(time.process_time)
    prof.enable()
    _mission(cfg, legacy)
    prof.disable()
    stats = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = max(v[3] for (f, _l, name), v in stats.items() if name == "run_one")
    shares: dict[str, float] = {}
    for label, keys in PARTS.items():
        ct = 0.0
        for (f, _l, name), v in stats.items():
            if any(name == fn and f.replace("\\", "/").endswith(path) for fn, path in keys):
                ct += v[3]
        shares[label] = ct / total if total > 0 else float("nan")
    shares["other (bookkeeping, set-up)"] = max(0.0, 1.0 - sum(shares.values()))
    return shares


def run(quick: bool) -> dict:
    """Legacy and fast missions interleaved (1 round in quick form, 3 otherwise) after one untimed
    fast mission, and a profile of each path (of the fast one only in quick form)."""
    from optsample.experiments.problem1 import PARAMS

    cfg = _config(quick)
    rounds = 1 if quick else 3
    _mission(cfg, legacy=False)  # JIT compilations, once per process
    walls = {True: [], False: []}
    cpus = {True: [], False: []}
    recs = {}
    for _ in range(rounds):
        for legacy in (True, False):
            rec, wall, cpu = _mission(cfg, legacy)
            walls[legacy].append(wall)
            cpus[legacy].append(cpu)
            recs[legacy] = rec
    fast, old = recs[False], recs[True]
    est_f = np.array([fast["estimate"][k] for k in PARAMS])
    est_o = np.array([old["estimate"][k] for k in PARAMS])
    std = np.array([fast["crlb_std"][k] for k in PARAMS])
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = float(np.max(np.abs(est_f - est_o) / std))
    wl, wf = statistics.median(walls[True]), statistics.median(walls[False])
    cl, cf = statistics.median(cpus[True]), statistics.median(cpus[False])
    out: dict = {
        "mission_steps": int(cfg["mission"]["steps"]),
        "rounds (legacy, fast interleaved)": rounds,
        "legacy_wall_s_median": wl,
        "fast_wall_s_median": wf,
        "speed-up wall (legacy / fast)": wl / wf if wf > 0 else float("nan"),
        "legacy_cpu_s_median": cl,
        "fast_cpu_s_median": cf,
        "speed-up CPU (legacy / fast)": cl / cf if cf > 0 else float("nan"),
        "legacy fits / fast fits": f"{old['n_fits']} / {fast['n_fits']}",
        "first trusted step legacy / fast": f"{old['first_trusted_step']} / "
                                             f"{fast['first_trusted_step']}",
        "max |estimate gap| / CRLB std": gap,
    }
    for legacy in ((False,) if quick else (True, False)):
        tag = "legacy" if legacy else "fast"
        for label, share in profile_shares(cfg, legacy).items():
            out[f"{tag} share: {label}"] = share
    return out
