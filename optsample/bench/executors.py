"""Benchmark section ``executors``: what one mission costs inside a worker of the process pool and
of optsample's Dask LocalCluster (:data:`optsample.runner.executors.LOCAL_WORKER_CONFIG`), cold
and warm; docs/performance.md.
"""

from __future__ import annotations

import statistics
import time

__all__ = ["run", "timed_mission"]


def timed_mission(task: dict) -> dict:
    """Run one Problem 1 mission; its wall and CPU times (s) measured where it ran."""
    import resource

    from optsample.experiments.problem1 import run_one

    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t, p, w = time.thread_time(), time.process_time(), time.perf_counter()
    run_one(task)
    wall, thread, process = time.perf_counter() - w, time.thread_time() - t, time.process_time() - p
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    children = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    return {"wall": wall, "thread": thread, "process": process, "children": children}


def _tasks(n: int, steps: int) -> list[dict]:
    from optsample.study import load_study

    cfg = load_study(None, [f"mission.steps={steps}"], quick=True).config
    return [{"cfg": cfg, "strategy": "greedy", "start": list(cfg["starts"][0]), "seed": s,
             "keep_log": False} for s in range(n)]


def _measure(kind: str, tasks: list[dict], workers: int) -> list[dict]:
    from concurrent.futures import ProcessPoolExecutor

    from optsample.runner.executors import open_executor

    pool = ProcessPoolExecutor(workers) if kind == "pool" else open_executor("dask", workers)
    with pool as ex:
        return [f.result() for f in [ex.submit(timed_mission, t) for t in tasks]]


def run(quick: bool = False) -> dict:
    """``optsample bench --section executors``: medians of the cold and warm missions' times."""
    from optsample.runner import dask_available

    workers = 2
    tasks = _tasks(4 if quick else 6, 60 if quick else 150)
    out: dict = {"executors_tasks": f"{len(tasks)} greedy missions of "
                                    f"{tasks[0]['cfg']['mission']['steps']} steps, {workers} workers"}
    kinds = ["pool"] + (["dask"] if dask_available() else [])
    if len(kinds) == 1:
        out["dask"] = "not installed (pip install 'optsample[dask]')"
    for kind in kinds:
        t0 = time.perf_counter()
        res = _measure(kind, tasks, workers)
        out[f"{kind}_total_wall_s"] = time.perf_counter() - t0
        for part, rows in (("cold", res[:workers]), ("warm", res[workers:])):
            for what in ("wall", "thread", "process", "children"):
                out[f"{kind}_{part}_{what}_s"] = statistics.median(r[what] for r in rows)
    for kind in kinds[1:]:
        for part in ("cold", "warm"):
            cpu = out[f"{kind}_{part}_process_s"] + out[f"{kind}_{part}_children_s"]
            base = out[f"pool_{part}_process_s"] + out[f"pool_{part}_children_s"]
            out[f"{kind}_over_pool_{part}_cpu"] = cpu / base if base > 0 else float("nan")
            out[f"{kind}_over_pool_{part}_wall"] = (out[f"{kind}_{part}_wall_s"]
                                                    / out[f"pool_{part}_wall_s"])
    return out
