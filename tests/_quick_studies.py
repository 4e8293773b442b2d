"""The bundled studies' --quick forms, each run once per test session and shared by the tests.

:func:`quick_study` runs a study (``--quick``, one worker) the first time a test asks for it, in a
folder of the session's temporary tree, and hands every later caller, in any test module, the
same folder and results. Tests must read them, never change them.
"""

from __future__ import annotations

from pathlib import Path

from optsample.study import load_study, run_study

_DONE: dict[tuple, tuple[dict, Path, dict]] = {}


def quick_study(tmp_path_factory, name: str, *, drop: tuple[str, ...] = ()) -> tuple[dict, Path, dict]:
    """``(config, folder, results)`` of the bundled study ``name`` in its --quick form, with the
    strategies in ``drop`` left out (a study whose quick form is too long for the suite)."""
    key = (name, tuple(drop))
    if key not in _DONE:
        study = load_study(name, quick=True)
        if drop:
            study.config["strategies"] = [s for s in study.config["strategies"] if s not in drop]
        out = tmp_path_factory.mktemp(f"{name}-quick")
        _DONE[key] = (study.config, out, run_study(study, out, workers=1, quick=True))
    return _DONE[key]
