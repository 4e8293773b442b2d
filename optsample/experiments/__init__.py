"""Experiments: one module per study ``kind`` (problem1, problem2, greedy_vs_horizon).

Each module turns a resolved configuration dict into objects, runs missions and returns the content of
``results.json``; :mod:`optsample.study` finds the module by the study's ``kind``.
"""
