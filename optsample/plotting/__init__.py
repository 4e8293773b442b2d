"""Figures from logs and results; the only part of optsample that imports matplotlib.

One module per part: :mod:`~optsample.plotting.robots`, ``problem1``, ``problem2``, ``horizon``.
Plot functions take a result and an optional ``ax`` and return the Axes.
"""


def subplots(*args, **kwargs):
    """``matplotlib.pyplot.subplots``, for callers outside this package (which do not import
    matplotlib themselves)."""
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def close(fig) -> None:
    """Release a figure made by pyplot (after it was saved)."""
    import matplotlib.pyplot as plt

    plt.close(fig)
