"""Formation shapes: each agent's offset from the virtual centre, in the centre's own frame.

Fig. 4.1 of the thesis sketches possible shapes; (4.8) rotates the offsets by the virtual centre's
heading: ``r_i^d = [x_vc, y_vc] + R(theta_vc) [x_iF, y_iF]``. In the centre's frame ``+x`` points
along its heading (ahead) and ``+y`` to its left.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optsample.checks import positive as _positive
from optsample.errors import ConfigError

__all__ = ["Formation", "extent", "rotation"]


def extent(points: np.ndarray) -> tuple[float, float, float, float]:
    """``(min x, max x, min y, max y)`` of points (n, 2), m: a formation's bounding box about its
    centre, from :meth:`Formation.rotated_offsets`."""
    return (float(points[:, 0].min()), float(points[:, 0].max()), float(points[:, 1].min()),
            float(points[:, 1].max()))


def rotation(heading: float) -> np.ndarray:
    """(2, 2) rotation matrix of (4.8) for a heading in rad."""
    c, s = np.cos(heading), np.sin(heading)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True, eq=False)
class Formation:
    """A formation shape.

    Parameters
    ----------
    offsets : (n, 2) array, agent i's offset ``[x_iF, y_iF]`` in m from the virtual centre, in the
        centre's frame (x ahead, y left) — (4.8).
    """

    offsets: np.ndarray

    def __post_init__(self) -> None:
        off = np.array(self.offsets, dtype=float)
        if off.ndim != 2 or off.shape[1] != 2 or off.shape[0] < 1:
            raise ConfigError(f"offsets must have shape (n, 2) with n >= 1, got shape {off.shape}")
        if not np.all(np.isfinite(off)):
            raise ConfigError("offsets must be finite, got a NaN or inf entry")
        off.setflags(write=False)
        object.__setattr__(self, "offsets", off)

    @property
    def n_agents(self) -> int:
        return int(self.offsets.shape[0])

    # ---- constructors -------------------------------------------------------------------------
    @classmethod
    def from_offsets(cls, offsets) -> Formation:
        """Offsets given by the user, (n, 2) in m."""
        return cls(np.asarray(offsets, dtype=float))

    @classmethod
    def line(cls, n: int, spacing: float) -> Formation:
        """n agents abreast (along the centre's y axis, across the direction of travel), ``spacing``
        m apart, centred on the virtual centre."""
        if int(n) < 1:
            raise ConfigError(f"n must be >= 1, got {n}")
        spacing = _positive("spacing", spacing)
        y = (np.arange(int(n)) - (int(n) - 1) / 2.0) * spacing
        return cls(np.column_stack([np.zeros_like(y), y]))

    @classmethod
    def polygon(cls, n: int, radius: float) -> Formation:
        """Regular n-gon with circumradius ``radius`` m; agent 0 straight ahead, then
        counter-clockwise."""
        if int(n) < 3:
            raise ConfigError(f"n must be >= 3 for a polygon, got {n}")
        radius = _positive("radius", radius)
        angle = 2.0 * np.pi * np.arange(int(n)) / int(n)
        return cls(radius * np.column_stack([np.cos(angle), np.sin(angle)]))

    @classmethod
    def triangle(cls, size: float) -> Formation:
        """Equilateral triangle of side ``size`` m, centroid at the virtual centre, one vertex
        ahead."""
        size = _positive("size", size)
        return cls.polygon(3, size / np.sqrt(3.0))

    @classmethod
    def square(cls, size: float) -> Formation:
        """Square of side ``size`` m centred on the virtual centre, sides along the centre's axes."""
        size = _positive("size", size)
        h = size / 2.0
        return cls(np.array([[h, h], [-h, h], [-h, -h], [h, -h]]))

    # ---- use ----------------------------------------------------------------------------------
    def positions(self, centre, heading: float) -> np.ndarray:
        """Desired positions (n, 2) in m for a virtual centre at ``centre`` (2,) m with ``heading``
        rad — (4.8)."""
        c = np.asarray(centre, dtype=float)
        if c.shape != (2,):
            raise ConfigError(f"centre must have shape (2,), got shape {c.shape}")
        return c[None, :] + self.rotated_offsets(heading)

    def rotated_offsets(self, heading: float) -> np.ndarray:
        """The offsets (n, 2) m turned by ``heading`` rad, ``offsets @ R(heading)^T`` (4.8)."""
        return self.offsets @ rotation(float(heading)).T

    def remove_agent(self, i: int) -> Formation:
        """The formation without agent ``i`` (the others keep their offsets)."""
        n = self.n_agents
        if not (0 <= int(i) < n):
            raise ConfigError(f"agent index must be in [0, {n - 1}], got {i}")
        if n == 1:
            raise ConfigError("cannot remove the only agent of a formation, got n_agents = 1")
        return Formation(np.delete(self.offsets, int(i), axis=0))
