"""The study runner (optsample.runner): executors, the runs.jsonl record, --resume, failed runs.

Every end-to-end test runs the same tiny Problem 1 study (four missions of 40 steps starting on the
plume, so that every fit converges and the seeds give different estimates) through the command
line, and compares ``results.json`` files with :func:`optsample.compare.diff_results` (timings
aside, floats bit-equal). The reference is one uninterrupted run in this process (``--workers 1``).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import _faults
import pytest

from optsample.cli import main
from optsample.compare import diff_results, load_results
from optsample.runner import map_runs
from optsample.runner.engine import RunFailed
from optsample.runner.store import RunStore, read_entries

#: 2 greedy seeds + 1 static + 1 lawnmower, 40 steps from (80, 80) after the release: ~0.5 s each.
#: The lawnmower and greedy of seed 0 are one task (greedy goes on from the lawnmower's snapshot,
#: problem1.simulate_shared_sweep), so runs.jsonl holds 3 lines for the 4 runs.
# sampling starts 30 s after the release (t0 = 30 s), so the release-time search must reach back
# before the start of sampling: t0_min = 0 (the schema's default window starts at t_start)
TINY = ["problem1_table72", "--quiet", "--set", "mission.steps=40", "--set", "mission.t_start=60",
        "--set", "fit.global_start.t0_min=0.0",
        "--set", "monte_carlo.seeds=2", "--set", "baselines.seeds=1", "--set", "output.figures=false",
        "--set", "starts=[[80, 80]]"]
N_RUNS = 4
N_TASKS = 3


def _run(out: Path, *extra: str) -> int:
    return main(["run", *TINY, "--out", str(out), *extra])


def _lines(out: Path) -> list[dict]:
    return [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines() if x.strip()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The tiny study, uninterrupted, in this process."""
    out = tmp_path_factory.mktemp("reference")
    assert _run(out, "--workers", "1") == 0
    return out


def test_reference_is_not_vacuous(reference):
    """Property: the tiny study is informative: the greedy fits converge and its two seeds give
    different estimates (so equal results below mean equal randomness, not no randomness), and
    every run is in runs.jsonl with its record's files (JSON and npz, no pickle)."""
    res = load_results(reference)
    greedy = [r for r in res["runs"] if r["strategy"] == "greedy"]
    assert len(res["runs"]) == N_RUNS and len(greedy) == 2
    assert all(r["converged"] for r in greedy)
    assert greedy[0]["estimate"] != greedy[1]["estimate"]
    lines = _lines(reference)
    assert len(lines) == N_TASKS and {e["status"] for e in lines} == {"ok"}
    assert all((reference / e["blob"]).is_file() and e["blob"].endswith(".json") for e in lines)
    assert not list((reference / "runs").glob("*.pkl"))
    assert "n_failed_runs" not in res


@pytest.mark.slow
def test_dask_local_cluster_gives_the_process_pool_results(tmp_path, reference):
    """Second method: the same study on a Dask LocalCluster of 2 workers gives the results.json
    of a process pool of 2 workers, and both that of this process (timings aside, bit-equal
    floats)."""
    pytest.importorskip("distributed")
    assert _run(tmp_path / "dask", "--executor", "dask", "--workers", "2") == 0
    assert _run(tmp_path / "pool", "--executor", "process", "--workers", "2") == 0
    assert diff_results(load_results(tmp_path / "pool"), load_results(tmp_path / "dask")) == []
    assert diff_results(load_results(reference), load_results(tmp_path / "pool")) == []


def test_killed_study_resumed_equals_uninterrupted(tmp_path, reference):
    """Second method (the uninterrupted run) and a count: a study SIGKILLed after two tasks
    finished (the third hangs, by the tests' fault wrapper, _faults.py; the order a Problem 1 study
    runs its tasks in: the lawnmower and greedy of seed 0 together, greedy seed 1, static), then
    resumed, writes the uninterrupted results.json; runs.jsonl then holds each run once, the first two lines
    unchanged: the finished runs were reloaded, not recomputed (every computed run appends a
    line). The reloaded greedy record still carries its MissionLog (its .npz log is written)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    # from the test's own folder: run from a checkout's root, ``-m optsample`` would import the
    # source tree (without its bundled studies) instead of the installed package
    argv = ["run", *TINY, "--workers", "1", "--out", str(tmp_path)]
    proc = subprocess.Popen(_faults.command("optsample.experiments.problem1", "run_one", "hang",
                                            {"strategy": "static"}, argv),
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            cwd=tmp_path)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            path = tmp_path / "runs.jsonl"
            if path.exists() and path.read_text().count("\n") >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the study ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    before = (tmp_path / "runs.jsonl").read_text()
    assert before.count("\n") == 2 and not (tmp_path / "results.json").exists()
    assert _run(tmp_path, "--workers", "1", "--resume") == 0
    after = (tmp_path / "runs.jsonl").read_text()
    lines = _lines(tmp_path)
    assert after.startswith(before)
    assert len(lines) == N_TASKS and len({e["id"] for e in lines}) == N_TASKS
    assert diff_results(load_results(reference), load_results(tmp_path)) == []
    assert (tmp_path / "log_greedy_80_80.npz").is_file()


def test_failed_run_is_recorded_and_the_rest_completes(tmp_path, reference, monkeypatch, capsys):
    """Oracle: specification. A task made to raise (the tests' _faults.py; the lawnmower and greedy
    of seed 0, one task) is a failed run: exit 1 with one line on stderr, results.json lists it
    with its error and keeps the other two runs (equal to the reference's), runs.jsonl has its
    failed line; a resume runs it again and gives the uninterrupted results (second method)."""
    from optsample.experiments import problem1

    _faults.inject(monkeypatch, problem1, "run_one", "raise", strategy="lawnmower+greedy")
    assert _run(tmp_path, "--workers", "1") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1 runs raised" in err[0] and "InjectedFault" in err[0]
    res = load_results(tmp_path)
    assert res["n_failed_runs"] == 1
    (failed,) = res["failed_runs"]
    assert failed["key"]["strategy"] == "lawnmower+greedy" and "InjectedFault" in failed["error"]
    assert [r["strategy"] for r in res["runs"]] == ["greedy", "static"]
    ref_runs = [r for r in load_results(reference)["runs"]
                if not (r["strategy"] in ("lawnmower", "greedy") and r["seed"] == 0)]
    assert diff_results(ref_runs, res["runs"]) == []
    assert res["baselines"]["80,80"]["lawnmower"] == {"n_failed": 1}
    assert res["monte_carlo"]["80,80"]["n_failed"] == 1
    assert "static" in problem1.summary(res)  # the summary reads results with a failed run
    status = sorted(e["status"] for e in _lines(tmp_path))
    assert status == ["failed", "ok", "ok"]
    monkeypatch.undo()
    assert _run(tmp_path, "--workers", "1", "--resume") == 0
    assert diff_results(load_results(reference), load_results(tmp_path)) == []


def test_resume_into_another_configuration_exits_2(tmp_path, reference, capsys):
    """Oracle: specification. --resume into a folder made with another configuration exits 2 with
    one line (the configuration's hash recorded with every run in runs.jsonl differs), with or
    without the folder's config.yaml; the folder is left as it was."""
    shutil.copytree(reference, tmp_path / "a")
    out = tmp_path / "a"
    before = (out / "runs.jsonl").read_text()
    config = (out / "config.yaml").read_text()
    assert main(["run", *TINY, "--out", str(out), "--resume", "--set", "mission.steps=41"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0] and "another" in err[0]
    assert (out / "config.yaml").read_text() == config
    (out / "config.yaml").unlink()
    assert main(["run", *TINY, "--out", str(out), "--resume", "--set", "mission.steps=41"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "config hash" in err[0]
    assert (out / "runs.jsonl").read_text() == before


def test_executor_dask_without_dask_is_one_line_error(tmp_path):
    """Oracle: specification. With dask made unimportable, optsample still imports, and
    ``--executor dask`` exits 2 with one line naming the extra to install."""
    code = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
            "import optsample, optsample.study, optsample.runner\n"
            "from optsample.cli import main\n"
            f"sys.exit(main(['run', 'problem1_table72', '--quick', '--out', {str(tmp_path)!r},"
            " '--executor', 'dask']))\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "optsample[dask]" in lines[0]
    assert not (tmp_path / "runs.jsonl").exists()


def test_scheduler_needs_dask_executor(capsys):
    """Oracle: specification. --scheduler with --executor process is a one-line error (exit 2)."""
    assert main(["run", *TINY, "--executor", "process", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_record_round_trips_as_data(tmp_path):
    """Oracle: equality after the round trip. A record of plain values, a tuple, non-finite floats,
    numpy scalars and arrays comes back from runs/<id>.json + .npz equal (floats bit-equal, types
    as the summaries use them); the files hold no pickle (np.load with allow_pickle=False)."""
    import numpy as np

    from optsample.runner.store import decode_record, encode_record

    rec = {"a": 1, "b": float("nan"), "c": -float("inf"), "d": (1, "x"), "e": np.float64(0.1),
           "f": np.arange(6.0).reshape(2, 3), "g": [np.array([True, False]), {"h": None}]}
    tree, arrays = encode_record(rec)
    back = decode_record(tree, arrays)
    assert back["a"] == 1 and np.isnan(back["b"]) and back["c"] == -np.inf and back["d"] == (1, "x")
    assert back["e"] == 0.1 and np.array_equal(back["f"], rec["f"]) and back["g"][1] == {"h": None}
    out = map_runs(_echo, [3], store=RunStore(tmp_path, "h"))
    again = RunStore(tmp_path, "h", resume=True)
    (rid,) = [e["id"] for e in again.entries()]
    assert np.array_equal(again.load(rid)["y"], out[0]["y"]) and again.load(rid)["t"] == (3, 3.5)
    for bad in ({"f": lambda: 1}, {1: 2}, np.array([object()])):
        with pytest.raises(TypeError):
            encode_record(bad)


_BAD = {2}
_CALLS: list = []


def _boom(x):
    _CALLS.append(x)
    if x in _BAD:
        raise ValueError("two is bad")
    return x


def test_map_runs_without_a_context_raises_on_a_failed_run():
    """Oracle: specification. Library use (no study context): a failing task raises RunFailed with
    its message after the others ran; with a store, it is recorded and left out of the list."""
    with pytest.raises(RunFailed, match="ValueError: two is bad"):
        map_runs(_boom, [1, 2, 3])


def test_store_records_failures_and_drops_a_partial_line(tmp_path):
    """Oracle: specification of the record (optsample.runner.store). A store keeps the ok runs'
    records exactly (as JSON and npz), lists the failed one, and a partial last line (a kill while
    writing) is cut off when the folder is resumed."""
    store = RunStore(tmp_path, "h1")
    out = map_runs(_boom, [1, 2, 3], store=store)
    assert list(out) == [1, 3] and [f["key"]["task"] for f in out.failed] == [2]
    with open(tmp_path / "runs.jsonl", "a") as fh:
        fh.write('{"id": "trunc')
    again = RunStore(tmp_path, "h1", resume=True)
    assert (tmp_path / "runs.jsonl").read_text().endswith("\n")
    assert len(read_entries(tmp_path / "runs.jsonl")) == 3
    _BAD.clear()
    _CALLS.clear()
    try:
        out = map_runs(_boom, [1, 2, 3], store=again)
    finally:
        _BAD.add(2)
    assert list(out) == [1, 2, 3] and _CALLS == [2]  # only the failed run ran again


def _echo(x):
    import numpy as np

    return {"y": np.linspace(0.0, 1.0, x), "t": (x, x + 0.5)}


def _unpicklable(x):
    return {"x": x, "f": lambda: x}


def test_store_keeps_a_record_that_is_not_data_in_memory_only(tmp_path):
    """Oracle: specification (optsample.runner.store). A record that is not data (a function in
    it) is returned and recorded without a blob, so a resume runs it again instead of failing."""
    out = map_runs(_unpicklable, [1], store=RunStore(tmp_path, "h"))
    assert out[0]["x"] == 1
    (entry,) = read_entries(tmp_path / "runs.jsonl").values()
    assert entry["status"] == "ok" and entry["blob"] is None and entry["record"] == {"x": 1}
    assert not RunStore(tmp_path, "h", resume=True).finished(entry["id"])


@pytest.mark.slow
def test_existing_dask_cluster_by_environment_variable(tmp_path, reference, monkeypatch):
    """Second method: a study sent to an existing cluster (its scheduler address in
    OPTSAMPLE_DASK_SCHEDULER, the path used for clusters of several machines) gives the results of
    this process."""
    distributed = pytest.importorskip("distributed")
    import logging

    from optsample.runner.executors import SCHEDULER_ENV

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        monkeypatch.setenv(SCHEDULER_ENV, cluster.scheduler_address)
        assert _run(tmp_path, "--executor", "dask") == 0
    assert diff_results(load_results(reference), load_results(tmp_path)) == []


def test_unreachable_scheduler_is_one_line_error(tmp_path, monkeypatch, capsys):
    """Oracle: specification. A scheduler address where nothing answers exits 2 with one line
    naming the address, before any run."""
    pytest.importorskip("distributed")
    from optsample.runner import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    assert _run(tmp_path, "--scheduler", "tcp://127.0.0.1:9") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "tcp://127.0.0.1:9" in err[0]
    assert not (tmp_path / "results.json").exists()
