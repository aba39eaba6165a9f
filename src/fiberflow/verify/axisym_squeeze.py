"""Axisymmetric Lagrangian squeeze of a cylinder: the reference for the 3D FE's history.

The meridian mesh of :func:`fiberflow.verify.axisym.axisymmetric_mesh` (upper half, graded toward
the rim corner) moves with the flow, as the 3D engine's does: its P2 nodes are material points,
and each state's velocity is the axisymmetric Taylor-Hood Stokes solution on the current geometry
(:func:`fiberflow.verify.axisym.plate_solve`; the weight ``r`` is the current radius). The flow is
inertia-free, so the velocity per unit plate speed depends only on the geometry, and the shape
only on the travel ``s`` of the plates (their approach): the nodes follow ``dx/ds = u(x) / V``,
integrated with the explicit midpoint rule (second order; Hairer, Norsett & Wanner, *Solving
ODEs I*, II.1) in ``substeps`` equal steps per output interval. The top plate's nodes move with it
exactly. Without ``contact`` nothing holds the free surface off the plate, as in the 3D squeeze:
the free surface next to the no-slip rim rolls over toward the plate and passes through it
(``fold_gap`` turns negative). With ``contact`` a free-surface vertex that reaches the plate
sticks to it, the no-slip contact of real material: it is put where its path in the step met the
plate, and from then on its velocity (and that of the side edges between stuck vertices) is the
plate's, a Dirichlet condition; the force by dissipation then includes the contact.

The mesh is never rebuilt, so it can tangle: where the free surface rolls onto the plate, the
vertices just inside it (the corner cells of a graded mesh are 1e-3 mm and smaller) follow the
rolling too and overtake a stuck vertex or reach the plate themselves, and their element turns
inside out. Each state records the smallest ratio of an element's vertex-triangle area to its
initial one (``min_area_ratio``); from the first state where it is not positive the history is
not a solution (``valid``), and a ``RuntimeWarning`` names that state.

Fibers (``fibers``, :class:`AxisymmetricFibers`): the tensorial viscosity ``V = 2 eta (Idev +
beta AA')`` (paper eq. 9) with one orientation ``A`` per element, as in the 3D engine
(:class:`fiberflow.fem.material.ElementLaw`). Without swirl and with ``A_r theta = A_theta z =
0`` the charge stays axisymmetric: in the cylindrical basis ``(e_r, e_theta, e_z)`` (which does
not turn along a meridian path) the velocity gradient is ``L = [[d_r u_r, 0, d_z u_r], [0, u_r /
r, 0], [d_r u_z, 0, d_z u_z]]`` and the orientation model (Folgar-Tucker, paper eq. 22, by
default) acts on ``A``'s cylindrical components as on Cartesian ones; the closure is frame
invariant, so ``AA`` and ``V`` are too, and ``V`` couples only ``(rr, theta theta, zz, rz)``.
``L`` is the element's volume mean (``r``-weighted); each midpoint step advances ``A`` with the
mean ``L`` of the half step and then of the midpoint (:func:`fiberflow.orientation.step`, the
engine's RK4). A planar isotropic start ``A0 = diag(1/2, 1/2, 0)`` is the axisymmetric version of
the paper's planar tensorial charge.

Why a reference: the 2D mesh can be refined far beyond what a 3D mesh can afford, and the no-slip
squeeze of a Newtonian (or axisymmetric tensorial) cylinder is axisymmetric, so its force history
and midplane radius are the limits that the 3D mesh families must approach (3D:
``fiberflow.fem.squeeze`` with ``model = "newtonian"`` or a planar isotropic orientation;
``benchmarks/axisym_squeeze.py``).

Units: mm, mm/s, Pa s; force in N.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .axisym import axisymmetric_mesh, check_inputs, plate_solve, stokes_space

__all__ = ["AxisymmetricFibers", "AxisymmetricSqueeze", "axisymmetric_squeeze"]

Array = NDArray[np.float64]
#: The Mandel components ``(rr, theta theta, zz, rz)`` of an axisymmetric rate without swirl
#: (Mandel order ``(11, 22, 33, 23, 13, 12)`` with ``(1, 2, 3) = (r, theta, z)``).
AXISYMMETRIC = [0, 1, 2, 4]


@dataclass(frozen=True)
class AxisymmetricFibers:
    """The fiber charge of :func:`axisymmetric_squeeze`: the tensorial viscosity (paper eq. 9)
    with ``beta`` (``R_s - 1``), the initial orientation ``A0`` (3x3, in the cylindrical
    components ``(r, theta, z)``, the same in every element; ``A_r theta = A_theta z = 0`` for an
    axisymmetric charge) and its evolution (``orientation_model`` of
    :data:`fiberflow.orientation.MODELS` with ``xi`` and ``Ci``, ``closure``). The defaults are
    the paper's (Sec. 4.2) with a planar isotropic start."""

    A0: tuple[tuple[float, ...], ...] = ((0.5, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 0.0, 0.0))
    beta: float = 99.0
    orientation_model: str = "folgar_tucker"
    closure: str = "IBOF"
    xi: float = 1.0
    Ci: float = 0.01

    def __post_init__(self) -> None:
        """Refuse (``ValueError``) an ``A0`` that is not one orientation tensor (symmetric, unit
        trace, positive semi-definite) with ``A_r theta = A_theta z = 0``, and a model,
        closure or parameter that the engine refuses."""
        from ..tensors import check_orientation

        A0 = check_orientation(np.asarray(self.A0, dtype=float), name="A0")
        if A0.shape != (3, 3):
            raise ValueError(f"A0 must be one 3x3 orientation tensor, got shape {A0.shape}")
        if abs(A0[0, 1]) > 1e-12 or abs(A0[1, 2]) > 1e-12:
            raise ValueError("an axisymmetric charge needs A_r theta = A_theta z = 0, got "
                             f"{float(A0[0, 1])!r} and {float(A0[1, 2])!r}")  # fmt: skip
        law, _ = _fiber_law(self, 1.0)
        law.secant(A0[None], None)

    def initial(self, ne: int) -> Array:
        """``A0`` in every one of ``ne`` elements."""
        return np.broadcast_to(np.asarray(self.A0, dtype=float), (ne, 3, 3)).copy()


@dataclass(frozen=True)
class AxisymmetricSqueeze:
    """An axisymmetric squeeze history, per output state: ``compression`` (travel / h0),
    ``force`` (N, at speed ``V``), ``radius_mid`` (the free surface's radius on the midplane,
    mm), ``fold_gap`` (the smallest distance of a free free-surface vertex below the top plate,
    mm; negative where the free surface crossed the plate), ``contact_radius`` (mm: the
    outermost free-surface vertex stuck to the plate, the rim without contact), ``volume``
    (mm^3, the whole cylinder: its drift is the time integration's and the contact
    projection's error), ``min_area_ratio`` (the smallest ratio of an element's vertex-triangle
    area to its initial one: negative once an element has turned inside out, see ``valid``);
    the mesh: ``maxh``, ``corner_h`` (the smallest step at the rim
    corner), ``grading``, ``ndof``, ``elements``; ``substeps`` per output interval and
    ``contact``; with fibers the element orientations at the end, ``A`` ((elements, 3, 3), in
    ``(r, theta, z)``; ``None`` for a Newtonian charge)."""

    compression: Array
    force: Array
    radius_mid: Array
    fold_gap: Array
    contact_radius: Array
    volume: Array
    min_area_ratio: Array
    maxh: float
    corner_h: float
    grading: float
    ndof: int
    elements: int
    substeps: int
    contact: bool
    A: Array | None = None

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Per state: no element has turned inside out up to it (``min_area_ratio > 0`` at
        every state so far). The states after the first inversion are not a solution."""
        return np.logical_and.accumulate(self.min_area_ratio > 0.0)


class _Meridian:
    """The moving meridian mesh: its P2 displacement, the free-surface vertices and those stuck
    to the plate (with ``contact``), the element orientations (with ``fibers``)."""

    def __init__(self, mesh, bc: str, eta: float, V: float,
                 fibers: AxisymmetricFibers | None = None) -> None:  # fmt: skip
        from ngsolve import BND, GridFunction, VectorH1

        self.mesh, self.eta, self.V = mesh, eta, V
        self.fibers = fibers
        self.A = None if fibers is None else fibers.initial(mesh.ne)
        if fibers is not None:
            self._law, self._advance = _fiber_law(fibers, eta)
        self.X = stokes_space(mesh, bc)
        self.disp = GridFunction(VectorH1(mesh, order=2))
        mesh.SetDeformation(self.disp)
        self.d = self.disp.vec.FV().NumPy()
        self.n1 = len(self.d) // 2
        self.xy0 = np.array([v.point for v in mesh.vertices])
        faces = [el for el in mesh.Elements(BND) if el.mat == "side"]
        side = np.array(sorted({v.nr for el in faces for v in el.vertices}), dtype=np.int64)
        self.rim = side[np.argmax(self.xy0[side, 1])]  # the corner (R, h0/2): on the plate
        self.mid = side[np.argmin(self.xy0[side, 1])]  # (R, 0)
        self.side = side[side != self.rim]
        self.side_edges = [(el.vertices[0].nr, el.vertices[1].nr,
                            self.X.components[0].GetDofNrs(el.edges[0])) for el in faces]
        self.stuck = np.zeros(len(self.side), dtype=bool)
        self.triangles = np.array([[v.nr for v in el.vertices] for el in mesh.Elements()])
        self.area0 = self._areas(self.xy0)

    def vertices(self) -> Array:
        nv = self.mesh.nv
        return self.xy0 + np.column_stack([self.d[:nv], self.d[self.n1 : self.n1 + nv]])

    def volume(self) -> float:
        from ngsolve import Integrate, dx, x

        return 2.0 * 2.0 * math.pi * float(Integrate(x * dx, self.mesh))

    def _stuck_dofs(self) -> dict[int, float]:
        """Velocity dofs of the stuck vertices (the plate's velocity) and of the side edges
        between two of them (zero hierarchical coefficient: the edge moves with the plate)."""
        on = set(self.side[self.stuck].tolist()) | {int(self.rim)}
        dofs = {int(v): 0.0 for v in self.side[self.stuck]}
        dofs |= {self.n1 + int(v): -0.5 * self.V for v in self.side[self.stuck]}
        for a, b, (ex, ey) in self.side_edges:
            if a in on and b in on:
                dofs |= {ex: 0.0, ey: 0.0}
        return dofs

    def velocity(self) -> tuple[Array, float, Array | None]:
        """The velocity dofs (a copy), the plate force of the current geometry and, with
        fibers, the element-mean velocity gradient per unit plate speed (ne, 3, 3)."""
        visc = None
        if self.fibers is not None:
            visc = self._law.secant(self.A, None)[:, AXISYMMETRIC][:, :, AXISYMMETRIC]
        up, force = plate_solve(self.X, self.eta, self.V, self._stuck_dofs(), visc)
        L = None if self.fibers is None else self._element_L(up.components[0]) / self.V
        return up.components[0].vec.FV().NumPy().copy(), force, L

    def _element_L(self, u) -> Array:
        """``int_e L r dr dz / int_e r dr dz`` per element, in ``(r, theta, z)`` (module
        docstring)."""
        from ngsolve import Integrate, grad, x

        G = grad(u)
        w = np.asarray(Integrate(x, self.mesh, element_wise=True, order=4))
        L = np.zeros((self.mesh.ne, 3, 3))
        for (i, j), f in (((0, 0), G[0, 0]), ((0, 2), G[0, 1]), ((2, 0), G[1, 0]),
                          ((2, 2), G[1, 1]), ((1, 1), u[0] / x)):  # fmt: skip
            L[:, i, j] = np.asarray(Integrate(f * x, self.mesh, element_wise=True, order=4)) / w
        return L

    def advance(self, A: Array, L: Array | None, ds: float) -> Array | None:
        """The element orientations after the travel ``ds`` (mm) from ``A`` under ``L`` (per unit
        plate speed); ``None`` without fibers."""
        return None if self.fibers is None else self._advance(A, L, ds)

    def stick(self, d0: Array, plates: tuple[float, float], tol: float) -> None:
        """Stick the free-surface vertices that reached the plate during the step from the
        displacement ``d0`` (plate heights ``plates`` at its start and end) to the current one:
        each is put where its straight path met the plate, lowered with the plate to the end of
        the step, and moves with the plate from then on (no-slip contact)."""
        n1, v = self.n1, self.side
        z0, z1 = self.xy0[v, 1] + d0[n1 + v], self.xy0[v, 1] + self.d[n1 + v]
        p0, p1 = plates
        new = (z1 >= p1 - tol) & ~self.stuck
        if not new.any():
            return
        v, z0, z1 = v[new], z0[new], z1[new]
        theta = np.clip((p0 - z0) / np.maximum(z1 - z0 + p0 - p1, 1e-300), 0.0, 1.0)
        self.d[v] = d0[v] + theta * (self.d[v] - d0[v])  # r where the path met the plate
        self.d[n1 + v] = p1 - self.xy0[v, 1]
        self.stuck |= new
        for dof in self._stuck_dofs():  # the stuck edges straight on the plate
            if dof >= n1 + self.mesh.nv:
                self.d[dof] = 0.0

    def _areas(self, xy: Array) -> Array:
        """Signed areas of the elements' vertex triangles."""
        a, b, c = (xy[self.triangles[:, i]] for i in range(3))
        return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1])
                      - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))  # fmt: skip

    def state(self, plate: float) -> tuple[float, float, float, float]:
        """``(radius_mid, fold_gap, contact_radius, min_area_ratio)`` of the current
        geometry."""
        xy = self.vertices()
        free = self.side[~self.stuck]
        gap = float(np.min(plate - xy[free, 1])) if len(free) else math.nan
        held = np.append(self.side[self.stuck], self.rim)
        ratio = float(np.min(self._areas(xy) / self.area0))
        return float(xy[self.mid, 0]), gap, float(xy[held, 0].max()), ratio


def axisymmetric_squeeze(R: float, h0: float, eta: float, V: float, compression: float,
                         n_steps: int, bc: str = "noslip", *, maxh: float | None = None,
                         grading: float = 3.0, zone: float | None = None, substeps: int = 4,
                         contact: bool = False, fibers: AxisymmetricFibers | None = None
                         ) -> AxisymmetricSqueeze:  # fmt: skip
    """Squeeze a cylinder (radius ``R``, height ``h0``, mm; ``eta`` Pa s) at plate speed ``V``
    (mm/s) to ``compression`` (travel over ``h0``, in (0, 1)) in ``n_steps`` equal output
    intervals of ``substeps`` midpoint steps each (module docstring). Mesh as
    :func:`fiberflow.verify.axisym.axisymmetric_force` (``maxh`` default ``h0 / 32``).

    ``contact`` (``bc = "noslip"`` only): free-surface vertices that reach the top plate stick
    to it (module docstring); without it the rolling free surface passes through the plate.
    ``fibers``: a tensorial charge with an evolving orientation (:class:`AxisymmetricFibers`);
    ``None``: Newtonian."""
    check_inputs(bc, R=R, h0=h0, eta=eta, V=V)
    if contact and bc != "noslip":
        raise ValueError("contact sticks the free surface to no-slip plates: it needs "
                         f"bc = 'noslip', got {bc!r}")  # fmt: skip
    if not 0.0 < compression < 1.0:
        raise ValueError(f"compression must lie in (0, 1), got {compression!r}")
    for name, val in (("n_steps", n_steps), ("substeps", substeps)):
        if not (isinstance(val, int | np.integer) and val >= 1):
            raise ValueError(f"{name} must be a positive integer, got {val!r}")
    maxh = h0 / 32.0 if maxh is None else float(maxh)
    mesh, corner = axisymmetric_mesh(R, h0 / 2.0, maxh, grading, zone)
    m = _Meridian(mesh, bc, eta, V, fibers)
    c = np.linspace(0.0, compression, n_steps + 1)
    ds = (c[1] - c[0]) * h0 / substeps  # travel per substep
    dt, tol = ds / V, 1e-9 * h0
    rows = []
    try:
        for k in range(n_steps + 1):
            u, force, L = m.velocity()
            rows.append((force, *m.state(0.5 * (h0 - c[k] * h0)), m.volume()))
            for j in range(substeps if k < n_steps else 0):
                if j:
                    u, _, L = m.velocity()
                d0, a0 = m.d.copy(), m.A
                m.d[:] = d0 + 0.5 * dt * u
                m.A = m.advance(a0, L, 0.5 * ds)
                u_mid, _, L_mid = m.velocity()
                m.d[:] = d0 + dt * u_mid
                m.A = m.advance(a0, L_mid, ds)
                if contact:
                    top = 0.5 * (h0 - c[k] * h0 - j * ds)
                    m.stick(d0, (top, top - 0.5 * ds), tol)
    finally:
        mesh.UnsetDeformation()
    f, rm, gap, rc, ratio, vol = (np.array(col, dtype=float) for col in zip(*rows, strict=True))
    result = AxisymmetricSqueeze(c, f, rm, gap, rc, vol, ratio, maxh, float(corner),
                                 float(grading), m.X.ndof, mesh.ne, substeps, contact, m.A)
    if not result.valid.all():
        k = int(np.argmin(result.valid))
        warnings.warn(f"axisymmetric squeeze: an element turned inside out by {c[k]:.3g} "
                      f"compression (vertex-triangle area ratio {ratio[k]:.2g}): the states "
                      "from there on are not valid (the Lagrangian mesh tangles where the free "
                      "surface rolls onto the plate)", RuntimeWarning, stacklevel=2)  # fmt: skip
    return result


def _fiber_law(fibers: AxisymmetricFibers, eta: float):
    """The engine's element law (tensorial viscosity, closure) and orientation update for
    ``fibers``."""
    from ..fem.evolution import orientation_update
    from ..fem.material import ElementLaw
    from ..viscosity import Tensorial

    law = ElementLaw(Tensorial(eta=eta, beta=fibers.beta), fibers.closure)
    return law, orientation_update(fibers.orientation_model, fibers.closure, xi=fibers.xi,
                                   Ci=fibers.Ci)  # fmt: skip
