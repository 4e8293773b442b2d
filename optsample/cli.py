"""The ``optsample`` command.

Bad input prints one line and exits 2; a failure at run time prints one line and exits 1; a traceback
is for bugs only. Subcommands import their machinery lazily so ``optsample --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

from optsample.errors import ConfigError, OptsampleError

__all__ = ["main", "build_parser"]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("optsample")
    except PackageNotFoundError:  # pragma: no cover - only when run from an uninstalled tree
        from optsample import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``optsample`` command (exposed for tests and docs)."""
    parser = argparse.ArgumentParser(
        prog="optsample",
        description="Decide where mobile sensors should measure next (D-optimal sampling, "
        "plume source seeking, C export).",
    )
    parser.add_argument("--version", action="version", version=f"optsample {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    _add_run(sub)
    check = sub.add_parser("check", help="validate a study without running it")
    check.add_argument("study", help="a study YAML file or the name of a bundled study")
    check.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")

    sub.add_parser("studies", help="list the bundled studies")

    compare = sub.add_parser("compare", help="where two studies' results.json differ, timings aside")
    compare.add_argument("first", metavar="A", help="a results folder or results.json")
    compare.add_argument("second", metavar="B", help="a results folder or results.json")

    animate = sub.add_parser("animate", help="a GIF (or MP4, with ffmpeg) of a mission from its log")
    animate.add_argument("results_dir", metavar="RESULTS_DIR", help="a folder written by optsample run")
    animate.add_argument("--run", type=int, default=0, metavar="N",
                         help="which mission log (log_*.npz, sorted by name, from 0; default 0)")
    animate.add_argument("--out", default=None, metavar="FILE",
                         help="output .gif or .mp4 (default RESULTS_DIR/animation_<log>.gif)")
    animate.add_argument("--frames", type=int, default=40, help="frames (default 40)")
    animate.add_argument("--fps", type=int, default=8, help="frames per second (default 8)")

    baselines = sub.add_parser("baselines", add_help=False,
                               help="the baselines' table (optsample baselines --help)")
    baselines.add_argument("args", nargs=argparse.REMAINDER)

    demo = sub.add_parser("demo", help="the small built-in fit demo")
    demo.add_argument("--seed", type=int, default=0)

    _add_bench(sub)
    _add_codegen(sub)
    return parser


def _add_run(sub) -> None:
    """The ``run`` command's arguments."""
    run = sub.add_parser("run", help="run a study (default: the Problem 1 Table 7.2 study)")
    run.add_argument("study", nargs="?", default=None,
                     help="a study YAML file or the name of a bundled study")
    run.add_argument("--out", default=None, help="output folder (default: results/<study name>)")
    run.add_argument("--seed", type=int, default=None, help="override the study's seed")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                     help="override a dotted key; the value is parsed as YAML")
    run.add_argument("--quick", action="store_true", help="a small, fast version of the study")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    run.add_argument("--workers", type=int, default=None,
                     help="worker processes, of the pool or of the local Dask cluster (default: cores)")
    run.add_argument("--executor", choices=("process", "dask"), default=None,
                     help="where the runs execute: a process pool (default) or a dask.distributed "
                     "cluster (needs the optional dask extra)")
    run.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                     help="run on an existing Dask cluster (implies --executor dask; default: the "
                     "environment variable OPTSAMPLE_DASK_SCHEDULER, else a local cluster)")
    run.add_argument("--resume", action="store_true",
                     help="keep the runs already in OUT/runs.jsonl (same configuration) and run the rest")


def _add_bench(sub) -> None:
    """The ``bench`` command's arguments."""
    bench = sub.add_parser("bench", help="benchmarks (medians, and ratios against a baseline)")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions, smaller problems")
    bench.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON")
    bench.add_argument("--section", action="append", default=None,
                       help="run only this section (repeatable)")
    bench.add_argument("--markdown", nargs="?", const="docs/benchmarks.md", default=None,
                       metavar="FILE", help="also write the results as Markdown with the date and "
                       "the machine (default file: docs/benchmarks.md)")


def _add_codegen(sub) -> None:
    """The ``codegen`` command's arguments."""
    codegen = sub.add_parser("codegen", help="export the symbolic functions and solvers as C")
    codegen.add_argument("--out", default="codegen_out", help="output folder")
    codegen.add_argument("--compile", action="store_true", help="build liboptsample_gen.so with gcc")
    codegen.add_argument("--model", default="advection-diffusion-2d", help="plume model name")
    codegen.add_argument("--batch-size", type=int, default=None, metavar="N",
                         help="samples per call of osm_fim / osm_gn_step (default 256)")
    codegen.add_argument("--n-agents", type=int, default=None, metavar="A",
                         help="agents in the formation of osm_logdet_fim_grad / osm_rhc (default 4)")
    codegen.add_argument("--rhc-horizon", type=int, default=None, metavar="N",
                         help="horizon of the exported receding-horizon solver osm_rhc")
    codegen.add_argument("--no-rhc", action="store_true", help="do not export osm_rhc (faster build)")


def _animate(args: argparse.Namespace) -> int:
    """``optsample animate``: the ``--run``-th mission log of a results folder, drawn beside the
    truth and the model its ``config.yaml`` describes (a study with an analytic plume)."""
    import numpy as np

    from optsample.config import load_yaml
    from optsample.experiments.common import analytic_plume
    from optsample.experiments.problem1 import logdet_curve
    from optsample.plotting.animation import animate_mission, mission_logs

    if args.fps < 1:
        raise ConfigError(f"--fps must be >= 1, got {args.fps}")
    d = Path(args.results_dir)
    logs = mission_logs(d)
    if not logs:
        raise ConfigError(f"RESULTS_DIR {str(d)!r} holds no mission logs (log_*.npz); run the study "
                          f"with its logs on")
    if not 0 <= args.run < len(logs):
        raise ConfigError(f"--run must be in 0..{len(logs) - 1} ({len(logs)} logs), got {args.run}")
    if not (d / "config.yaml").exists():
        raise ConfigError(f"RESULTS_DIR {str(d)!r} has no config.yaml")
    cfg = load_yaml(d / "config.yaml")
    plume = analytic_plume(cfg)
    log = logs[args.run]
    with np.load(log, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    noise = float(cfg.get("measurement", {}).get("noise_std", 1.0))
    curve = logdet_curve(plume["model"], SimpleNamespace(**arrays, n_steps=len(arrays["velocity"])),
                         plume["theta"], noise, plume["wind"])
    res = animate_mission(arrays, model=plume["model"], truth_theta=plume["theta"],
                          truth_field=plume["truth"], wind=plume["wind"], extent=plume["extent"],
                          out=Path(args.out) if args.out else d / f"animation_{log.stem[4:]}.gif",
                          logdet_truth=curve, n_frames=args.frames, fps=args.fps,
                          title=log.stem[4:])
    print(f"wrote {res.path} ({res.n_frames} frames, {res.writer}) from {log.name} "
          f"(run {args.run} of {len(logs)})")
    return 0


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "demo":
        from optsample.demo import fit_demo

        print(fit_demo(seed=args.seed))
        return 0
    if args.command == "run":
        from optsample import study as study_mod

        if args.study is None and not study_mod.has_default_study():
            from optsample.demo import fit_demo

            print(fit_demo(seed=0 if args.seed is None else args.seed))
            return 0
        return study_mod.cli_run(args)
    if args.command == "check":
        from optsample import study as study_mod

        return study_mod.cli_check(args)
    if args.command == "studies":
        from optsample import study as study_mod

        for name in study_mod.bundled_studies():
            print(name)
        return 0
    if args.command == "animate":
        return _animate(args)
    if args.command == "compare":
        from optsample.compare import diff_results, load_results

        try:
            diff = diff_results(load_results(args.first), load_results(args.second))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"compare: cannot read results ({exc})") from None
        for line in diff:
            print(line)
        return 1 if diff else 0
    if args.command == "baselines":
        from optsample import study as study_mod
        from optsample.experiments.baseline_table import main as table_main

        table_main(args.args, study_mod.load_study)
        return 0
    if args.command == "bench":
        from optsample.bench import cli_bench

        return cli_bench(args)
    if args.command == "codegen":
        from optsample.codegen import cli_codegen

        return cli_codegen(args)
    build_parser().print_help()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``optsample`` console script; returns the exit status."""
    # The command only writes figures to files: no GUI backend, no display needed. Library users
    # keep whatever backend they chose.
    os.environ.setdefault("MPLBACKEND", "Agg")
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except ConfigError as exc:
        print(f"optsample: error: {exc}", file=sys.stderr)
        return 2
    except OptsampleError as exc:
        print(f"optsample: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("optsample: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
