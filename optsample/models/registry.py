"""``plume_model(name, **options)``: the models by name."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from functools import lru_cache

from optsample.errors import ConfigError
from optsample.models.base import PlumeModel, did_you_mean
from optsample.models.continuous import continuous_source
from optsample.models.impulse import advection_diffusion_2d, advection_diffusion_3d, diffusion_2d
from optsample.models.surrogate import surrogate

__all__ = ["MODELS", "plume_model"]

#: Registered model names -> factories.
MODELS: dict[str, Callable[..., PlumeModel]] = {
    "advection-diffusion-2d": advection_diffusion_2d,
    "advection-diffusion-3d": advection_diffusion_3d,
    "diffusion-2d": diffusion_2d,
    "continuous-source": continuous_source,
    "surrogate": surrogate,
}


@lru_cache(maxsize=64)
def _cached(name: str, options: tuple) -> PlumeModel:
    return MODELS[name](**dict(options))


def plume_model(name: str, **options) -> PlumeModel:
    """The plume model registered under ``name``, built once per set of options and reused.

    Parameters
    ----------
    name : str
        A key of :data:`MODELS`: eqs. (3.7), (3.6), (3.7) without wind, (6.7), (8.8)-(8.15).
    **options
        Passed to the model's factory (its keyword arguments; ``docs/models.md`` lists them).

    Raises
    ------
    ConfigError
        For an unknown name (the closest valid one is suggested) or option.

    Examples
    --------
    >>> from optsample import plume_model
    >>> model = plume_model("advection-diffusion-2d")
    >>> model.param_names
    ('Dxx', 'Dyy', 'Dxy', 'C0', 'x0', 'y0', 't0')
    >>> c = model.value([[80.0, 80.0, 20.0], [80.0, 80.0, 130.0]], [0.07, 0.07, -0.01, 5e6, 80, 80, 30])
    >>> float(c[0]), bool(c[1] > 0)  # nothing before the release at t0 = 30 s
    (0.0, True)
    >>> plume_model("advection-difusion-2d")
    Traceback (most recent call last):
    ...
    optsample.errors.ConfigError: model must be one of [...], got ...; did you mean 'advection-diffusion-2d'?
    """
    if not isinstance(name, str) or name not in MODELS:
        raise ConfigError(f"model must be one of {list(MODELS)}, got {name!r}"
                          f"{did_you_mean(name, list(MODELS))}")
    allowed = list(inspect.signature(MODELS[name]).parameters)
    for key, value in options.items():
        if key not in allowed:
            raise ConfigError(f"model {name!r} has no option {key!r}; options are {allowed}"
                              f"{did_you_mean(key, allowed)}")
        try:
            hash(value)
        except TypeError:
            raise ConfigError(f"model {name!r} option {key!r} must be a plain value (a string or a "
                              f"number), got {value!r}") from None
    return _cached(name, tuple(sorted(options.items())))
