"""The local Dask cluster's workers run with the settings of LOCAL_WORKER_CONFIG."""

from __future__ import annotations

import os

import pytest

from optsample.runner.executors import LOCAL_WORKER_CONFIG, dask_available, open_executor

pytestmark = pytest.mark.skipif(not dask_available(), reason="dask.distributed not installed")


def _worker_settings() -> dict:
    import dask

    return {"profile": dask.config.get("distributed.worker.profile.enabled"),
            "malloc_trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"),
            "omp": os.environ.get("OMP_NUM_THREADS")}


def test_local_cluster_workers_without_profiler_and_malloc_trim(monkeypatch):
    """Oracle: specification (docs/runner.md). Inside a worker of the local cluster dask's
    statistical profiler is off and dask's MALLOC_TRIM_THRESHOLD_ is not set (this process has
    none), while its one OpenMP/BLAS thread per worker stays; the setting is scoped to the cluster
    (this process's dask config is unchanged afterwards)."""
    import dask

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    before = dask.config.get("distributed.worker.profile.enabled")
    with open_executor("dask", 1) as ex:
        got = ex.submit(_worker_settings).result()
    assert got == {"profile": False, "malloc_trim": None, "omp": "1"}
    assert LOCAL_WORKER_CONFIG["distributed.worker.profile.enabled"] is False
    assert dask.config.get("distributed.worker.profile.enabled") == before
