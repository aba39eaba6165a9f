"""Nonlocal averaging of the element rates: a regularization length for rate-dependent viscosity.

The IISO law (paper eqs. 7-8; Favaloro et al. 2018, Compos. A 115:112) evaluates its scalar
viscosity ``eta_iiso(D)`` from the local rate; for large ``beta`` it is not strongly elliptic
(:mod:`fiberflow.ellipticity`) and its finite-element solution depends on the mesh
(docs/numerics.md, no-slip IISO). The regularization here evaluates the viscosity from a
*nonlocal* rate, the volume-weighted average of the element rates over a fixed physical length
``l`` (the nonlocal integral formulation of Pijaudier-Cabot & Bazant 1987, J. Eng. Mech.
113:1512; normalized weights near boundaries as in Bazant & Jirasek 2002, J. Eng. Mech.
128:1119)::

    Dbar_K = sum_J w_KJ V_J D_J / sum_J w_KJ V_J,   w_KJ = exp(-(r_KJ / l)^2) for r_KJ < 2 l,

``r_KJ`` the distance of the element centroids in the current configuration, ``V_J`` the element
volumes (the weight is exactly zero beyond ``2 l``: the kernel is this truncated Gaussian, whose
value at the cut is ``e^-4 = 0.018``). The stress stays ``tau = 2 eta_iiso(Dbar) D'`` with the local
``D'``, so the principal part of the operator is ``2 eta_iiso Idev`` with ``eta_iiso >= eta > 0``:
strongly elliptic, the nonlocal dependence a lower-order (smoothing) perturbation. As ``l`` falls
below the centroid spacing ``Dbar = D`` (to round-off: each element sees only itself): the local
law.

On the half-height mesh (``mirror=True``) the midplane ``x3 = 0`` is a symmetry plane: the average
also runs over the mirror images of the elements, with the reflected rate ``R D R``,
``R = diag(1, 1, -1)`` (``D13``, ``D23`` change sign), so that the half and the full mesh define the
same average.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.spatial import cKDTree

__all__ = ["CUTOFF", "FlowRateFilter", "NonlocalAverage", "flow_rate_filter"]

Array = NDArray[np.float64]
#: The kernel's support radius in units of ``l``.
CUTOFF = 2.0
_REFLECT = np.array([1.0, 1.0, -1.0])


class NonlocalAverage:
    """The truncated-Gaussian average of element rates over the length ``length`` (mm).

    ``mirror``: include the mirror images about ``x3 = 0`` (a symmetric half mesh).
    """

    def __init__(self, length: float, *, mirror: bool = False) -> None:
        if not (isinstance(length, int | float) and np.isfinite(length) and length > 0):
            raise ValueError(f"the averaging length must be a positive number (mm), got "
                             f"{length!r}")  # fmt: skip
        self.length, self.mirror = float(length), bool(mirror)
        self._W: csr_matrix | None = None
        self._Wm: csr_matrix | None = None
        self._norm: Array | None = None

    def set_geometry(self, centroids: Array, volumes: Array) -> None:
        """The element centroids (ne, 3) and volumes (ne,) of the configuration to average in."""
        x = np.asarray(centroids, dtype=float)
        v = np.asarray(volumes, dtype=float)
        if x.ndim != 2 or x.shape[1] != 3 or v.shape != (len(x),):
            raise ValueError(f"centroids must be (ne, 3) and volumes (ne,), got {x.shape} and "
                             f"{v.shape}")  # fmt: skip
        if not np.all(v > 0):
            raise ValueError("element volumes must be positive")
        self._W = self._weights(x, x, v, self_included=True)
        self._Wm = self._weights(x, x * _REFLECT, v, self_included=False) if self.mirror else None
        total = np.asarray(self._W.sum(axis=1)).ravel()
        if self._Wm is not None:
            total += np.asarray(self._Wm.sum(axis=1)).ravel()
        self._norm = total

    def _weights(self, x: Array, y: Array, v: Array, self_included: bool) -> csr_matrix:
        """``w(|x_K - y_J|) V_J`` for ``|x_K - y_J| < CUTOFF l``, as a sparse (ne, ne) matrix.
        With ``self_included`` the diagonal (distance 0) is added explicitly: a sparse distance
        matrix does not store zero distances."""
        ne, l = len(x), self.length
        d = cKDTree(x).sparse_distance_matrix(cKDTree(y), CUTOFF * l, output_type="coo_matrix")
        i, j, r = d.row, d.col, d.data
        if self_included:
            keep = i != j
            i, j, r = i[keep], j[keep], r[keep]
            i = np.concatenate([i, np.arange(ne)])
            j = np.concatenate([j, np.arange(ne)])
            r = np.concatenate([r, np.zeros(ne)])
        w = np.exp(-((r / l) ** 2)) * v[j]
        return coo_matrix((w, (i, j)), shape=(ne, ne)).tocsr()

    def __call__(self, D: Array) -> Array:
        """The averaged rates ``Dbar`` (ne, 3, 3) of the element rates ``D`` (ne, 3, 3)."""
        if self._W is None or self._norm is None:
            raise ValueError("NonlocalAverage needs set_geometry(centroids, volumes) first")
        D = np.asarray(D, dtype=float)
        ne = self._W.shape[0]
        if D.shape != (ne, 3, 3):
            raise ValueError(f"D must be ({ne}, 3, 3), got {D.shape}")
        flat = D.reshape(ne, 9)
        out = self._W @ flat
        if self._Wm is not None:
            R = np.outer(_REFLECT, _REFLECT).ravel()  # (R D R)_ij = R_i R_j D_ij
            out = out + self._Wm @ (flat * R)
        return (out / self._norm[:, None]).reshape(ne, 3, 3)

    def neighbours(self) -> float:
        """The mean number of elements (mirror images included) each average runs over."""
        if self._W is None:
            raise ValueError("NonlocalAverage needs set_geometry(centroids, volumes) first")
        n = self._W.nnz + (0 if self._Wm is None else self._Wm.nnz)
        return n / self._W.shape[0]


class FlowRateFilter:
    """``D -> Dbar`` on the current configuration of a :class:`~fiberflow.fem.flow.LagrangianFlow`
    (the :attr:`~fiberflow.fem.material.ElementLaw.rate_filter` of ``iiso_length``): the
    average's weights (``average``, a :class:`NonlocalAverage`) are rebuilt from the flow's element
    centroids and volumes when its displacement has changed, once per step. Serial runs only (the
    average crosses the pieces of a distributed mesh)."""

    def __init__(self, flow: Any, length: float, *, mirror: bool = False) -> None:
        if getattr(flow, "comm", None) is not None:
            raise ValueError("the nonlocal rate average (iiso_length) needs a serial run, not MPI")
        self.flow, self.average = flow, NonlocalAverage(length, mirror=mirror)
        self._disp: Array | None = None
        self.rebuilds = 0  # weight rebuilds so far

    def __call__(self, D: Array) -> Array:
        disp = self.flow.disp.vec.FV().NumPy()
        if self._disp is None or not np.array_equal(self._disp, disp):
            self.average.set_geometry(self.flow.element_centroids(), self.flow.element_volumes())
            self._disp = np.array(disp, dtype=float, copy=True)
            self.rebuilds += 1
        return self.average(D)


def flow_rate_filter(flow: Any, length: float, *, mirror: bool = False) -> FlowRateFilter:
    """The :class:`FlowRateFilter` of ``flow`` over the length ``length`` (mm)."""
    return FlowRateFilter(flow, length, mirror=mirror)
