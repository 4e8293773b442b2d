"""What the robots believe: symbolic CasADi plume models with exact sensitivities."""

from optsample.models.base import PlumeModel, build_model
from optsample.models.continuous import CONTINUOUS_FORMS, continuous_source
from optsample.models.impulse import (
    NORMALISATIONS,
    advection_diffusion_2d,
    advection_diffusion_3d,
    diffusion_2d,
)
from optsample.models.registry import MODELS, plume_model
from optsample.models.surrogate import surrogate_model

__all__ = ["PlumeModel", "build_model", "plume_model", "MODELS", "NORMALISATIONS",
           "CONTINUOUS_FORMS", "advection_diffusion_2d", "advection_diffusion_3d", "diffusion_2d",
           "continuous_source", "surrogate_model"]
