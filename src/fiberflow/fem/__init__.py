"""Finite elements on NGSolve: cylinder meshes, Taylor-Hood Stokes with per-element anisotropic
viscosity, and the Lagrangian squeeze-flow driver of the paper's Section 4.2.

Entry point: :func:`fiberflow.fem.squeeze.simulate`.

Importing this package sets ``OPENBLAS_NUM_THREADS=1`` (unless already set) before NGSolve loads
its BLAS: on a shared 2-core machine a multithreaded BLAS under UMFPACK was measured 10x slower
(14 s against 1.2 s for one 5.8k-DOF factorization at load 8). Export it (e.g. ``=2``) to override.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .squeeze import (  # noqa: E402
    FEResult,
    MeshDistortionError,
    NonFiniteError,
    NonlinearSolveError,
    SimulationError,
    paper_A0,
    simulate,
)

__all__ = [
    "FEResult",
    "MeshDistortionError",
    "NonFiniteError",
    "NonlinearSolveError",
    "SimulationError",
    "paper_A0",
    "simulate",
]
