"""The ``Examples`` sections of the public docstrings, run by doctest.

Collected through this file so that the README's and CI's ``pytest tests`` runs them (pytest's
``--doctest-modules`` would need the package's folder on the command line).
"""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "optsample.estimation.nls",  # fit
    "optsample.estimation.fisher",  # fisher_information
    "optsample.models.registry",  # plume_model
    "optsample.planning.greedy",  # GreedyDOptimal
    "optsample.planning.horizon",  # HorizonPlanner
    "optsample.design.approximate",  # approximate_design
    "optsample.design.exact",  # exact_design
]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    """Oracle: the values written in each docstring's Examples section (doctest compares the
    printed output); every listed module must hold at least one example."""
    module = importlib.import_module(name)
    res = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                          verbose=False)
    assert res.attempted > 0, f"{name} has no docstring examples"
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples of {name} failed (see above)"
