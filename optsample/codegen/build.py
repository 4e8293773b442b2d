"""Writing, compiling and the command line of the C export: :func:`generate`, ``optsample codegen``."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca

from optsample.codegen.c_source import (
    CFLAGS,
    EXAMPLE_NAME,
    LIB_NAME,
    RHC_CFLAGS,
    RHC_SOURCE,
    batch_source,
    header_text,
    makefile_text,
    wrapper_source,
)
from optsample.codegen.functions import (
    DEFAULT_BATCH_SIZE,
    DEFAULT_N_AGENTS,
    ExportedFunctions,
    export_functions,
)
from optsample.errors import OptsampleError
from optsample.models import PlumeModel


@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate` wrote.

    Attributes
    ----------
    out : Path
        The output folder.
    files : tuple of Path
        The files written (source, header, Makefile, example).
    functions : tuple of str
        The exported ``osm_*`` functions.
    skipped : dict
        Functions not exported, with the reason.
    library : Path or None
        ``liboptsample_gen.so`` when compiled.
    example : Path or None
        The example program when compiled.
    batch_size : int
    n_agents : int
    model : str
    compiler_messages : str
        The compiler's warnings (empty when clean or not compiled).
    """

    out: Path
    files: tuple
    functions: tuple
    skipped: dict
    library: Path | None
    example: Path | None
    batch_size: int
    n_agents: int
    model: str
    compiler_messages: str = ""


def find_compiler(cc: str | None = None) -> str | None:
    """Path of the C compiler (``cc``, else ``$CC``, else ``gcc``), or None when there is none."""
    name = cc or os.environ.get("CC") or "gcc"
    return shutil.which(name)


def _run_cc(cmd: list[str], cwd: Path) -> str:
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise OptsampleError(f"C compilation failed ({' '.join(cmd)}): "
                             f"{proc.stderr.strip().splitlines()[-1:] or proc.returncode}")
    return proc.stderr


def _compiler(cc: str | None) -> str:
    compiler = find_compiler(cc)
    if compiler is None:
        raise OptsampleError(f"no C compiler found ({cc or os.environ.get('CC') or 'gcc'} is not on "
                             "PATH); the sources are written, build them with the Makefile")
    return compiler


def compile_library(out: str | os.PathLike, *, cc: str | None = None,
                    cflags: tuple[str, ...] = CFLAGS,
                    rhc_cflags: tuple[str, ...] = RHC_CFLAGS) -> tuple[Path, str]:
    """Build ``liboptsample_gen.so`` in ``out`` (as the Makefile does).

    Returns
    -------
    (Path, str)
        The library and the compiler's messages (warnings), concatenated.

    Raises
    ------
    OptsampleError
        When there is no C compiler or the build fails.
    """
    out = Path(out)
    compiler = _compiler(cc)
    msgs = _run_cc([compiler, *cflags, "-c", "optsample_gen.c", "-o", "optsample_gen.o"], out)
    objs = ["optsample_gen.o"]
    if (out / f"{RHC_SOURCE}.c").exists():
        msgs += _run_cc([compiler, *rhc_cflags, "-c", f"{RHC_SOURCE}.c", "-o",
                         f"{RHC_SOURCE}.o"], out)
        objs.append(f"{RHC_SOURCE}.o")
    msgs += _run_cc([compiler, "-shared", *objs, "-o", LIB_NAME, "-lm"], out)
    return out / LIB_NAME, msgs


def compile_example(out: str | os.PathLike, *, cc: str | None = None,
                    cflags: tuple[str, ...] = CFLAGS) -> tuple[Path, str]:
    """Build the example program ``example_fit`` in ``out``; returns its path and messages."""
    out = Path(out)
    compiler = _compiler(cc)
    msgs = _run_cc([compiler, *cflags, "example_fit.c", "optsample_gen.c", "-o", EXAMPLE_NAME,
                    "-lm"], out)
    return out / EXAMPLE_NAME, msgs


def _casadi_source(functions: Mapping[str, ca.Function], name: str, prefix: str, out: Path,
                   wrappers: str, title: str) -> str:
    """Generate ``name.c`` (+ plain-array wrappers) and return CasADi's header text for it."""
    gen = ca.CodeGenerator(name, {"with_header": True, "prefix": prefix, "verbose": False,
                                  "with_export": True})
    for f in functions.values():
        gen.add(f)
    gen.generate(str(out) + os.sep)
    c_path, h_path = out / f"{name}.c", out / f"{name}.h"
    casadi_header = h_path.read_text(encoding="utf-8")
    h_path.unlink()
    src = c_path.read_text(encoding="utf-8")
    # the wrappers go before the closing C++ guard that ends CasADi's file
    guard = '#ifdef __cplusplus\n} /* extern "C" */\n#endif'
    pos = src.rfind(guard)
    tail = src[pos:] if pos >= 0 else ""
    head = src[:pos] if pos >= 0 else src
    if "#include <stdlib.h>" not in head:
        head = head.replace("#include <math.h>", "#include <math.h>\n#include <stdlib.h>", 1)
    banner = f"/* {name}.c -- {title}; see optsample_gen.h for the interface. */\n"
    c_path.write_text(banner + head + "\n/* ---- plain-array wrappers (optsample) ---- */\n"
                      + wrappers + "\n" + tail, encoding="utf-8")
    return casadi_header


def write_sources(ex: ExportedFunctions, out: str | os.PathLike) -> tuple[Path, ...]:
    """Write ``optsample_gen.c``, ``optsample_gen.h``, ``Makefile`` and ``example_fit.c`` (and
    ``optsample_gen_rhc.c`` when ``osm_rhc`` is exported)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in (out / f"{RHC_SOURCE}.c", out / LIB_NAME, out / EXAMPLE_NAME):
        if stale.exists():
            stale.unlink()
    mdl = ex.model
    main = {k: f for k, f in ex.functions.items() if k != "osm_rhc"}
    wrappers = "".join(wrapper_source(k, f) for k, f in main.items())
    wrappers += batch_source(ex.functions["osm_plume_jac"], mdl.q_dim, mdl.n_params)
    headers = [_casadi_source(main, "optsample_gen", "osm_", out, wrappers,
                              f"generated by `optsample codegen` for the model \"{mdl.name}\"")]
    files = [out / "optsample_gen.c"]
    if "osm_rhc" in ex.functions:
        rhc = {"osm_rhc": ex.functions["osm_rhc"]}
        headers.append(_casadi_source(
            rhc, RHC_SOURCE, "osmr_", out, wrapper_source("osm_rhc", rhc["osm_rhc"]),
            "the receding-horizon solver osm_rhc (sqpmethod + qrqp), generated by `optsample "
            "codegen`; a separate translation unit so it can be compiled with lighter "
            "optimisation (RHC_CFLAGS in the Makefile)"))
        files.append(out / f"{RHC_SOURCE}.c")
    h_path = out / "optsample_gen.h"
    h_path.write_text(header_text(ex, "\n".join(headers)), encoding="utf-8")
    mk = out / "Makefile"
    mk.write_text(makefile_text(ex), encoding="utf-8")
    example = out / "example_fit.c"
    example.write_text(resources.files("optsample").joinpath("data", "example_fit.c")
                       .read_text(encoding="utf-8"), encoding="utf-8")
    return (*files, h_path, mk, example)


def generate(out: str | os.PathLike = "codegen_out", *,
             model: str | PlumeModel = "advection-diffusion-2d",
             batch_size: int = DEFAULT_BATCH_SIZE, n_agents: int = DEFAULT_N_AGENTS,
             compile: bool = False, include_rhc: bool = True,
             rhc_options: Mapping[str, float] | None = None, cc: str | None = None,
             cflags: tuple[str, ...] = CFLAGS, rhc_cflags: tuple[str, ...] = RHC_CFLAGS,
             model_options: Mapping[str, object] | None = None) -> CodegenResult:
    """Write the C library (and with ``compile=True`` build it and the example).

    Parameters
    ----------
    out : path
        Output folder (created).
    model : str or PlumeModel
        The plume model to export.
    batch_size, n_agents : int
        ``N`` and ``A`` of the batched functions (see :func:`export_functions`).
    compile : bool
        Build ``liboptsample_gen.so`` and ``example_fit`` with the C compiler.
    include_rhc : bool
        Export the receding-horizon solver as ``osm_rhc`` when the planner provides it.
    rhc_options : mapping, optional
        Overrides of :data:`RHC_DEFAULTS`.
    cc : str, optional
        The compiler (default ``$CC`` or ``gcc``).
    cflags : tuple of str
        Compiler flags (default :data:`CFLAGS`, ``-std=c99 -O2 -Wall -fPIC``).
    rhc_cflags : tuple of str
        Flags of the ``osm_rhc`` translation unit (default :data:`RHC_CFLAGS`, ``-O1``).

    Returns
    -------
    CodegenResult
    """
    ex = export_functions(model, batch_size=batch_size, n_agents=n_agents,
                          include_rhc=include_rhc, rhc_options=rhc_options,
                          model_options=model_options)
    files = write_sources(ex, out)
    lib = exe = None
    messages = ""
    if compile:
        lib, m1 = compile_library(out, cc=cc, cflags=cflags, rhc_cflags=rhc_cflags)
        exe, m2 = compile_example(out, cc=cc, cflags=cflags)
        messages = m1 + m2
    return CodegenResult(out=Path(out), files=files, functions=tuple(ex.functions),
                         skipped=dict(ex.skipped), library=lib, example=exe,
                         batch_size=ex.batch_size, n_agents=ex.n_agents, model=ex.model.name,
                         compiler_messages=messages)


def cli_codegen(args) -> int:
    """``optsample codegen [--out DIR] [--compile] [--model NAME]``.

    Also reads ``args.batch_size``, ``args.n_agents``, ``args.rhc_horizon`` and ``args.no_rhc``
    when the parser defines them (defaults :data:`DEFAULT_BATCH_SIZE`, :data:`DEFAULT_N_AGENTS`,
    ``RHC_DEFAULTS["horizon"]``, osm_rhc exported).
    """
    batch = getattr(args, "batch_size", None) or DEFAULT_BATCH_SIZE
    agents = getattr(args, "n_agents", None) or DEFAULT_N_AGENTS
    horizon = getattr(args, "rhc_horizon", None)
    include_rhc = not getattr(args, "no_rhc", False)
    rhc_options = {"horizon": horizon} if horizon else None
    if args.compile and include_rhc:
        print("optsample codegen: compiling; osm_rhc alone takes about a minute (-O1)",
              flush=True)
    res = generate(args.out, model=args.model, batch_size=batch, n_agents=agents,
                   compile=bool(args.compile), include_rhc=include_rhc, rhc_options=rhc_options)
    print(f"wrote {', '.join(p.name for p in res.files)} to {res.out} "
          f"(model {res.model}, batch size N = {res.batch_size}, agents A = {res.n_agents})")
    print(f"functions: {', '.join(res.functions)}")
    for name, why in res.skipped.items():
        print(f"not exported: {name}: {why}")
    if res.library is not None:
        print(f"built {res.library} and {res.example}")
    return 0
