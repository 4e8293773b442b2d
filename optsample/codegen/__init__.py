"""C export of the symbolic functions and solvers: ``optsample codegen``.

:func:`generate` writes a self-contained C99 library into a folder:

* ``optsample_gen.c`` -- CasADi's generated code (``casadi.CodeGenerator``, symbols prefixed so
  the public functions are the ``osm_*`` names), followed by plain-array wrappers ``osm_*_eval``;
* ``optsample_gen.h`` -- a documented header: every function's inputs and outputs (names, shapes,
  memory order, units), the model's sizes and parameter names as macros, then CasADi's declarations;
* ``optsample_gen_rhc.c`` -- only when ``osm_rhc`` is exported: the solver in its own translation
  unit, built with ``-O1`` (:data:`RHC_CFLAGS`) into the same library. It comes from the
  planner's NLP written with MX (``HorizonPlanner.solver_function(graph="mx")``): the model's
  Jacobian and the 7 x 7 log det stay functions, so their derivatives are small functions called
  in loops (about 0.9 MB of C at N = 5, 1.8 MB at N = 10);
* ``Makefile`` -- builds ``liboptsample_gen.so`` and the example program ``example_fit``;
* ``example_fit.c`` -- reads samples from a CSV file and fits them by iterating ``osm_gn_step``
  (summing ``osm_gn_normal`` over batches when there are more than ``N`` samples).

The exported functions (``p`` parameters, ``d`` coordinates per sample, ``m`` wind components,
``N`` the fixed batch size, ``A`` the number of agents):

========================  =====================================================================
``osm_plume``             ``(q[d], theta[p], wind[m]) -> c``, the model, eq. (3.7)
``osm_plume_jac``         ``(q, theta, wind) -> (c, dc_dtheta[1 x p])``
``osm_fim``               the FIM (6.2) of a batch of ``N`` weighted samples, in scaled parameters
``osm_logdet_fim_grad``   log det of (past FIM + FIM of the formation's next samples) and its
                          gradient with respect to the formation's centre, eq. (6.5) in log form
``osm_robust_logdet_grad`` the robust (ED and smoothed maximin) criterion over ``S`` parameter
                          samples and its gradient with respect to the centre (docs/robust.md)
``osm_gn_step``           one damped Gauss--Newton (Levenberg--Marquardt) step on a batch
``osm_gn_normal``         that step's normal equations ``(A, g, cost)``, summable over batches
``osm_rhc``               the receding-horizon planner's solver (sqpmethod + qrqp), exported whole,
                          (``include_rhc``)
========================  =====================================================================

The batch size ``N`` is fixed when the code is generated (``batch_size``, default
:data:`DEFAULT_BATCH_SIZE`): CasADi's generated functions have static shapes. Fewer samples are
passed by padding with weight 0; more are handled by summing ``osm_gn_normal`` (or ``osm_fim``)
over batches, as the C example does.

The package: :mod:`~optsample.codegen.functions` (one builder per exported function, the table
:data:`~optsample.codegen.functions.BUILDERS`), :mod:`~optsample.codegen.c_source` (the header,
wrappers and Makefile as text), :mod:`~optsample.codegen.build` (writing, compiling, the CLI).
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

__all__ = [
    "BUILDERS",
    "CFLAGS",
    "DEFAULT_BATCH_SIZE",
    "DEFAULT_N_AGENTS",
    "DEFAULT_ROBUST_SAMPLES",
    "EXAMPLE_NAME",
    "FUNCTION_NAMES",
    "LIB_NAME",
    "RHC_CFLAGS",
    "RHC_DEFAULTS",
    "RHC_SOURCE",
    "CodegenResult",
    "ExportedFunctions",
    "cli_codegen",
    "compile_example",
    "compile_library",
    "export_functions",
    "find_compiler",
    "generate",
    "rhc_planner",
    "write_sources",
]
