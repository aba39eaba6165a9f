"""Verification: grid-convergence estimates, classical squeeze references, an axisymmetric solver.

* :mod:`fiberflow.verify.estimate`: observed order, Richardson extrapolate, GCI error bar.
* :mod:`fiberflow.verify.references`: lubricated, Stefan and Gent-Lindley squeeze forces.
* :mod:`fiberflow.verify.axisym`: an axisymmetric Taylor-Hood Stokes solver for the initial force.
* :mod:`fiberflow.verify.axisym_squeeze`: the axisymmetric Lagrangian squeeze (the reference for
  the no-slip force history, Newtonian or tensorial with an axisymmetric orientation, with or
  without sticking plate contact).
* :mod:`fiberflow.verify.converge`: a squeeze case on refined meshes and steps, with error bars
  (``fiberflow converge``).
"""

from .axisym import AxisymmetricResult, axisymmetric_force, axisymmetric_mesh, graded_coordinates
from .axisym_squeeze import AxisymmetricFibers, AxisymmetricSqueeze, axisymmetric_squeeze
from .converge import QUANTITIES, ConvergenceStudy, converge, mesh_levels
from .estimate import SAFETY_FACTOR, ConvergenceEstimate, estimate_convergence, observed_order
from .references import (
    ASPECT_COEFFICIENT,
    EDGE_COEFFICIENT,
    GENT_LINDLEY_BETA,
    finite_aspect_force,
    gent_lindley_force,
    lubricated_force,
    shape_factor,
    stefan_force,
)

__all__ = [
    "ASPECT_COEFFICIENT",
    "EDGE_COEFFICIENT",
    "GENT_LINDLEY_BETA",
    "QUANTITIES",
    "SAFETY_FACTOR",
    "AxisymmetricFibers",
    "AxisymmetricResult",
    "AxisymmetricSqueeze",
    "ConvergenceEstimate",
    "ConvergenceStudy",
    "axisymmetric_force",
    "axisymmetric_mesh",
    "axisymmetric_squeeze",
    "converge",
    "estimate_convergence",
    "finite_aspect_force",
    "gent_lindley_force",
    "graded_coordinates",
    "lubricated_force",
    "mesh_levels",
    "observed_order",
    "shape_factor",
    "stefan_force",
]
