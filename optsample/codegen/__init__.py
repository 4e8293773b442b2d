"""C export of the symbolic functions and solvers: ``optsample codegen``.

:func:`generate` writes a self-contained C99 library (``optsample_gen.c``, the documented header
``optsample_gen.h``, ``optsample_gen_rhc.c`` with the horizon solver ``osm_rhc`` when asked, a
``Makefile`` and ``example_fit.c``) exporting ``osm_plume``, ``osm_plume_jac``, ``osm_fim``,
``osm_logdet_fim_grad``, ``osm_robust_logdet_grad``, ``osm_gn_step``, ``osm_gn_normal`` and
``osm_rhc`` (the model (3.7), the FIM (6.2), the gradient of (6.5) in log form, a damped
Gauss–Newton step of (6.1)), batched at a fixed ``N`` (:data:`DEFAULT_BATCH_SIZE`). Builders are in
:mod:`~optsample.codegen.functions` (:data:`BUILDERS`), the C text in
:mod:`~optsample.codegen.c_source`, writing and compiling in :mod:`~optsample.codegen.build`.
The files, the functions' signatures and the batching: docs/codegen.md.
"""

from __future__ import annotations

from optsample.codegen.build import (
    CodegenResult,
    cli_codegen,
    compile_example,
    compile_library,
    find_compiler,
    generate,
    write_sources,
)
from optsample.codegen.c_source import CFLAGS, EXAMPLE_NAME, LIB_NAME, RHC_CFLAGS, RHC_SOURCE
from optsample.codegen.functions import (
    BUILDERS,
    DEFAULT_BATCH_SIZE,
    DEFAULT_N_AGENTS,
    DEFAULT_ROBUST_SAMPLES,
    FUNCTION_NAMES,
    RHC_DEFAULTS,
    ExportedFunctions,
    export_functions,
    rhc_planner,
)

__all__ = ["BUILDERS", "CFLAGS", "DEFAULT_BATCH_SIZE", "DEFAULT_N_AGENTS", "DEFAULT_ROBUST_SAMPLES",
           "EXAMPLE_NAME", "FUNCTION_NAMES", "LIB_NAME", "RHC_CFLAGS", "RHC_DEFAULTS", "RHC_SOURCE",
           "CodegenResult", "ExportedFunctions", "cli_codegen", "compile_example",
           "compile_library", "export_functions", "find_compiler", "generate", "rhc_planner",
           "write_sources"]
