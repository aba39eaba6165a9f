"""Sticking contact of the free surface with no-slip plates (the squeeze's ``plate_contact``).

Next to a no-slip rim the free surface rolls over toward the plate and, after a few percent of
compression, reaches it (docs/numerics.md §3). Without contact it passes through the plate plane;
real material touches and sticks. With this contact a free-surface (``side``) vertex that reaches
a plate during a step is put where its straight path in the step met the plate (its height is the
plate's at the step's end) and from then on moves with the plate: the no-slip condition extended
over the contact. The same rule as the axisymmetric reference's ``contact``
(:func:`fiberflow.verify.axisymmetric_squeeze`), which the Newtonian 3D runs are compared with
(docs/numerics.md §9); contact stays closed once made (no release).

The stuck nodes get the plate's whole velocity ``w`` by a penalty (as the mold walls'
:class:`~fiberflow.fem.mold.WallContact`, Wriggers 2006, *Computational Contact Mechanics*)

    kappa int_side chi (u - w) . v ds,   kappa = PENALTY eta_ref / height,

integrated with the rule at the six P2 nodes of each face, so that ``chi`` acts node by node: 1
at stuck vertices, at the plate's own vertices and at the midpoints of edges between two such
vertices, 0 elsewhere. After each step the stuck vertices are put back exactly where they stick
(the penalty misses ``w`` by the traction it carries over ``kappa``, a small fraction of the
plate speed: 3e-4 in the test's heavily loaded ring) and the edges between them straight on the
plate.

Force: the plate's force is the reaction on its Dirichlet dofs (:func:`probes.plate_force`) plus
the contact's share, the penalty traction tested with the stuck vertices' hat functions (their
rows are free, so the penalty carries the whole load there; the plate vertices' rows are the
reaction's):

    F_contact = sum over the stuck vertices i of  int_side chi kappa (u - w) . e_z phi_i ds.

Serial runs only (as the mold).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .boundaries import MovingPlate
from .mold import PENALTY, nodal_ds
from .run import Run

__all__ = ["PlateContact", "PlateContactRun"]

Array = NDArray[np.float64]
#: Distance (relative to the charge's height) within which a vertex counts as on the plate.
REACH_TOL = 1e-9


class PlateContact:
    """The sticking contact of one squeeze run: the stuck side vertices per plate, the penalty
    terms on the Stokes solver, the placement of the stuck nodes and the contact's force."""

    def __init__(self, flow: Any, cm: Any, *, penalty: float = PENALTY) -> None:
        from ngsolve import BND, H1, GridFunction, Parameter

        if flow.comm is not None:
            raise ValueError("plate_contact runs serially: leave out mpirun")
        self.flow, self.cm = flow, cm
        mesh = flow.mesh
        faces = [el for el in mesh.Elements(BND) if el.mat == "side"]
        side = {v.nr for el in faces for v in el.vertices}
        # (name, rate of the plate's velocity per unit drive speed); the symmetric half's
        # midplane is no plate
        top = next(bc for bc in flow.S.conditions
                   if isinstance(bc, MovingPlate) and bc.region == "top")  # fmt: skip
        self.plates = [("top", top.rate)]
        if not cm.symmetric:
            self.plates.append(("bottom", 0.0))
        self.on_plate = [self._region_vertices(name) for name, _ in self.plates]
        held = set().union(*map(set, self.on_plate))
        self.side = np.array(sorted(side - held), dtype=np.int64)  # the free side vertices
        self.stuck = np.full(len(self.side), -1, dtype=np.int64)  # plate index, -1: free
        self.xy_stuck = np.zeros((len(self.side), 2))  # where a stuck vertex sticks
        self.faces = np.array([el.nr for el in faces], dtype=np.int64)  # boundary element numbers
        self.face_vertices = np.array([[v.nr for v in el.vertices] for el in faces],
                                      dtype=np.int64)  # fmt: skip
        edges = {e.nr: tuple(v.nr for v in mesh[e].vertices) for el in faces for e in el.edges}
        self.edges = np.array(sorted(edges), dtype=np.int64)
        self.edge_vertices = np.array([edges[e] for e in self.edges], dtype=np.int64)
        P1 = H1(mesh, order=1)
        if P1.ndof != mesh.nv:
            raise ValueError("the contact indicator needs one P1 dof per vertex")
        self.chi = [GridFunction(P1) for _ in self.plates]
        self.kappa = penalty * flow.eta_ref / cm.height
        self.speed = [Parameter(0.0) for _ in self.plates]  # the plate's velocity, mm/s
        self.first: float | None = None  # compression at the first stuck vertex
        self._set_indicators()
        self._attach(flow.S)

    def _region_vertices(self, region: str) -> NDArray[np.int64]:
        from ngsolve import BND

        mesh = self.flow.mesh
        return np.array(sorted({v.nr for el in mesh.Elements(BND) if el.mat == region
                                for v in el.vertices}), dtype=np.int64)  # fmt: skip

    # ---------------------------------------------------------------------------- forms
    def _attach(self, S: Any) -> None:
        """Add the penalty to the solver's forms (compound and velocity block) and the plate's
        velocity to its right-hand side."""
        from ngsolve import IfPos, InnerProduct, LinearForm

        dsc = nodal_ds("side")
        (u, _), (v, _) = S.X.TnT()
        uu, vv = S.V.TnT()
        for j in range(len(self.plates)):
            k = self.kappa * IfPos(self.chi[j] - 0.75, 1.0, 0.0)
            S.a += k * InnerProduct(u, v) * dsc
            S.a_v += k * InnerProduct(uu, vv) * dsc
            f = LinearForm(S.X)
            f += k * self.speed[j] * v[2] * dsc
            S.loads.append(f)

    def _on(self, j: int) -> NDArray[np.bool_]:
        """Which vertices lie on plate ``j``: its own and those stuck to it."""
        on = np.zeros(self.flow.nv, dtype=bool)
        on[self.side[self.stuck == j]] = True
        on[self.on_plate[j]] = True
        return on

    def _set_indicators(self) -> None:
        for j in range(len(self.plates)):
            self.chi[j].vec.FV().NumPy()[:] = self._on(j)

    def set_speed(self, w_s: float) -> None:
        """The plates' velocities at drive speed ``w_s`` (before each solve)."""
        for (_, rate), p in zip(self.plates, self.speed, strict=True):
            p.Set(rate * w_s)

    # ---------------------------------------------------------------------------- steps
    def plate_heights(self, travel: float) -> list[float]:
        """Heights (mm) of the plates after the drive ``travel`` (mm)."""
        return [self.cm.top_plate(travel / self.cm.h0), 0.0][: len(self.plates)]

    def after_step(self, d0: Array, s0: float, s1: float) -> None:
        """After an accepted step from travel ``s0`` (displacement ``d0``) to ``s1``: stick the
        free vertices that reached a plate, at the point where their path met it, and put every
        stuck vertex and edge back on its plate."""
        fl = self.flow
        d = fl.disp.vec.FV().NumPy()
        n1 = len(d) // fl.dim
        v, z_ref = self.side, fl.xyz0[self.side, 2]
        z0, z1 = z_ref + d0[2 * n1 + v], z_ref + d[2 * n1 + v]
        tol = REACH_TOL * self.cm.h0
        new = np.zeros(len(v), dtype=bool)
        for j, (p0, p1) in enumerate(zip(self.plate_heights(s0), self.plate_heights(s1),
                                         strict=True)):  # fmt: skip
            up = j == 0  # the top plate lies above the charge, the bottom plate below
            reach = (z1 >= p1 - tol) if up else (z1 <= p1 + tol)
            hit = reach & (self.stuck < 0) & ~new
            if not hit.any():
                continue
            a, b = z0[hit] - p0, z1[hit] - p1  # signed distances at the step's ends
            gap = np.minimum(a - b, -1e-300) if up else np.maximum(a - b, 1e-300)
            theta = np.clip(a / gap, 0.0, 1.0)  # where the path met the plate
            xy0 = fl.xyz0[v[hit], :2] + np.column_stack([d0[v[hit]], d0[n1 + v[hit]]])
            xy1 = fl.xyz0[v[hit], :2] + np.column_stack([d[v[hit]], d[n1 + v[hit]]])
            self.xy_stuck[hit] = xy0 + theta[:, None] * (xy1 - xy0)
            self.stuck[hit] = j
            new |= hit
        if new.any() and self.first is None:
            self.first = s1 / self.cm.h0
        self._place(s1)
        if new.any():
            self._set_indicators()
            fl.S.invalidate_preconditioner()

    def _place(self, travel: float) -> None:
        """The stuck vertices where they stick, at their plate's height after ``travel``; the
        edges between two vertices on the same plate straight (zero vertical bubble)."""
        fl = self.flow
        d = fl.disp.vec.FV().NumPy()
        n1 = len(d) // fl.dim
        heights = self.plate_heights(travel)
        for j in range(len(self.plates)):
            mine = self.stuck == j
            v = self.side[mine]
            if not len(v):
                continue
            d[v] = self.xy_stuck[mine, 0] - fl.xyz0[v, 0]
            d[n1 + v] = self.xy_stuck[mine, 1] - fl.xyz0[v, 1]
            d[2 * n1 + v] = heights[j] - fl.xyz0[v, 2]
            both = self._on(j)[self.edge_vertices].all(axis=1)
            d[2 * n1 + fl.nv + self.edges[both]] = 0.0

    # ---------------------------------------------------------------------------- outputs
    def force(self) -> float:
        """The contact's share of the top plate's force (N, at the last solve's speed): the
        penalty traction ``kappa chi (u - w) . e_z`` tested with the hat functions of the
        vertices stuck to it (module docstring)."""
        from ngsolve import IfPos, LinearForm

        from .probes import PA_MM2_TO_N

        mine = self.side[self.stuck == 0]
        if not len(mine):
            return 0.0
        u = self.flow.S.up.components[0]
        q = self.chi[0].space.TestFunction()  # P1: the hat functions
        k = self.kappa * IfPos(self.chi[0] - 0.75, 1.0, 0.0)
        f = LinearForm(k * (u[2] - self.speed[0]) * q * nodal_ds("side")).Assemble()
        return float(np.sum(f.vec.FV().NumPy()[mine])) * PA_MM2_TO_N

    def area(self) -> float:
        """Area (mm^2) of the free surface stuck to the top plate (side faces whose three
        vertices are on it): the contact beyond the charge's original top face."""
        from ngsolve import BND, CF, Integrate

        full = self._on(0)[self.face_vertices].all(axis=1)
        if not full.any():
            return 0.0
        a = np.asarray(Integrate(CF(1.0), self.flow.mesh, BND, element_wise=True, order=4))
        return float(np.sum(a[self.faces[full]]))

    def state(self) -> dict[str, Array]:
        """The checkpointed contact state."""
        return {"contact_stuck": self.stuck.copy(), "contact_xy": self.xy_stuck.copy(),
                "contact_first": np.array(np.nan if self.first is None else self.first)}

    def restore(self, arrays: dict[str, Array]) -> None:
        """Continue from a checkpoint's :meth:`state`."""
        if "contact_stuck" not in arrays:
            raise ValueError("the checkpoint is of a run without plate_contact: start afresh "
                             "(resume = false) or resume without plate_contact")  # fmt: skip
        self.stuck = arrays["contact_stuck"].astype(np.int64).copy()
        self.xy_stuck = arrays["contact_xy"].copy()
        first = float(arrays["contact_first"])
        self.first = None if np.isnan(first) else first
        self._set_indicators()
        self.flow.S.invalidate_preconditioner()


class PlateContactRun(Run):
    """The run loop with the plate contact: the plates' velocity before each solve, sticking and
    placement after each accepted step, the contact state in the checkpoint."""

    def __init__(self, *args: Any, plate_contact: PlateContact, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.plate_contact = plate_contact

    def solve_at(self, s: float) -> tuple[float, float, int, Array, Array, Array]:
        self.plate_contact.set_speed(self.problem.speed(s)[1])
        return super().solve_at(s)

    def _step(self, u: Array, L: Array, s: float, ds: float) -> tuple[float, int]:
        d0 = self.flow.disp.vec.FV().NumPy().copy()
        err, extra = super()._step(u, L, s, ds)
        if err <= 1.0:
            self.plate_contact.after_step(d0, s, s + ds)
        return err, extra

    def extra_state(self) -> dict[str, Array]:
        return self.plate_contact.state()

    def restore_extra(self, arrays: dict[str, Array]) -> None:
        self.plate_contact.restore(arrays)
