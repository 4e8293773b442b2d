"""Figures from logs and results; the only part of optsample that imports matplotlib.

One module per part: :mod:`~optsample.plotting.robots`, ``problem1``, ``problem2``, ``horizon``.
Plot functions take a result and an optional ``ax`` and return the Axes.
"""
