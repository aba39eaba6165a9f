"""Axisymmetric Lagrangian squeeze of a Newtonian cylinder: the reference for the 3D FE's history.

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

Why a reference: the 2D mesh can be refined far beyond what a 3D mesh can afford, and the no-slip
squeeze of a Newtonian cylinder is axisymmetric, so its force history and midplane radius are the
limits that the 3D mesh families must approach (3D: ``fiberflow.fem.squeeze`` with
``model = "newtonian"``; ``benchmarks/axisym_squeeze.py``).

Units: mm, mm/s, Pa s; force in N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .axisym import axisymmetric_mesh, check_inputs, plate_solve, stokes_space

__all__ = ["AxisymmetricSqueeze", "axisymmetric_squeeze"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AxisymmetricSqueeze:
    """An axisymmetric squeeze history, per output state: ``compression`` (travel / h0),
    ``force`` (N, at speed ``V``), ``radius_mid`` (the free surface's radius on the midplane,
    mm), ``fold_gap`` (the smallest distance of a free free-surface vertex below the top plate,
    mm; negative where the free surface crossed the plate), ``contact_radius`` (mm: the
    outermost free-surface vertex stuck to the plate, the rim without contact), ``volume``
    (mm^3, the whole cylinder: its drift is the time integration's and the contact
    projection's error); the mesh: ``maxh``, ``corner_h`` (the smallest step at the rim
    corner), ``grading``, ``ndof``, ``elements``; ``substeps`` per output interval and
    ``contact``."""

    compression: Array
    force: Array
    radius_mid: Array
    fold_gap: Array
    contact_radius: Array
    volume: Array
    maxh: float
    corner_h: float
    grading: float
    ndof: int
    elements: int
    substeps: int
    contact: bool


class _Meridian:
    """The moving meridian mesh: its P2 displacement, the free-surface vertices and those stuck
    to the plate (with ``contact``)."""

    def __init__(self, mesh, bc: str, eta: float, V: float) -> None:
        from ngsolve import BND, GridFunction, VectorH1

        self.mesh, self.eta, self.V = mesh, eta, V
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

    def velocity(self) -> tuple[Array, float]:
        """The velocity dofs (a copy) and the plate force of the current geometry."""
        up, force = plate_solve(self.X, self.eta, self.V, self._stuck_dofs())
        return up.components[0].vec.FV().NumPy().copy(), force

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

    def state(self, plate: float) -> tuple[float, float, float]:
        """``(radius_mid, fold_gap, contact_radius)`` of the current geometry."""
        xy = self.vertices()
        free = self.side[~self.stuck]
        gap = float(np.min(plate - xy[free, 1])) if len(free) else math.nan
        held = np.append(self.side[self.stuck], self.rim)
        return float(xy[self.mid, 0]), gap, float(xy[held, 0].max())


def axisymmetric_squeeze(R: float, h0: float, eta: float, V: float, compression: float,
                         n_steps: int, bc: str = "noslip", *, maxh: float | None = None,
                         grading: float = 3.0, zone: float | None = None, substeps: int = 4,
                         contact: bool = False) -> AxisymmetricSqueeze:  # fmt: skip
    """Squeeze a Newtonian cylinder (radius ``R``, height ``h0``, mm; ``eta`` Pa s) at plate
    speed ``V`` (mm/s) to ``compression`` (travel over ``h0``, in (0, 1)) in ``n_steps`` equal
    output intervals of ``substeps`` midpoint steps each (module docstring). Mesh as
    :func:`fiberflow.verify.axisym.axisymmetric_force` (``maxh`` default ``h0 / 32``).

    ``contact`` (``bc = "noslip"`` only): free-surface vertices that reach the top plate stick
    to it (module docstring); without it the rolling free surface passes through the plate."""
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
    m = _Meridian(mesh, bc, eta, V)
    c = np.linspace(0.0, compression, n_steps + 1)
    ds = (c[1] - c[0]) * h0 / substeps  # travel per substep
    dt, tol = ds / V, 1e-9 * h0
    rows = []
    try:
        for k in range(n_steps + 1):
            u, force = m.velocity()
            rows.append((force, *m.state(0.5 * (h0 - c[k] * h0)), m.volume()))
            for j in range(substeps if k < n_steps else 0):
                if j:
                    u, _ = m.velocity()
                d0 = m.d.copy()
                m.d[:] = d0 + 0.5 * dt * u
                u_mid, _ = m.velocity()
                m.d[:] = d0 + dt * u_mid
                if contact:
                    top = 0.5 * (h0 - c[k] * h0 - j * ds)
                    m.stick(d0, (top, top - 0.5 * ds), tol)
    finally:
        mesh.UnsetDeformation()
    f, rm, gap, rc, vol = (np.array(col, dtype=float) for col in zip(*rows, strict=True))
    return AxisymmetricSqueeze(c, f, rm, gap, rc, vol, maxh, float(corner), float(grading),
                               m.X.ndof, mesh.ne, substeps, contact)  # fmt: skip
