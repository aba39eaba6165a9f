"""Closed-form and ODE solutions of the paper's Section 4.1 and Section 5 (and Appendix).

* :mod:`fiberflow.analytic.lubricated`: homogeneous lubricated squeeze flow of a cylinder.
* :mod:`fiberflow.analytic.ericsson`: non-lubricated squeeze flow after Ericsson et al. (1997).
* :mod:`fiberflow.analytic.cgd`: the center-gated disk's stretching kernel and the Appendix.
"""
