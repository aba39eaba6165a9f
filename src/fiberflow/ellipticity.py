"""Strong ellipticity (Legendre-Hadamard) of the viscous laws, and where IISO loses it.

For an incompressible viscous law ``tau = tau(D)`` with tangent ``C = d tau / d D`` (``C_ijkl``),
the linearized momentum balance is strongly elliptic on isochoric fields iff the
Legendre-Hadamard (rank-one) condition holds (Ogden 1984, *Non-linear Elastic Deformations*,
Sec. 6.2.7; Truesdell & Noll 1965, *The Non-Linear Field Theories of Mechanics*, Sec. 68bis)::

    LH(m, n) = (m (x) n) : C : (m (x) n) > 0   for all unit m, n with m . n = 0,

the restriction ``m . n = 0`` being the incompressibility constraint (a rank-one velocity jump
``[grad u] = m (x) n`` is isochoric iff ``m . n = 0``). Only ``S = sym(m (x) n)`` enters
(both ``tau`` and ``D`` are symmetric), and those ``S`` are exactly the symmetric tensors with
eigenvalues ``(1/2, -1/2, 0)``. Values are reported normalized by the matrix viscosity
``eta(gdot)``, so that the Newtonian law gives ``LH / eta = 1`` for every direction (some texts
normalize by ``eta / 2`` and get 2).

Laws (tangents from :mod:`fiberflow.viscosity`; Favaloro et al. 2018, Compos. A 115:112):

* Newtonian: ``LH / eta = 1``.
* Tensorial ``V = 2 eta (Idev + beta AA')``: ``LH / eta = 1 + 2 beta S:AA:S >= 1``, since
  ``S:AA:S = <(p.S.p)^2> >= 0``; independent of ``D``.
* IISO ``tau = 2 eta (1 + 2 beta k(d)) D'``, ``k = d:AA[d]``, ``d = D'/gdot``: with constant
  ``eta`` the tangent is ``2 eta_iiso Idev + 8 beta eta d (x) (AA'[d] - 2 k d)``, so

      LH / eta = 1 + beta g(S, d),   g = 2 k + 8 (S:d)(S:AA:d) - 16 k (S:d)^2,

  affine in ``beta`` with ``g`` independent of it. Hence ``min_{S, d} LH / eta = 1 + beta G(AA)``
  with ``G = min_{S, d} g``, and IISO is strongly elliptic for every ``D`` iff
  ``beta < beta_crit = -1 / G`` (``inf`` if ``G >= 0``). :func:`iiso_slope` computes ``G``.

The law is not the gradient of a potential (its tangent is not major-symmetric), so loss of
strong ellipticity is not excluded by a dissipation argument: the IISO dissipation equals the
tensorial one (paper eq. 6) but its stress is not the derivative of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from .closures import closure as _closure
from .tensors import as_batch, check_orientation
from .viscosity import IISO, ShearThinning, ViscosityModel

Array = NDArray[np.float64]

__all__ = [
    "LHMin",
    "axisymmetric_A",
    "critical_beta",
    "deviatoric_basis",
    "iiso_slope",
    "lh_min",
    "lh_min_batch",
    "lh_min_over_rates",
    "lh_value",
    "orientation_map",
    "planar_A",
    "plate_shear_lh",
    "random_rates",
]


@dataclass(frozen=True)
class LHMin:
    """A minimum of the Legendre-Hadamard value: ``value`` (normalized by ``eta``), the rate ``D``
    at which it occurs (unit ``d = D'/gdot``, ``d:d = 1/2``; ``None`` where ``D`` was given), and
    the unit directions ``m``, ``n`` (``m . n = 0``)."""

    value: float
    m: Array
    n: Array
    D: Array | None = None


# ------------------------------------------------------------------------------ kinematics
def deviatoric_basis() -> Array:
    """Orthonormal basis (5, 3, 3) of the symmetric deviatoric tensors (``E_a : E_b = delta``)."""
    s2, s6 = np.sqrt(2.0), np.sqrt(6.0)
    E = np.zeros((5, 3, 3))
    E[0] = np.diag([1.0, -1.0, 0.0]) / s2
    E[1] = np.diag([1.0, 1.0, -2.0]) / s6
    for a, (i, j) in enumerate(((1, 2), (0, 2), (0, 1)), start=2):
        E[a, i, j] = E[a, j, i] = 1.0 / s2
    return E


def _rate_from_params(x: ArrayLike) -> Array:
    """Unit rate ``d`` (``d:d = 1/2``) from 5 deviatoric coordinates (any nonzero scale)."""
    x = np.asarray(x, dtype=float)
    nrm = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(nrm == 0.0):
        raise ValueError("a rate direction needs nonzero deviatoric coordinates")
    return np.tensordot(x / nrm, deviatoric_basis(), axes=(-1, 0)) / np.sqrt(2.0)


def random_rates(count: int, seed: int = 0) -> Array:
    """``count`` unit deviatoric rates ``d`` (``d:d = 1/2``), uniform on the 5-sphere, plus the
    named states first: equibiaxial (lubricated squeeze), uniaxial and planar extension along the
    axes, simple shear in the coordinate planes."""
    named = [
        np.diag([0.5, 0.5, -1.0]),
        np.diag([1.0, -0.5, -0.5]),
        np.diag([-0.5, 1.0, -0.5]),
        np.diag([1.0, -1.0, 0.0]),
        np.diag([1.0, 0.0, -1.0]),
        np.diag([0.0, 1.0, -1.0]),
    ]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        G = np.zeros((3, 3))
        G[i, j] = G[j, i] = 1.0
        named.append(G)
    named = np.array(named)
    named /= np.sqrt(2.0 * np.einsum("kij,kij->k", named, named))[:, None, None]
    rng = np.random.default_rng(seed)
    rand = _rate_from_params(rng.standard_normal((max(0, count - len(named)), 5)))
    return np.concatenate([named, rand])[: max(count, 1)]


def _unit_from_angles(theta: ArrayLike, phi: ArrayLike) -> Array:
    t, p = np.asarray(theta, dtype=float), np.asarray(phi, dtype=float)
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)


def _hemisphere(count: int) -> Array:
    """Fibonacci points on the upper unit hemisphere (``n`` and ``-n`` give the same value)."""
    i = np.arange(count) + 0.5
    z = i / count
    r = np.sqrt(1.0 - z**2)
    a = np.pi * (1.0 + np.sqrt(5.0)) * i
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=-1)


def _plane_bases(n: Array) -> Array:
    """(..., 2, 3): two orthonormal vectors perpendicular to each unit ``n`` (rows)."""
    a = np.eye(3)[np.argmin(np.abs(n), axis=-1)]
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return np.stack([t1, np.cross(n, t1)], axis=-2)


# ---------------------------------------------------------------------------- the LH value
def lh_value(C: ArrayLike, m: ArrayLike, n: ArrayLike) -> Array:
    """``(m (x) n) : C : (m (x) n) = C_ijkl m_i n_j m_k n_l`` (batched over leading axes)."""
    C = as_batch(C, (3, 3, 3, 3), "C")
    return np.einsum("...ijkl,...i,...j,...k,...l->...", C, m, n, m, n, optimize=True)


def _acoustic_min(C: Array, n: Array) -> tuple[Array, Array]:
    """For tangents ``C`` (B, 3,3,3,3) and normals ``n`` (N, 3): the exact minimum over unit
    ``m perp n`` (smallest eigenvalue of the symmetrized acoustic tensor ``Q_ik = C_ijkl n_j n_l``
    restricted to the plane ``perp n``), shape (B, N), and the minimizing ``m`` (B, N, 3)."""
    # the contraction order pays for large batches only: its search costs ~0.6 ms a call, ten
    # times the whole evaluation at one (C, n), as in the Nelder-Mead refinements
    opt = len(C) * len(n) > 64
    Q = np.einsum("bijkl,nj,nl->bnik", C, n, n, optimize=opt)
    Q = 0.5 * (Q + np.swapaxes(Q, -1, -2))
    T = _plane_bases(n)  # (N, 2, 3)
    Qp = np.einsum("nai,bnik,nck->bnac", T, Q, T, optimize=opt)
    w, v = np.linalg.eigh(Qp)
    m = np.einsum("bna,nai->bni", v[..., :, 0], T)
    return w[..., 0], m


def _eta_scale(model: ViscosityModel, D: Array) -> Array:
    if isinstance(model.eta, ShearThinning):
        return np.asarray(model.eta_at(D), dtype=float)  # type: ignore[attr-defined]
    return np.full(D.shape[:-2], float(model.eta))


def lh_min_batch(C: ArrayLike, n_dirs: int = 600) -> tuple[Array, Array, Array]:
    """Grid minimum over ``m perp n`` for a batch of tangents ``C`` (B, 3,3,3,3).

    Exact in ``m``; ``n`` runs over ``n_dirs`` Fibonacci points of a hemisphere (spacing about
    ``sqrt(2 pi / n_dirs)`` rad, so the value is within ``O(spacing^2)`` of the true minimum;
    :func:`lh_min` refines). Returns ``(values (B,), m (B, 3), n (B, 3))``, not normalized.
    """
    C = as_batch(C, (3, 3, 3, 3), "C").reshape(-1, 3, 3, 3, 3)
    if n_dirs < 10:
        raise ValueError(f"n_dirs must be >= 10, got {n_dirs!r}")
    ns = _hemisphere(int(n_dirs))
    vals, ms = _acoustic_min(C, ns)
    j = np.argmin(vals, axis=1)
    b = np.arange(len(C))
    return vals[b, j], ms[b, j], ns[j]


def _refine_n(C: Array, n0: Array) -> tuple[float, Array, Array]:
    """Nelder-Mead on the angles of ``n`` (inner minimum over ``m`` exact)."""

    def f(x: Array) -> float:
        return float(_acoustic_min(C[None], _unit_from_angles(*x)[None])[0][0, 0])

    x0 = np.array([np.arccos(np.clip(n0[2], -1.0, 1.0)), np.arctan2(n0[1], n0[0])])
    res = minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-12})
    n = _unit_from_angles(*res.x)
    v, m = _acoustic_min(C[None], n[None])
    return float(v[0, 0]), m[0, 0], n


def lh_min(
    model: ViscosityModel, D: ArrayLike, AA: ArrayLike | None = None, *, n_dirs: int = 600
) -> LHMin:
    """``min_{m perp n} LH / eta`` of ``model.tangent(D, AA)`` at one rate ``D`` (3, 3).

    Grid over ``n`` (:func:`lh_min_batch`) refined by Nelder-Mead; the minimum over ``m`` is exact.
    Cross-checks :func:`fiberflow.viscosity.legendre_hadamard_min` (same normalization).
    """
    D = np.asarray(D, dtype=float)
    if D.shape != (3, 3):
        raise ValueError(f"lh_min takes one D of shape (3, 3), got {D.shape}")
    C = np.asarray(model.tangent(D, AA), dtype=float)
    _, _, n0 = lh_min_batch(C, n_dirs)
    v, m, n = _refine_n(C, n0[0])
    return LHMin(v / float(_eta_scale(model, D)), m, n, None)


def lh_min_over_rates(
    model: ViscosityModel,
    AA: ArrayLike | None = None,
    *,
    n_rates: int = 1500,
    n_dirs: int = 300,
    n_refine: int = 4,
    seed: int = 0,
) -> LHMin:
    """``min over D and m perp n`` of ``LH / eta`` for one orientation ``AA`` (3,3,3,3).

    ``n_rates`` rate directions (:func:`random_rates`) times ``n_dirs`` normals on a grid, then
    the ``n_refine`` best refined jointly in the 5 + 2 angles of ``(d, n)`` by Nelder-Mead. For a
    law whose tangent does not depend on the direction of ``D`` (Newtonian, tensorial with
    constant ``eta``) this equals :func:`lh_min` at any ``D``. A sampled minimum is an upper bound
    of the true one; the refinement makes it a local minimum.
    """
    rates = random_rates(n_rates, seed)
    C = np.asarray(model.tangent(rates, AA), dtype=float)
    vals, _, ns = lh_min_batch(C, n_dirs)
    vals = vals / _eta_scale(model, rates)
    E = deviatoric_basis()
    best = LHMin(np.inf, np.zeros(3), np.zeros(3), None)
    for b in np.argsort(vals)[: max(1, n_refine)]:
        x0 = np.concatenate([np.einsum("aij,ij->a", E, rates[b]), _angles(ns[b])])
        res = minimize(lambda x: _joint(model, AA, x), x0, method="Nelder-Mead",
                       options={"xatol": 1e-8, "fatol": 1e-11, "maxiter": 4000,
                                "maxfev": 6000})  # fmt: skip
        if res.fun < best.value:
            d = _rate_from_params(res.x[:5])
            Cd = np.asarray(model.tangent(d, AA), dtype=float)
            v, m, n = _refine_n(Cd, _unit_from_angles(*res.x[5:]))
            best = LHMin(v / float(_eta_scale(model, d)), m, n, d)
    return best


def _angles(n: Array) -> Array:
    return np.array([np.arccos(np.clip(n[2], -1.0, 1.0)), np.arctan2(n[1], n[0])])


def _joint(model: ViscosityModel, AA: ArrayLike | None, x: Array) -> float:
    d = _rate_from_params(x[:5])
    C = np.asarray(model.tangent(d, AA), dtype=float)
    v = _acoustic_min(C[None], _unit_from_angles(*x[5:])[None])[0][0, 0]
    return float(v / float(_eta_scale(model, d)))


# ------------------------------------------------------------------------ IISO: critical beta
def iiso_slope(AA: ArrayLike, **kwargs) -> LHMin:
    """``G(AA) = min_{S, d} g`` with ``LH / eta = 1 + beta g`` for IISO with constant ``eta``.

    Computed as ``min LH / eta - 1`` of ``IISO(eta=1, beta=1)`` (module docstring; Favaloro et al.
    2018 for the law). ``value`` holds ``G``; ``D``, ``m``, ``n`` the minimizer, valid for every
    ``beta > 0``. Keyword arguments go to :func:`lh_min_over_rates`.
    """
    r = lh_min_over_rates(IISO(eta=1.0, beta=1.0), AA, **kwargs)
    return LHMin(r.value - 1.0, r.m, r.n, r.D)


def plate_shear_lh(
    model: ViscosityModel, AA: ArrayLike, angles: ArrayLike, *, n_dirs: int = 300
) -> Array:
    """``min_{m perp n} LH / eta`` at the plate shear rates ``D = sym(e(phi) (x) e3)``,
    ``e(phi) = (cos phi, sin phi, 0)``: the rates of the no-slip shear layers at the rim point
    at angle ``phi`` (radial flow sheared through the thickness)."""
    out = []
    for phi in np.asarray(angles, dtype=float).ravel():
        e = np.array([np.cos(phi), np.sin(phi), 0.0])
        D = 0.5 * (np.outer(e, [0.0, 0.0, 1.0]) + np.outer([0.0, 0.0, 1.0], e))
        out.append(lh_min(model, D, AA, n_dirs=n_dirs).value)
    return np.array(out)


def critical_beta(G: float) -> float:
    """``beta_crit = -1 / G`` for ``G < 0`` (IISO loses strong ellipticity for ``beta >
    beta_crit``), ``inf`` for ``G >= 0``."""
    return float(-1.0 / G) if G < 0.0 else float("inf")


def planar_A(a: float) -> Array:
    """Planar orthotropic ``A = diag(a, 1 - a, 0)`` (``a = 1``: unidirectional along ``e1``)."""
    return check_orientation(np.diag([a, 1.0 - a, 0.0]))


def axisymmetric_A(a: float) -> Array:
    """Transversely isotropic ``A = diag(a, (1 - a)/2, (1 - a)/2)`` (``1/3``: isotropic, ``1``:
    unidirectional along ``e1``)."""
    return check_orientation(np.diag([a, (1.0 - a) / 2.0, (1.0 - a) / 2.0]))


def orientation_map(
    a_values: ArrayLike,
    family: str = "planar",
    *,
    closure: str = "IBOF",
    **kwargs,
) -> dict[str, Array]:
    """``G``, ``beta_crit`` and ``min LH/eta`` at ``beta = 99`` over an orientation family.

    ``family``: ``"planar"`` (:func:`planar_A`) or ``"axisymmetric"`` (:func:`axisymmetric_A`).
    Also the tensorial minimum ``1 + 2 beta min S:AA:S`` at ``beta = 99`` for comparison. Returns
    arrays keyed ``a``, ``G``, ``beta_crit``, ``iiso_lh_99``, ``tensorial_lh_99``.
    """
    from .viscosity import Tensorial

    make = {"planar": planar_A, "axisymmetric": axisymmetric_A}
    if family not in make:
        raise ValueError(f"family must be one of {sorted(make)}, got {family!r}")
    a = np.asarray(a_values, dtype=float).ravel()
    G, tens = np.empty_like(a), np.empty_like(a)
    for i, ai in enumerate(a):
        AA = _closure(make[family](float(ai)), closure)
        G[i] = iiso_slope(AA, **kwargs).value
        tens[i] = lh_min(Tensorial(eta=1.0, beta=99.0), np.diag([0.5, 0.5, -1.0]), AA).value
    return {"a": a, "G": G, "beta_crit": np.array([critical_beta(g) for g in G]),
            "iiso_lh_99": 1.0 + 99.0 * G, "tensorial_lh_99": tens}  # fmt: skip
