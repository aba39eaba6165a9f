"""fiberflow: flow of discontinuous-fiber-reinforced polymers.

Orientation tensors, closures and orientation evolution; Newtonian, fully tensorial and informed
isotropic (IISO) viscosity; analytic and finite-element squeeze flow; the center-gated disk.
"""

__version__ = "0.1.0"
