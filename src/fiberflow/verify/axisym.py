"""Axisymmetric Newtonian squeeze of a cylinder: the reference for the 3D FE's initial force.

Set-up (paper Section 4.2, Fig. 3, at the first instant): a Newtonian cylinder of radius ``R`` and
height ``h`` (mm) between two plates that approach at speed ``V`` (mm/s), with a traction-free
lateral surface ``r = R``. Only the upper half ``0 <= z <= h/2`` of the meridian half plane is
meshed; ``z = 0`` is the midplane symmetry line (``u_z = 0``, free ``u_r``) and the top plate
``z = h/2`` moves at ``u_z = -V/2`` in the midplane's frame (a rigid translation changes no stress).
On the axis ``r = 0``: ``u_r = 0``. Plates: ``bc="noslip"`` (``u_r = 0``) or ``bc="slip"``
(frictionless, ``u_r`` free).

Weak form (the axisymmetric Stokes problem without swirl; every integral weighted by ``r``):
find ``(u, p)`` (Taylor-Hood, P2 velocity, P1 pressure) with, for all ``(v, q)``,

    int [2 eta eps(u) : eps(v) - p div v - q div u] r dr dz = 0,
    eps = [[d_r u_r, (d_z u_r + d_r u_z)/2, 0], [., d_z u_z, 0], [0, 0, u_r / r]],
    div u = d_r u_r + u_r / r + d_z u_z.

Taylor-Hood is stable in the ``r``-weighted spaces (Belhachmi, Bernardi & Deparis 2006, Numer.
Math. 105:217). Solved directly (UMFPACK).

The force is the discrete reaction (virtual work), which for Taylor-Hood equals the dissipation,
``F V = int 2 eta eps:eps dV`` over the whole cylinder (the pressure term vanishes because the
discrete velocity is orthogonal in divergence to the pressure space that contains ``p``): ``F =
2 * 2 pi int 2 eta eps:eps r dr dz / V`` over the half-height. With slip plates the exact solution
is linear (``u_r = eps r / 2``, ``u_z = -eps z``, ``eps = V/h``), which P2 represents, so the force
is :func:`fiberflow.verify.references.lubricated_force` to solver precision. With no-slip plates
the rim corner ``(R, h/2)`` (free surface meeting a no-slip plate) is a stress singularity; the
mesh is graded toward it (:func:`graded_coordinates`). An independent functional of the same
solution checks it: the midplane traction ``-int sigma_zz 2 pi r dr`` equals the plate force by
the equilibrium of the upper half (traction-free side) and converges to it (``midplane_force``).

Units: mm, mm/s, Pa s; force in N (``Pa * mm^2 = 1e-6 N``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "AxisymmetricResult",
    "axisymmetric_force",
    "axisymmetric_mesh",
    "graded_coordinates",
    "mandel_rate",
    "plate_solve",
    "stokes_space",
]

BCS = ("slip", "noslip")


@dataclass(frozen=True)
class AxisymmetricResult:
    """One axisymmetric solve: ``force`` (N), the mesh size ``maxh`` (mm), the smallest element
    size at the rim corner ``corner_h`` (mm), ``grading`` (the exponent), ``ndof``, ``elements``;
    ``midplane_force`` (N) is the independent check ``-int sigma_zz 2 pi r dr`` over the midplane
    (equilibrium of the upper half with a traction-free side: equal to ``force`` in the limit)."""

    force: float
    midplane_force: float
    maxh: float
    corner_h: float
    grading: float
    ndof: int
    elements: int


def graded_coordinates(length: float, maxh: float, zone: float, grading: float) -> NDArray:
    """1D node coordinates on ``[0, length]``, graded toward ``length``.

    Uniform spacing ``<= maxh`` on ``[0, length - zone]``; on the last ``zone`` the nodes are
    ``length - zone (1 - t)^grading`` for ``t`` uniform with ``ceil(zone / maxh)`` steps (a radical
    mesh toward a corner singularity, Babuska, Kellogg & Pitkaranta 1979, Numer. Math. 33:447).
    ``grading = 1`` gives uniform spacing throughout. The smallest step is
    ``zone / n^grading``; halving ``maxh`` halves every step when ``grading = 1``.
    """
    if not (length > 0 and maxh > 0 and 0 < zone <= length):
        raise ValueError(
            f"need length > 0, maxh > 0 and 0 < zone <= length, got {length!r}, {maxh!r}, {zone!r}"
        )
    if not grading >= 1.0:
        raise ValueError(f"grading must be >= 1 (1 = uniform), got {grading!r}")
    n_c = max(1, math.ceil(zone / maxh - 1e-9))
    t = np.linspace(0.0, 1.0, n_c + 1)
    tail = length - zone * (1.0 - t) ** grading
    rest = length - zone
    if rest <= 0:
        return tail
    n_u = max(1, math.ceil(rest / maxh - 1e-9))
    return np.concatenate([np.linspace(0.0, rest, n_u + 1)[:-1], tail])


def axisymmetric_mesh(R: float, half_height: float, maxh: float, grading: float = 1.0,
                      zone: float | None = None):
    """Structured triangles on ``[0, R] x [0, half_height]``, graded toward ``(R, half_height)``.

    Tensor product of :func:`graded_coordinates` in ``r`` and ``z`` (grading zone ``zone``,
    default ``half_height``, in both directions); every rectangle is split into two triangles
    along the diagonal through the vertex nearest the domain's nearest corner, so that no triangle
    has two edges on the boundary (Taylor-Hood P2/P1 needs that; Boffi 1997, SIAM J. Numer. Anal.
    34:664). Boundary names: ``"axis"`` (r = 0), ``"mid"`` (z = 0), ``"top"`` (z = half_height),
    ``"side"`` (r = R). Returns ``(ngsolve.Mesh, smallest corner step)``.
    """
    import netgen.meshing as ngm
    from ngsolve import Mesh

    if not (R > 0 and half_height > 0):
        raise ValueError(f"R and half_height must be positive, got {R!r}, {half_height!r}")
    zone = half_height if zone is None else zone
    rr = graded_coordinates(R, maxh, min(zone, R), grading)
    zz = graded_coordinates(half_height, maxh, min(zone, half_height), grading)
    nr, nz = len(rr), len(zz)
    Rg, Zg = np.meshgrid(rr, zz, indexing="ij")
    xyz = np.column_stack([Rg.ravel(), Zg.ravel(), np.zeros(nr * nz)])
    idx = np.arange(nr * nz).reshape(nr, nz)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()  # (i, j), (i+1, j)
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()  # (i+1, j+1), (i, j+1)
    ii, jj = np.meshgrid(np.arange(nr - 1), np.arange(nz - 1), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    # diagonal a-c ("/") where the nearest domain corner is lower-left or upper-right
    slash = (ii < (nr - 1) / 2) == (jj < (nz - 1) / 2)
    t_slash = np.concatenate([np.stack([a, b, c], 1)[slash], np.stack([a, c, d], 1)[slash]])
    ns = ~slash
    t_back = np.concatenate([np.stack([a, b, d], 1)[ns], np.stack([b, c, d], 1)[ns]])
    tris = np.concatenate([t_slash, t_back])  # counter-clockwise in (r, z)

    m = ngm.Mesh(dim=2)
    m.AddPoints(np.ascontiguousarray(xyz))
    m.Add(ngm.FaceDescriptor(surfnr=1, domin=1, domout=0, bc=1))
    m.SetMaterial(1, "sample")
    m.AddElements(dim=2, index=1, data=np.ascontiguousarray(tris, dtype=np.int32), base=0)
    edges = {
        "mid": np.stack([idx[:-1, 0], idx[1:, 0]], 1),
        "side": np.stack([idx[-1, :-1], idx[-1, 1:]], 1),
        "top": np.stack([idx[1:, -1], idx[:-1, -1]], 1),
        "axis": np.stack([idx[0, 1:], idx[0, :-1]], 1),
    }
    for nr_bc, (name, seg) in enumerate(edges.items(), start=1):
        m.Add(ngm.FaceDescriptor(surfnr=nr_bc + 1, domin=1, domout=0, bc=nr_bc))
        for p, q in seg:
            m.Add(ngm.Element1D([ngm.PointId(int(p) + 1), ngm.PointId(int(q) + 1)],
                                index=nr_bc))
        m.SetBCName(nr_bc - 1, name)
    corner = min(rr[-1] - rr[-2], zz[-1] - zz[-2])
    return Mesh(m), float(corner)


def axisymmetric_force(
    R: float,
    h: float,
    eta: float,
    V: float,
    bc: str = "noslip",
    *,
    maxh: float | None = None,
    grading: float = 3.0,
    zone: float | None = None,
) -> AxisymmetricResult:
    """Initial plate force (N) of a Newtonian cylinder squeezed at speed ``V`` (module docstring).

    ``R``, ``h`` (full height), ``maxh`` in mm (default ``h / 32``), ``eta`` in Pa s, ``V`` in
    mm/s. ``grading`` >= 1 grades the mesh toward the rim corner over ``zone`` (default ``h / 2``;
    1 = uniform). Accuracy of the no-slip force (``R/h = 5``, benchmarks/axisym_stefan.py): the
    default mesh (``h/32``, grading 3, 24k DOFs) is within 1e-5 of the converged force; the
    observed order is 1.2 on uniform meshes (the rim-corner singularity), 2.4 with grading 2 and
    3.1-3.4 with grading 3. Slip plates: exact for any mesh (module docstring).
    """
    check_inputs(bc, R=R, h=h, eta=eta, V=V)
    maxh = h / 32.0 if maxh is None else float(maxh)
    mesh, corner = axisymmetric_mesh(R, h / 2.0, maxh, grading, zone)
    X = stokes_space(mesh, bc)
    up, force = plate_solve(X, eta, V)
    mid = _midplane_force(mesh, up, eta)
    return AxisymmetricResult(force, float(mid), maxh, corner, float(grading), X.ndof, mesh.ne)


def check_inputs(bc: str, **values: float) -> None:
    """Refuse (``ValueError``) a plate condition other than :data:`BCS` or a value that is not
    positive and finite."""
    if bc not in BCS:
        raise ValueError(f"bc must be 'slip' or 'noslip', got {bc!r}")
    for name, val in values.items():
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive finite number, got {val!r}")


def stokes_space(mesh, bc: str):
    """The Taylor-Hood space (P2 velocity, P1 pressure) of the meridian mesh: ``u_r = 0`` on the
    axis (and on the top plate for ``"noslip"``), ``u_z`` prescribed on the midplane and the
    top plate."""
    from ngsolve import H1, VectorH1

    plates_r = "axis|top" if bc == "noslip" else "axis"
    return VectorH1(mesh, order=2, dirichletx=plates_r, dirichlety="mid|top") * H1(mesh, order=1)


def plate_solve(X, eta: float, V: float, stuck: dict[int, float] | None = None,
                viscosity: NDArray | None = None):  # fmt: skip
    """The axisymmetric Stokes solution on the mesh's current geometry (deformed, if a
    deformation is set: the weight ``r`` is the current radius) with the top plate moving at
    ``-V/2`` and the midplane at rest; returns ``(up, force)``, the force (N) on the top plate
    from the dissipation ``F V = 2 * 2 pi int 2 eta eps:eps r dr dz`` of the upper half (module
    docstring). ``stuck``: further velocity dofs held at the given values (free-surface nodes
    that touched the plate and move with it; they are part of the plate, so the force by
    dissipation includes them).

    ``viscosity``: an anisotropic law instead of ``2 eta``, the Mandel secant viscosity per
    element ``(ne, 4, 4)`` (Pa s) on the rate components ``(rr, theta theta, zz, sqrt 2 rz)``
    (:func:`mandel_rate`): the stress ``tau = V[eps]`` and the dissipation ``eps . V eps``
    (Taylor-Hood: the p-terms still vanish, so the force is the dissipation for any symmetric
    ``V``)."""
    from ngsolve import (
        L2,
        BilinearForm,
        BitArray,
        CoefficientFunction,
        GridFunction,
        InnerProduct,
        dx,
        grad,
        x,
    )

    (u, p), (v, q) = X.TnT()
    r = x

    def div(w):
        G = grad(w)
        return G[0, 0] + G[1, 1] + w[0] / r

    mesh = X.mesh
    if viscosity is None:  # eps:eps is the dot product of the Mandel vectors
        power = 2 * eta * InnerProduct(mandel_rate(u), mandel_rate(v))
    else:
        gV = GridFunction(L2(mesh, order=0, dim=16))
        gV.vec.FV().NumPy()[:] = np.ascontiguousarray(viscosity, dtype=float).ravel()
        power = InnerProduct(gV.Reshape((4, 4)) * mandel_rate(u), mandel_rate(v))
    a = BilinearForm(X)
    a += (power - p * div(v) - q * div(u)) * r * dx
    a.Assemble()
    up = GridFunction(X)
    up.components[0].Set(CoefficientFunction((0, -V / 2.0)), definedon=mesh.Boundaries("top"))
    free = BitArray(X.FreeDofs())
    for dof, value in (stuck or {}).items():
        free.Clear(dof)
        up.vec[dof] = value
    rhs = -(a.mat * up.vec)
    up.vec.data += a.mat.Inverse(free, inverse="umfpack") * rhs
    # the discrete dissipation a(u, u) of the half-height (the p-terms vanish, see above)
    half = InnerProduct(up.vec, a.mat * up.vec)
    return up, float(2.0 * 2.0 * math.pi * half / V * 1e-6)


def mandel_rate(w):
    """The rate of deformation of an axisymmetric velocity ``w = (u_r, u_z)`` (no swirl) in
    Mandel components on ``(r, theta, z)``: ``(d_r u_r, u_r / r, d_z u_z, sqrt 2 (d_z u_r + d_r
    u_z) / 2)`` (the ``theta z`` and ``r theta`` components vanish), an NGSolve coefficient
    function of the meridian coordinates ``(x, y) = (r, z)``."""
    from ngsolve import CoefficientFunction, grad, x

    G = grad(w)
    return CoefficientFunction((G[0, 0], w[0] / x, G[1, 1], (G[0, 1] + G[1, 0]) / math.sqrt(2)))


def _midplane_force(mesh, up, eta: float) -> float:
    """``-int sigma_zz 2 pi r dr`` (N) on ``z = 0``, integrated over the element boundaries of the
    volume elements that lie on the midplane, so that ``grad`` is the element's full gradient (on
    a boundary element NGSolve's ``grad`` is the tangential gradient only)."""
    from ngsolve import IfPos, Integrate, dx, grad, specialcf, x, y

    uh, ph = up.components
    szz = -ph + 2 * eta * grad(uh)[1, 1]
    on_mid = IfPos(y - 1e-12, 0.0, 1.0) * (-specialcf.normal(2)[1])  # facets on z = 0, n = -e_z
    half = Integrate(szz * on_mid * 2 * math.pi * x * dx(element_boundary=True, bonus_intorder=2),
                     mesh)
    return float(-half * 1e-6)
