"""The protocol every truth field follows: what the robots' sensors read.

A field is the world's truth, never the model the robots fit (``world/`` does not import
``models/``; docs/design.md's "inverse crime").
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Field", "measure"]


@runtime_checkable
class Field(Protocol):
    """A concentration and wind field over the plane and time."""

    def concentration(self, xy: np.ndarray, t: float) -> np.ndarray:
        """Concentration at ``xy`` ((n, 2) m) at time ``t`` (s): ``(n,)``."""
        ...

    def wind(self, xy: np.ndarray, t: float) -> np.ndarray:
        """Wind velocity at ``xy`` ((n, 2) m) at time ``t`` (s): ``(n, 2)`` m/s."""
        ...


def measure(field: Field, xy: np.ndarray, t: float, noise_std: float,
            rng: np.random.Generator) -> np.ndarray:
    """Noisy concentration samples: ``field.concentration(xy, t) + N(0, noise_std^2)``, ``(n,)``."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    clean = np.asarray(field.concentration(xy, t), dtype=float).reshape(-1)
    if noise_std == 0:
        return clean
    return clean + rng.normal(0.0, noise_std, size=clean.shape)
