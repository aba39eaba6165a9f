"""Compression-molding-style center-gated disk (paper Section 5, eqs. 23-25, and Appendix).

Favaloro et al. (2018, Compos. A 115:112) perturb the planar extension of the disk's cavity by a
transition-region contribution ``xi`` (paper eq. 23)::

    D / epsdot = (xi - 1) e_r (x) e_r + e_phi (x) e_phi - xi e_z (x) e_z,

with ``e_r = (cos phi, sin phi, 0)`` and ``e_phi = (-sin phi, cos phi, 0)``: eq. 24 in
Cartesian components (the printed eq. 24 has the opposite sign of the off-diagonal terms, i.e.
``phi -> -phi``; the kernel for fibres along ``e1`` is even in ``phi``). For unidirectional
fibres along ``e1`` (``AA = e1^4``) the stretching kernel is (eq. 25)::

    d:AA[d] = (1 + (xi - 2) cos^2 phi)^2 / (4 (xi^2 - xi + 1)),

and its ratio between ``phi = 0`` and ``phi = pi/2`` is ``(xi - 1)^2``: constant at ``xi = 2``,
inverted beyond. The Appendix shows that this ``D`` is not a velocity gradient: with
``u_r = (xi - 1)(r - r0)`` (from ``D_rr``, ``u_r(r0) = 0``), ``D_phiphi = 1`` forces
``u_phi = [r - (xi - 1)(r - r0)] phi + g2(r)``, linear in ``phi``: not periodic, a vortex.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from numpy.typing import ArrayLike, NDArray

from ..viscosity import stretching_kernel

Array = NDArray[np.float64]

__all__ = ["appendix_uphi", "fig8_data", "kernel", "kernel_closed_form", "kernel_ratio", "rate"]

_E1 = np.array([1.0, 0.0, 0.0])
AA_UD: Array = np.einsum("i,j,k,l->ijkl", _E1, _E1, _E1, _E1)
"""Unidirectional fibres along ``e1`` (``A11 = A1111 = 1``, paper Fig. 7)."""


def _check_xi(xi: ArrayLike) -> Array:
    xi = np.asarray(xi, dtype=float)
    if not np.all(np.isfinite(xi)):
        raise ValueError(f"xi (perturbation magnitude of eq. 23) must be finite, got {xi!r}")
    return xi


def rate(xi: ArrayLike, phi: ArrayLike, epsdot: float = 1.0) -> Array:
    """Cartesian ``D`` of eq. 23/24 at circumferential angle(s) ``phi``; shape ``(..., 3, 3)``."""
    xi, phi = np.broadcast_arrays(_check_xi(xi), np.asarray(phi, dtype=float))
    c, s = np.cos(phi), np.sin(phi)
    er = np.stack([c, s, np.zeros_like(c)], axis=-1)
    ep = np.stack([-s, c, np.zeros_like(c)], axis=-1)
    ez = np.broadcast_to(np.array([0.0, 0.0, 1.0]), er.shape)
    outer = np.einsum
    D = (
        (xi - 1.0)[..., None, None] * outer("...i,...j->...ij", er, er)
        + outer("...i,...j->...ij", ep, ep)
        - xi[..., None, None] * outer("...i,...j->...ij", ez, ez)
    )
    return epsdot * D


def kernel(xi: ArrayLike, phi: ArrayLike, AA: ArrayLike | None = None) -> Array:
    """Stretching kernel ``d:AA[d]`` of the perturbed disk rate (eqs. 23-25) for any ``AA``.

    Computed from ``D`` of :func:`rate` and :func:`fiberflow.viscosity.stretching_kernel`;
    ``AA = None`` is the paper's ``e1^4``. ``xi`` and ``phi`` broadcast.
    """
    AA = AA_UD if AA is None else np.asarray(AA, dtype=float)
    return stretching_kernel(rate(xi, phi), AA)


def kernel_closed_form(xi: ArrayLike, phi: ArrayLike) -> Array:
    """Paper eq. 25 (fibres along ``e1``): ``(1 + (xi-2) cos^2 phi)^2 / (4 (xi^2 - xi + 1))``."""
    xi = _check_xi(xi)
    c2 = np.cos(np.asarray(phi, dtype=float)) ** 2
    return (1.0 + (xi - 2.0) * c2) ** 2 / (4.0 * (xi**2 - xi + 1.0))


def kernel_ratio(xi: ArrayLike, AA: ArrayLike | None = None) -> Array:
    """``d:AA[d](phi = 0) / d:AA[d](phi = pi/2)``: ``(xi - 1)^2`` for fibres along ``e1``.

    Computed from :func:`kernel` (any ``AA``); ``inf`` where the kernel at ``pi/2`` vanishes.
    """
    k0, k90 = kernel(xi, 0.0, AA), kernel(xi, np.pi / 2, AA)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(k90 > 0.0, k0 / np.where(k90 > 0.0, k90, 1.0), np.inf)


def fig8_data(
    xis: tuple[float, ...] = (0.0, 0.3, 1.0, 1.5, 2.0, 3.0, 4.0),
    n_phi: int = 181,
    xi_range: tuple[float, float] = (0.0, 4.0),
    n_xi: int = 201,
) -> dict[str, Array]:
    """Data of the paper's Fig. 8: (a) the kernel over ``phi`` in ``[0, pi/2]`` for ``xis``; (b) the
    ratio between ``phi = 0`` and ``pi/2`` over ``xi`` (fibres along ``e1``).

    Returns ``phi (n_phi,)``, ``xis (k,)``, ``kernel (k, n_phi)``, ``xi (n_xi,)`` and
    ``ratio (n_xi,)``.
    """
    phi = np.linspace(0.0, np.pi / 2, int(n_phi))
    xs = np.asarray(xis, dtype=float)
    k = kernel(xs[:, None], phi[None, :])
    xi = np.linspace(*xi_range, int(n_xi))
    return {"phi": phi, "xis": xs, "kernel": k, "xi": xi, "ratio": kernel_ratio(xi)}


def appendix_uphi() -> dict[str, sp.Expr]:
    """The Appendix analysis (paper eqs. 26-31), symbolically.

    ``u_r = int D_rr dr`` with ``u_r(r0) = 0`` (eqs. 26-27);
    ``D_phiphi = (1/r) du_phi/dphi + u_r/r = 1`` (eqs. 28-29) integrated in ``phi`` (eqs. 30-31).
    Returns ``u_r``, ``u_phi`` (with the arbitrary ``g2(r)``), ``coefficient`` (of ``phi`` in
    ``u_phi``: ``r - (xi - 1)(r - r0)``),
    ``vanishes_at`` (the radius where it is zero, ``(xi - 1) r0 / (xi - 2)``, in the flow region
    ``r > r0`` only for ``xi > 2``) and ``D_rphi_phi_coefficient``: the ``phi``-term of ``D_rphi``
    that the field then carries, ``-(xi - 1) r0 / (2 r)``; non-zero, so ``D_rphi = 0`` of eq. 23
    cannot hold either (for ``r0 > 0``, ``xi != 1``).
    """
    r, r0, phi, xi = sp.symbols("r r0 phi xi", real=True)
    g1, g2 = sp.Function("g1"), sp.Function("g2")
    u_r_general = sp.integrate(xi - 1, r) + g1(phi)  # eq. 26
    g1_bc = sp.solve(sp.Eq(u_r_general.subs(r, r0), 0), g1(phi))[0]  # u_r(r0) = 0
    u_r = sp.expand(u_r_general.subs(g1(phi), g1_bc))  # eq. 27
    uphi_dphi = sp.expand(r * 1 - u_r)  # eqs. 28-30: (1/r) du_phi/dphi + u_r / r = 1
    u_phi = sp.integrate(uphi_dphi, phi) + g2(r)  # eq. 31
    coeff = sp.simplify(sp.expand(u_phi).coeff(phi, 1))
    r_star = sp.solve(sp.Eq(coeff, 0), r)
    d_rphi = (sp.diff(u_r, phi) / r + sp.diff(u_phi, r) - u_phi / r) / 2
    return {
        "u_r": sp.factor(u_r),
        "u_phi": u_phi,
        "coefficient": coeff,
        "vanishes_at": sp.simplify(r_star[0]) if r_star else sp.nan,
        "D_rphi_phi_coefficient": sp.simplify(sp.expand(d_rphi).coeff(phi, 1)),
    }
