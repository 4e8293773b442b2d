"""Studies: a YAML file -> an experiment run -> ``results.json``, ``config.yaml``, figures and logs.

A study file names its experiment with ``kind:``; :data:`KINDS` maps each kind to the module
``optsample.experiments.<kind>``, which provides ``SCHEMA`` (its keys declared once, see
:mod:`optsample.config`), ``defaults()``, ``validate(cfg)``, ``quick(cfg)``, ``run(cfg, ctx)`` and
``summary(results)``. A study is named by its ``name:`` key, else after its file.
This module resolves the configuration (strict keys, typed
values, ``--set`` overrides, ``--seed``), writes the resolved ``config.yaml`` before the run and
``results.json`` after it, and offers :func:`map_runs`, the process pool that independent runs share.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.resources
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from optsample import config as config_mod
from optsample.errors import ConfigError

__all__ = [
    "KINDS", "DEFAULT_STUDY", "RunContext", "Study", "bundled_studies", "has_default_study",
    "load_study", "run_study", "map_runs", "to_jsonable", "cli_run", "cli_check",
]

#: Study kind -> experiment module.
KINDS: dict[str, str] = {
    "problem1": "optsample.experiments.problem1",
    "problem2": "optsample.experiments.problem2",
    "greedy_vs_horizon": "optsample.experiments.greedy_vs_horizon",
    "static_vs_moving": "optsample.experiments.static_vs_moving",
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
    """

    out: Path
    workers: int = 1
    quick: bool = False
    progress: bool = False
    seed: int = 0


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


def _kind_available(kind: str) -> bool:
    try:
        importlib.import_module(KINDS[kind])
    except ModuleNotFoundError as exc:
        if exc.name == KINDS[kind]:
            return False
        raise
    return True


def has_default_study() -> bool:
    """Whether the default study and its experiment are part of this installation."""
    return DEFAULT_STUDY in bundled_studies() and _kind_available("problem1")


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
    cfg = config_mod.resolve(getattr(module, "SCHEMA", None) or module.defaults(), user, overrides)
    if seed is not None:
        if "seed" not in cfg:
            raise ConfigError(f"study kind {user['kind']!r} has no seed to override")
        cfg["seed"] = int(seed)
    if not cfg.get("name"):  # named after its file (or the bundled study), never a default
        cfg["name"] = name
    module.validate(cfg)
    if quick:
        cfg = module.quick(cfg)
        module.validate(cfg)
    return Study(name=str(cfg["name"]), kind=user["kind"], module=module, config=cfg, source=source)


# ----------------------------------------------------------------------------- running
def to_jsonable(obj: Any) -> Any:
    """Plain JSON types from numpy arrays/scalars, dataclasses, tuples and paths.

    Non-finite floats become ``None`` (JSON has no NaN or infinity); readers treat ``None`` as
    "not available".
    """
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def map_runs(fn: Callable[[Any], Any], tasks: Iterable[Any], *, workers: int = 1, progress: bool = False,
             desc: str = "runs") -> list:
    """``[fn(t) for t in tasks]``, in a pool of ``workers`` processes, in the order of ``tasks``.

    ``fn`` must be a module-level function and each task picklable. With ``workers <= 1`` (or a
    single task) the runs happen in this process, which is what tests and debuggers want.
    """
    tasks = list(tasks)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=desc, file=sys.stderr, leave=False)
    try:
        if workers <= 1 or len(tasks) <= 1:
            out = []
            for t in tasks:
                out.append(fn(t))
                if bar is not None:
                    bar.update(1)
            return out
        results: list = [None] * len(tasks)
        with ProcessPoolExecutor(max_workers=min(workers, len(tasks))) as pool:
            futures = {pool.submit(fn, t): i for i, t in enumerate(tasks)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                if bar is not None:
                    bar.update(1)
        return results
    finally:
        if bar is not None:
            bar.close()


def run_study(study: Study, out: str | Path, *, workers: int | None = None, progress: bool = False,
              quick: bool = False) -> dict:
    """Run a loaded study, writing ``out/config.yaml`` first and ``out/results.json`` last.

    Returns the results as written (plain JSON types).
    """
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(out)!r} cannot be created: {exc.strerror}") from None
    config_mod.dump_yaml(study.config, out / "config.yaml")
    ctx = RunContext(out=out, workers=default_workers() if workers is None else max(1, int(workers)),
                     quick=quick, progress=progress, seed=int(study.config.get("seed", 0) or 0))
    t0 = time.perf_counter()
    body = study.module.run(study.config, ctx)
    from optsample import __version__

    results = {
        "study": study.name, "kind": study.kind, "optsample_version": __version__,
        "seed": ctx.seed, "quick": quick, **to_jsonable(body),
        "wall_time_s": time.perf_counter() - t0,
    }
    results = to_jsonable(results)
    with open(out / "results.json", "w", encoding="utf-8") as fh:
        json.dump(results, fh, indent=2, allow_nan=False)
        fh.write("\n")
    return results


def cli_run(args) -> int:
    """``optsample run``: exit 0 on success (errors are raised and mapped by the CLI)."""
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    study = load_study(args.study, args.overrides, seed=args.seed, quick=args.quick)
    out = Path(args.out) if args.out else Path("results") / study.name
    progress = (not args.quiet) and sys.stderr.isatty()
    results = run_study(study, out, workers=args.workers, progress=progress, quick=args.quick)
    summary = getattr(study.module, "summary", None)
    if summary is not None and not args.quiet:
        print(summary(results))
    print(f"wrote {out / 'results.json'} ({results['wall_time_s']:.1f} s)")
    return 0


def cli_check(args) -> int:
    """``optsample check``: validate only."""
    study = load_study(args.study, args.overrides)
    print(f"ok: study {study.name!r} (kind {study.kind}) from {study.source} is valid")
    return 0
