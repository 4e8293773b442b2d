"""A Gaussian prior on the parameters, ``theta ~ N(mean, information^-1)``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optsample.errors import ConfigError

__all__ = ["Prior", "prior_information"]


@dataclass(frozen=True, eq=False)
class Prior:
    """Gaussian prior on ``theta``: mean and information (inverse covariance).

    The prior adds ``information`` to the Fisher information (6.2) and the penalty
    ``0.5 (theta - mean)^T information (theta - mean)`` to the least-squares cost (in units where
    the residual term is ``0.5 sum(((y - C) / noise_std)^2)``).

    Parameters
    ----------
    mean : (p,) array
        Prior mean, in the model's ``param_names`` order and units.
    information : (p, p) array
        Symmetric positive semi-definite prior information (1 / units^2). A zero row and column
        leaves that parameter free.
    """

    mean: np.ndarray
    information: np.ndarray

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float).reshape(-1)
        info = np.asarray(self.information, dtype=float)
        p = mean.size
        if info.shape != (p, p):
            raise ConfigError(f"Prior.information must be ({p}, {p}) to match Prior.mean, "
                              f"got shape {info.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(info))):
            raise ConfigError("Prior.mean and Prior.information must be finite")
        if not np.allclose(info, info.T, rtol=1e-10, atol=0.0):
            raise ConfigError("Prior.information must be symmetric")
        info = 0.5 * (info + info.T)
        scale = np.sqrt(np.maximum(np.diag(info), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(scale > 0, 1.0 / scale, 0.0)
        lam_min = np.linalg.eigvalsh(inv[:, None] * info * inv[None, :]).min() if p else 0.0
        if lam_min < -1e-10:
            raise ConfigError(f"Prior.information must be positive semi-definite, got a scaled "
                              f"eigenvalue {lam_min:g}")
        mean.setflags(write=False)
        info.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "information", info)

    @classmethod
    def from_std(cls, mean, std) -> Prior:
        """Independent prior from per-parameter standard deviations (``inf`` = no prior)."""
        mean = np.asarray(mean, dtype=float).reshape(-1)
        std = np.broadcast_to(np.asarray(std, dtype=float), mean.shape)
        if np.any(~(std > 0)):
            raise ConfigError(f"Prior std must be > 0 (inf for none), got {std.tolist()}")
        return cls(mean, np.diag(1.0 / std**2))

    @property
    def n_params(self) -> int:
        return self.mean.size


def prior_information(prior, p: int) -> np.ndarray:
    """The ``(p, p)`` information of ``prior`` (a :class:`Prior`, a ``(p, p)`` array or None)."""
    if prior is None:
        return np.zeros((p, p))
    info = prior.information if isinstance(prior, Prior) else np.asarray(prior, dtype=float)
    if info.shape != (p, p):
        raise ConfigError(f"prior information must be ({p}, {p}), got shape {info.shape}")
    return np.asarray(info, dtype=float)
