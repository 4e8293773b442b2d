"""Studies: a YAML file -> an experiment run -> ``results.json``, ``config.yaml``, figures and logs.

:data:`KINDS` maps a study's ``kind:`` to ``optsample.experiments.<kind>``, which provides
``SCHEMA``, ``CHECKS``, ``quick(cfg)``, ``run(cfg, ctx)`` and ``summary(results)``.
:func:`load_study` resolves and validates a study (``--set``, ``--seed``, ``--quick``);
:func:`run_study` writes ``config.yaml`` before the run and ``results.json`` after it; the
experiment's runs go through :func:`map_runs` (docs/runner.md). See ``docs/experiments.md``.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.resources
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from optsample import config as config_mod
from optsample.errors import ConfigError
from optsample.runner import RunList, RunStore, config_hash, map_runs, to_jsonable

__all__ = [
    "KINDS", "DEFAULT_STUDY", "RunContext", "Study", "bundled_studies", "has_default_study",
    "load_study", "run_study", "map_runs", "RunList", "to_jsonable", "cli_run", "cli_check",
    "study_hash",
]

#: Study kind -> experiment module.
KINDS: dict[str, str] = {
    "problem1": "optsample.experiments.problem1",
    "problem2": "optsample.experiments.problem2",
    "greedy_vs_horizon": "optsample.experiments.greedy_vs_horizon",
    "static_vs_moving": "optsample.experiments.static_vs_moving",
    "problem1_family": "optsample.experiments.problem1_family",
}

#: The study ``optsample run`` runs without an argument.
DEFAULT_STUDY = "problem1_table72"


@dataclass(frozen=True)
class RunContext:
    """What an experiment's ``run`` may use besides its configuration.

    Attributes
    ----------
    out : Path
        Folder for figures (PNG) and logs (``.npz``); it exists.
    workers : int
        Worker processes for independent runs (1 runs them in this process).
    quick : bool
        Whether this is the ``--quick`` form.
    progress : bool
        Whether to show a progress bar.
    seed : int
        The study's seed (also in the configuration).
    executor : {"process", "dask"}
        Where :func:`map_runs` runs the tasks (see :mod:`optsample.runner.executors`).
    scheduler : str, optional
        Address of an existing Dask scheduler (``dask`` only; None: a local cluster).
    store : RunStore, optional
        The study folder's run record (``runs.jsonl``): finished runs are appended to it and, on
        resume, reloaded from it. None: nothing is recorded.
    """

    out: Path
    workers: int = 1
    quick: bool = False
    progress: bool = False
    seed: int = 0
    executor: str = "process"
    scheduler: str | None = None
    store: RunStore | None = None

    @property
    def in_process(self) -> bool:
        """Whether :func:`map_runs` runs the tasks in this process (objects in a task need not
        pickle cheaply)."""
        return self.executor == "process" and self.workers <= 1


@dataclass(frozen=True)
class Study:
    """A resolved, validated study: its name, kind, experiment module and configuration."""

    name: str
    kind: str
    module: ModuleType
    config: dict
    source: str


# ----------------------------------------------------------------------------- finding studies
def _studies_dir():
    return importlib.resources.files("optsample.studies")


def bundled_studies() -> list[str]:
    """Names of the studies shipped with optsample (``studies/*.yaml``)."""
    try:
        entries = list(_studies_dir().iterdir())
    except (ModuleNotFoundError, FileNotFoundError):
        return []
    return sorted(e.name[:-5] for e in entries if e.name.endswith(".yaml"))


def has_default_study() -> bool:
    """Whether the default study and its experiment are part of this installation."""
    if DEFAULT_STUDY not in bundled_studies():
        return False
    try:
        _experiment("problem1")
    except ConfigError:  # the experiment's module is not installed
        return False
    return True


def _read_study(study: str) -> tuple[dict, str, str]:
    """(content, name, source) of a study given as a path or as a bundled name."""
    path = Path(study)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise ConfigError(f"study file {study!r} does not exist")
        return config_mod.load_yaml(path), path.stem, str(path)
    names = bundled_studies()
    if study not in names:
        close = difflib.get_close_matches(study, names, n=1, cutoff=0.4)
        hint = f"; did you mean {close[0]!r}?" if close else f"; bundled studies: {', '.join(names)}"
        raise ConfigError(f"study {study!r} is neither a file nor a bundled study{hint}")
    text = (_studies_dir() / f"{study}.yaml").read_text(encoding="utf-8")
    return config_mod.loads_yaml(text, source=f"{study}.yaml"), study, f"bundled:{study}"


def _experiment(kind: Any) -> ModuleType:
    if not isinstance(kind, str) or kind not in KINDS:
        close = difflib.get_close_matches(str(kind), list(KINDS), n=1, cutoff=0.4)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"kind must be one of {sorted(KINDS)}, got {kind!r}{hint}")
    try:
        return importlib.import_module(KINDS[kind])
    except ModuleNotFoundError as exc:
        if exc.name == KINDS[kind]:
            raise ConfigError(f"kind {kind!r} is not available in this version of optsample") from None
        raise


def load_study(study: str | None = None, overrides: Sequence[str] = (), *, seed: int | None = None,
               quick: bool = False) -> Study:
    """Read, resolve and validate a study.

    Parameters
    ----------
    study : str, optional
        A YAML file or the name of a bundled study (default :data:`DEFAULT_STUDY`).
    overrides : sequence of str
        ``"dotted.key=value"`` items (values parsed as YAML), applied after the file.
    seed : int, optional
        Replaces the study's ``seed``.
    quick : bool
        Apply the experiment's ``quick`` form (after the overrides).

    Raises
    ------
    ConfigError
        For any problem with the study, in one line.
    """
    user, name, source = _read_study(DEFAULT_STUDY if study is None else study)
    if "kind" not in user:
        raise ConfigError(f"{source}: missing key 'kind' (one of {sorted(KINDS)})")
    module = _experiment(user["kind"])
    cfg = config_mod.resolve(module.SCHEMA, user, overrides)
    if seed is not None:
        if "seed" not in cfg:
            raise ConfigError(f"study kind {user['kind']!r} has no seed to override")
        cfg["seed"] = int(seed)
    if not cfg.get("name"):  # named after its file (or the bundled study), never a default
        cfg["name"] = name
    config_mod.validate_config(module.SCHEMA, cfg, module.CHECKS)
    if quick:
        cfg = module.quick(cfg)
        config_mod.validate_config(module.SCHEMA, cfg, module.CHECKS)
    return Study(name=str(cfg["name"]), kind=user["kind"], module=module, config=cfg, source=source)


# ----------------------------------------------------------------------------- running
def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def study_hash(study: Study, quick: bool = False) -> str:
    """Hash of what makes a study's runs what they are: its kind, resolved configuration and
    ``--quick``. A folder's runs are resumed only under the same hash."""
    return config_hash({"kind": study.kind, "config": study.config, "quick": bool(quick)})


def run_study(study: Study, out: str | Path, *, workers: int | None = None, progress: bool = False,
              quick: bool = False, executor: str = "process", scheduler: str | None = None,
              resume: bool = False) -> dict:
    """Run a loaded study, writing ``out/config.yaml`` first, every finished run to
    ``out/runs.jsonl`` as it finishes, and ``out/results.json`` last.

    Parameters
    ----------
    executor, scheduler
        Where the runs execute (:class:`RunContext`).
    resume : bool
        Keep the runs ``out`` holds already and run only the others; the results equal an
        uninterrupted run's, timings aside. ConfigError (the folder left as it was) when its runs
        were made with another configuration (:func:`study_hash`, recorded with every run).

    Returns the results as written (plain JSON types). Runs that raised are listed under
    ``failed_runs`` (with ``n_failed_runs``; both keys only when some run failed) and left out of
    the experiment's records and summaries.
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r} cannot be created: {exc.strerror}") from None
    store = RunStore(out, study_hash(study, quick), resume=resume)
    config_mod.dump_yaml(study.config, out / "config.yaml")
    ctx = RunContext(out=out, workers=default_workers() if workers is None else max(1, int(workers)),
                     quick=quick, progress=progress, seed=int(study.config.get("seed", 0) or 0),
                     executor=executor, scheduler=scheduler, store=store)
    t0 = time.perf_counter()
    body = study.module.run(study.config, ctx)
    from optsample import __version__

    results = {
        "study": study.name, "kind": study.kind, "optsample_version": __version__,
        "seed": ctx.seed, "quick": quick, **to_jsonable(body),
        "wall_time_s": time.perf_counter() - t0,
    }
    if store.failed:
        results["n_failed_runs"] = len(store.failed)
        results["failed_runs"] = list(store.failed)
    results = to_jsonable(results)
    with open(out / "results.json", "w", encoding="utf-8") as fh:
        json.dump(results, fh, indent=2, allow_nan=False)
        fh.write("\n")
    return results


def _finished_runs(out: Path) -> int:
    """How many runs ``out/runs.jsonl`` records as finished ok (0 without the file)."""
    from optsample.runner.store import RUNS_FILE, read_entries

    try:
        return sum(1 for e in read_entries(out / RUNS_FILE).values() if e.get("status") == "ok")
    except OSError:
        return 0


def cli_run(args) -> int:
    """``optsample run``: exit 0 on success, 1 when some run failed (everything else written);
    errors are raised and mapped by the CLI."""
    from optsample.runner.executors import check_executor, resolve_scheduler

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    executor = getattr(args, "executor", None)
    scheduler = getattr(args, "scheduler", None)
    if executor is None:
        executor = "dask" if scheduler else "process"
    check_executor(executor)
    if executor == "dask":
        scheduler = resolve_scheduler(scheduler)
    elif scheduler:
        raise ConfigError(f"--scheduler {scheduler!r} needs --executor dask, got --executor {executor}")
    study = load_study(args.study, args.overrides, seed=args.seed, quick=args.quick)
    out = Path(args.out) if args.out else Path("results") / study.name
    progress = (not args.quiet) and sys.stderr.isatty()
    resume = bool(getattr(args, "resume", False))
    before = _finished_runs(out) if resume else 0
    results = run_study(study, out, workers=args.workers, progress=progress, quick=args.quick,
                        executor=executor, scheduler=scheduler,
                        resume=resume)
    summary = getattr(study.module, "summary", None)
    if summary is not None and not args.quiet:
        print(summary(results))
    note = f", {before} finished runs reused from {out / 'runs.jsonl'}" if before else ""
    print(f"wrote {out / 'results.json'} ({results['wall_time_s']:.1f} s{note})")
    n_failed = int(results.get("n_failed_runs", 0))
    if n_failed:
        first = results["failed_runs"][0]
        print(f"optsample: failed: {n_failed} runs raised (failed_runs in results.json); the first: "
              f"{first['error']}", file=sys.stderr)
        return 1
    return 0


def cli_check(args) -> int:
    """``optsample check``: validate only."""
    study = load_study(args.study, args.overrides)
    print(f"ok: study {study.name!r} (kind {study.kind}) from {study.source} is valid")
    return 0
