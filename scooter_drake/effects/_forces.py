"""Shared by the force effects (no effect is registered here): a horizontal force on a body."""

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce


def horizontal_force(body_index, height_m: float, fx_N: float) -> ExternallyAppliedSpatialForce:
    """A force ``fx_N`` along world x on ``body_index`` at ``height_m`` above its origin (on
    its z axis): drag and residual laws at the rider's centre-of-mass height."""
    force = ExternallyAppliedSpatialForce()
    force.body_index = body_index
    force.p_BoBq_B = np.array([0.0, 0.0, height_m])
    force.F_Bq_W = SpatialForce(np.zeros(3), np.array([fx_N, 0.0, 0.0]))
    return force


def force_list_model():
    """The model value of an abstract output carrying ExternallyAppliedSpatialForce lists."""
    return Value[list[ExternallyAppliedSpatialForce]]([])
