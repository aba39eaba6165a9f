"""Mold side walls: the cavity a squeezed charge fills, and the contact of the charge with them.

The cavity is prismatic between the plates: a plan-view outline, centred at the origin like the
charge, whose vertical walls stop the flow. Each wall is a half-plane ``n_j . x <= c_j`` (outward
unit normal ``n_j``; the edges of a convex polygon, the four sides of a rectangle) or the circle
``|x| <= R`` (normal ``x / |x|``). The gap of a point to wall ``j`` is ``g_j = c_j - n_j . x``
(``R - |x|``), positive inside.

Contact (the Kuhn-Tucker conditions ``g >= 0``, ``p_N >= 0``, ``p_N g = 0`` with the contact
pressure ``p_N``, enforced by a penalty with an active set; Wriggers 2006, *Computational
Contact Mechanics*, 2nd ed., Springer, penalty method and active set strategy): the lateral
(free-surface) vertices that reach a wall form the wall's active set, and the Stokes problem gets

    kappa int_side chi_j (u . n_j - w_j) (v . n_j) ds

for each wall, integrated with the rule at the six P2 nodes of each face, so that the indicator
``chi_j`` acts node by node (1 at active vertices and at the midpoints of edges between two of
them, 0 elsewhere): the active nodes keep a normal velocity ``w_j`` and slide freely along the
wall (slip); the free surface elsewhere stays traction free. ``w_j`` closes the gap over the coming
step with the time stepper's own rule: AB2 moves a node by ``ds (a u_n - b u_{n-1})``
(:mod:`fiberflow.fem.stepper`), so ``w = (g / ds + b u_{n-1} . n) / a`` (per unit drive speed;
``a = 1, b = 0`` for Euler and the midpoint start), and a node on the wall (``g = 0``) stays on
it. The wall's traction is ``kappa (u . n - w)``; with ``kappa =`` :data:`PENALTY`
``eta_ref / height`` the normal velocity misses ``w`` by a fraction ~1e-6 of the flow's
velocities. The contact pressure that decides a release is ``p_N = -sigma_nn`` of the Stokes
solution (:meth:`WallContact.pressure`; compressive positive).

The active set is updated at every step: before the solve at a state a vertex becomes active when
the last velocity would carry it onto or across the wall during the step (``g - ds u . n <=``
:data:`GAP_TOL` ``* size``); after the solve it is released where ``p_N`` is tensile
(``p_N < -`` :data:`RELEASE_TOL` ``max |p_N|``; the state is then solved again, until the
set holds) and stays free for the next step. After each step the active vertices, and any
vertex that crossed a wall unpredicted, are put on the wall along ``n_j``; the volume this
moves is kept (``info["contact_projection_volume"]``, mm^3, signed), and the deepest crossing
before it (``info["max_penetration"]``, mm).

Outputs: the filled fraction of the cavity (the area of the midplane outline's vertex polygon over
the cavity's, per output state: exact for polygon cavities, short by the inscribed polygon's
deficit in a circle) and, per wall, the compression at first contact (interpolated in the step
with the predicted velocity). The run stops when the fraction reaches ``1 - fill_tol``, every
midplane outline vertex touches a wall, or the coming step would bring the last of them onto a
wall: a closed cavity leaves the plates no flow to drive, so the run ends at that state (its
solve keeps the closing contacts free; their compression is the predicted one). The solve at a
state already holds the contacts that its step makes, so the force rises up to one step early.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .output import signed_area
from .run import Run

__all__ = [
    "GAP_TOL",
    "MAX_ACTIVE_SET",
    "PENALTY",
    "RELEASE_TOL",
    "TOUCH_TOL",
    "Cavity",
    "CavityRun",
    "CircleCavity",
    "PolygonCavity",
    "RectangleCavity",
    "WallContact",
    "cavity_from",
    "cavity_of",
    "charge_points",
    "check_inside",
    "nodal_ds",
]

Array = NDArray[np.float64]
#: The contact penalty ``kappa`` in units of ``eta_ref / height`` (Pa s/mm).
PENALTY = 1e6
#: Gap (relative to the cavity's size) below which a predicted node counts as on the wall.
GAP_TOL = 1e-9
#: Tensile contact pressure, relative to the largest ``|p_N|``, that releases a node.
RELEASE_TOL = 1e-6
#: Gap (relative to the cavity's size) below which an outline vertex touches a wall: the run
#: stops when every midplane vertex does (the cavity is full also where the vertex polygon
#: cannot cover it, as a circle).
TOUCH_TOL = 1e-6
#: Solves of one state while the active set changes (releases).
MAX_ACTIVE_SET = 4


# ------------------------------------------------------------------------------- the cavity
@dataclass(frozen=True)
class Cavity:
    """Base of the cavity outlines (lengths in mm)."""

    @property
    def walls(self) -> tuple[str, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def area(self) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def size(self) -> float:  # pragma: no cover - abstract
        """A length of the cavity (its largest extent)."""
        raise NotImplementedError

    def gaps(self, xy: Array) -> Array:  # pragma: no cover - abstract
        """Gaps ``g_j`` (n_walls, n) of the points ``xy`` (n, 2); positive inside."""
        raise NotImplementedError

    def normals(self, xy: Array) -> Array:  # pragma: no cover - abstract
        """Outward wall normals (n_walls, n, 2) at the points ``xy``."""
        raise NotImplementedError

    def gap_cf(self, j: int) -> Any:  # pragma: no cover - abstract
        """Gap to wall ``j`` as an NGSolve CoefficientFunction of the (current) position."""
        raise NotImplementedError

    def normal_cf(self, j: int) -> Any:  # pragma: no cover - abstract
        """Outward normal of wall ``j`` (a 3-vector CoefficientFunction)."""
        raise NotImplementedError

    def boundary(self, n: int = 256) -> Array:  # pragma: no cover - abstract
        """Points (k, 2) along the cavity's outline, for plots."""
        raise NotImplementedError


@dataclass(frozen=True)
class PolygonCavity(Cavity):
    """A convex polygon through ``points`` ((n, 2), mm, either orientation); wall ``j`` is the
    edge from point ``j`` to point ``j + 1`` (``names`` names them; default ``wall0``, ...)."""

    points: tuple[tuple[float, float], ...]
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.points, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.all(np.isfinite(p)):
            raise ValueError(f"mold points must be at least 3 finite [x, y] pairs, got "
                             f"{self.points!r}")  # fmt: skip
        d = np.roll(p, -1, axis=0) - p
        cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
        scale = float(np.ptp(p, axis=0).max()) ** 2
        if np.any(np.hypot(d[:, 0], d[:, 1]) <= 1e-12 * math.sqrt(scale)):
            raise ValueError(f"mold points {self.points!r} repeat a point")
        if not (np.all(cross > 1e-12 * scale) or np.all(cross < -1e-12 * scale)):
            raise ValueError(f"mold points {self.points!r} must make a convex polygon (every "
                             "turn the same way, no three points on a line)")  # fmt: skip
        if self.names is not None and len(self.names) != len(p):
            raise ValueError(f"mold wall names {self.names!r} must be one per edge ({len(p)})")

    def _ccw(self) -> Array:
        p = np.asarray(self.points, dtype=float)
        return p if signed_area(p) > 0 else p[::-1]

    def _half_planes(self) -> tuple[Array, Array]:
        """Outward unit normals (n, 2) and offsets (n,) of the walls, in the order of ``points``."""
        p = np.asarray(self.points, dtype=float)
        d = np.roll(p, -1, axis=0) - p
        n = np.column_stack([d[:, 1], -d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
        if signed_area(p) < 0:
            n = -n  # clockwise points: the right-hand normal points inward
        return n, np.einsum("ij,ij->i", n, p)

    @property
    def walls(self) -> tuple[str, ...]:
        return self.names or tuple(f"wall{j}" for j in range(len(self.points)))

    @property
    def area(self) -> float:
        return abs(signed_area(np.asarray(self.points, dtype=float)))

    @property
    def size(self) -> float:
        return float(np.ptp(np.asarray(self.points, dtype=float), axis=0).max())

    def gaps(self, xy: Array) -> Array:
        n, c = self._half_planes()
        return c[:, None] - n @ np.asarray(xy, dtype=float).T

    def normals(self, xy: Array) -> Array:
        n, _ = self._half_planes()
        return np.broadcast_to(n[:, None, :], (len(n), len(xy), 2))

    def gap_cf(self, j: int) -> Any:
        from ngsolve import x, y

        n, c = self._half_planes()
        return float(c[j]) - float(n[j, 0]) * x - float(n[j, 1]) * y

    def normal_cf(self, j: int) -> Any:
        from ngsolve import CF

        n, _ = self._half_planes()
        return CF((float(n[j, 0]), float(n[j, 1]), 0.0))

    def boundary(self, n: int = 256) -> Array:
        p = np.asarray(self.points, dtype=float)
        return np.vstack([p, p[:1]])


def RectangleCavity(length: float, width: float) -> PolygonCavity:  # noqa: N802 - a shape
    """The rectangle ``length`` (along ``e1``) x ``width`` (along ``e2``) centred at the origin;
    walls ``+x``, ``+y``, ``-x``, ``-y``."""
    for name, v in (("length", length), ("width", width)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"mold {name} must be a positive length (mm), got {v!r}")
    a, b = length / 2.0, width / 2.0
    return PolygonCavity(((a, -b), (a, b), (-a, b), (-a, -b)), names=("+x", "+y", "-x", "-y"))


@dataclass(frozen=True)
class CircleCavity(Cavity):
    """The circle of ``diameter`` (mm) centred at the origin; one wall, ``circle``."""

    diameter: float

    def __post_init__(self) -> None:
        d = self.diameter
        if not (isinstance(d, int | float) and math.isfinite(d) and d > 0):
            raise ValueError(f"mold diameter must be a positive length (mm), got {d!r}")

    @property
    def walls(self) -> tuple[str, ...]:
        return ("circle",)

    @property
    def area(self) -> float:
        return math.pi * self.diameter**2 / 4.0

    @property
    def size(self) -> float:
        return float(self.diameter)

    def gaps(self, xy: Array) -> Array:
        xy = np.asarray(xy, dtype=float)
        return (self.diameter / 2.0 - np.hypot(xy[:, 0], xy[:, 1]))[None, :]

    def normals(self, xy: Array) -> Array:
        xy = np.asarray(xy, dtype=float)
        r = np.maximum(np.hypot(xy[:, 0], xy[:, 1]), 1e-300)
        return (xy / r[:, None])[None]

    def gap_cf(self, j: int) -> Any:
        from ngsolve import sqrt, x, y

        return self.diameter / 2.0 - sqrt(x * x + y * y)

    def normal_cf(self, j: int) -> Any:
        from ngsolve import CF, sqrt, x, y

        r = sqrt(x * x + y * y) + 1e-300
        return CF((x / r, y / r, 0.0))

    def boundary(self, n: int = 256) -> Array:
        t = np.linspace(0.0, 2.0 * np.pi, n + 1)
        return 0.5 * self.diameter * np.column_stack([np.cos(t), np.sin(t)])



MOLD_KEYS = {"rectangle": ("length", "width"), "circle": ("diameter",), "polygon": ("points",)}


def cavity_from(spec: Cavity | Mapping[str, Any]) -> Cavity:
    """A cavity object, or a dict ``{"shape": "rectangle", "length": .., "width": ..}``
    (``"circle"``: ``diameter``; ``"polygon"``: ``points``) as the ``[mold]`` table."""
    if isinstance(spec, Cavity):
        return spec
    if not isinstance(spec, Mapping):
        raise ValueError(f"mold must be a Cavity or a dict with shape, got {spec!r}")
    shape = spec.get("shape")
    if shape not in MOLD_KEYS:
        raise ValueError(f"mold shape = {shape!r} is not allowed; expected one of "
                         f"{list(MOLD_KEYS)}")  # fmt: skip
    allowed = {"shape", *MOLD_KEYS[shape]}
    extra = sorted(set(spec) - allowed)
    missing = [k for k in MOLD_KEYS[shape] if spec.get(k) is None]
    if extra or missing:
        raise ValueError(f"mold shape = {shape!r} takes {sorted(allowed)}; "
                         f"missing {missing}, not allowed {extra}")  # fmt: skip
    if shape == "rectangle":
        return RectangleCavity(spec["length"], spec["width"])
    if shape == "circle":
        return CircleCavity(spec["diameter"])
    return PolygonCavity(tuple(tuple(float(c) for c in p) for p in spec["points"]))


def cavity_of(case: Any) -> Cavity | None:
    """The cavity of a case's ``[mold]`` keys (``None`` without ``mold.shape``)."""
    from ..case import CaseError

    g = case.geometry
    given = {k: getattr(g, f"mold_{k}") for k in ("length", "width", "diameter", "points")}
    if g.mold_shape is None:
        extra = [k for k, v in given.items() if v is not None]
        if extra:
            raise CaseError(f"{case._loc('mold_' + extra[0])} needs {case._loc('mold_shape')}")
        return None
    spec = {"shape": g.mold_shape} | {k: v for k, v in given.items() if v is not None}
    for k in MOLD_KEYS[g.mold_shape]:
        if spec.get(k) is None:
            raise CaseError(f"{case._loc('mold_' + k)} is required for "
                            f"{case._loc('mold_shape')} = {g.mold_shape!r}")  # fmt: skip
    extra = sorted(set(spec) - {"shape", *MOLD_KEYS[g.mold_shape]})
    if extra:
        raise CaseError(f"{case._loc('mold_' + extra[0])} is not a key of "
                        f"{case._loc('mold_shape')} = {g.mold_shape!r}")  # fmt: skip
    try:
        return cavity_from(spec)
    except ValueError as e:
        raise CaseError(str(e)) from None


def charge_points(outline: Any, r0: float, n: int = 720) -> Array:
    """Points (k, 2) on the plan-view outline of the charge (a :mod:`fiberflow.fem.charge`
    outline, or the cylinder of radius ``r0`` for ``None``)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    if outline is None:
        return r0 * np.column_stack([np.cos(t), np.sin(t)])
    if hasattr(outline, "points"):
        return np.asarray(outline.points, dtype=float)
    return np.column_stack([outline.a * np.cos(t), outline.b * np.sin(t)])


def check_inside(cavity: Cavity, points: Array) -> None:
    """Refuse (``ValueError``) a charge whose outline ``points`` leaves the cavity."""
    g = cavity.gaps(points)
    j, i = np.unravel_index(np.argmin(g), g.shape)
    if g[j, i] < -GAP_TOL * cavity.size:
        x, y = points[i]
        raise ValueError(f"the charge must lie inside the mold at the start: its point "
                         f"({x:.6g}, {y:.6g}) mm is {-g[j, i]:.4g} mm beyond the wall "
                         f"{cavity.walls[j]!r} of {cavity!r}")  # fmt: skip


# ------------------------------------------------------------------------------ the contact
#: The six P2 nodes of the reference triangle (vertices, then edge midpoints), equal weights.
P2_NODES = ((0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (0.5, 0.0), (0.5, 0.5), (0.0, 0.5))


def nodal_ds(region: str) -> Any:
    """``ds(region)`` with the rule at the six P2 nodes of each triangle (:data:`P2_NODES`): a
    boundary term integrated with it acts node by node."""
    from ngsolve import TRIG, IntegrationRule, ds

    ir = IntegrationRule(points=list(P2_NODES), weights=[1.0 / 12.0] * 6)
    return ds(region, intrules={TRIG: ir})


class WallContact:
    """The charge-wall contact of one run (see the module docstring): active sets, the penalty
    terms on the Stokes solver, the projection onto the walls, the filled fraction and the first
    contact of each wall."""

    def __init__(self, cavity: Cavity, flow: Any, cm: Any, *, fill_tol: float = 1e-3,
                 penalty: float = PENALTY, region: str = "side") -> None:  # fmt: skip
        from ngsolve import BND, H1, GridFunction, Parameter

        if flow.comm is not None:
            raise ValueError("a mold runs serially: leave out mpirun")
        if not 0.0 < fill_tol < 1.0:
            raise ValueError(f"mold fill_tol must lie in (0, 1), got {fill_tol!r}")
        self.cavity, self.flow, self.cm, self.fill_tol = cavity, flow, cm, fill_tol
        self.region = region
        mesh = flow.mesh
        self.side = np.array(sorted({v.nr for el in mesh.Elements(BND) if el.mat == region
                                     for v in el.vertices}), dtype=np.int64)  # fmt: skip
        nw = len(cavity.walls)
        self.active = np.zeros((nw, len(self.side)), dtype=bool)
        self.released = np.zeros_like(self.active)
        P1 = H1(mesh, order=1)
        if P1.ndof != mesh.nv:
            raise ValueError("the contact indicator needs one P1 dof per vertex")
        self.chi = [GridFunction(P1) for _ in range(nw)]
        self.kappa = penalty * flow.eta_ref / cm.height
        self.rate_gap, self.rate_hist = Parameter(0.0), Parameter(0.0)
        self.u_prev = GridFunction(flow.S.V)
        self.first_contact: dict[str, float | None] = dict.fromkeys(cavity.walls)
        self.projected_volume = 0.0
        self.max_penetration = 0.0  # largest gap below zero before a projection (mm)
        self.ws_last = 0.0
        label = "mid" if "mid" in cm.rings else "bottom"
        if label not in cm.rings:
            raise ValueError("a mold needs the layered mesh (its midplane ring of vertices): "
                             "leave out mesh_kind = 'occ'")  # fmt: skip
        self.ring = np.searchsorted(self.side, np.asarray(cm.rings[label]))  # midplane outline
        self.closing = False  # the coming step closes the cavity: the run ends at this state
        self._star = _incidence(mesh, self.side)
        self._attach(flow.S, region)

    # ------------------------------------------------------------------------------ forms
    def _attach(self, S: Any, region: str) -> None:
        """Add the penalty to the solver's forms (the compound one and the velocity block) and
        its gap-rate part to the solver's right-hand side."""
        from ngsolve import IfPos, InnerProduct, LinearForm

        dsc = nodal_ds(region)
        (u, _), (v, _) = S.X.TnT()
        uu, vv = S.V.TnT()
        for j in range(len(self.cavity.walls)):
            n, g = self.cavity.normal_cf(j), self.cavity.gap_cf(j)
            on = IfPos(self.chi[j] - 0.75, 1.0, 0.0)
            k = self.kappa * on
            S.a += k * InnerProduct(u, n) * InnerProduct(v, n) * dsc
            S.a_v += k * InnerProduct(uu, n) * InnerProduct(vv, n) * dsc
            w = self.rate_gap * g + self.rate_hist * InnerProduct(self.u_prev, n)
            f = LinearForm(S.X)
            f += k * w * InnerProduct(v, n) * dsc
            S.loads.append(f)

    # ------------------------------------------------------------------------------ state
    def _state(self) -> tuple[Array, Array, Array, Array]:
        """Side-vertex positions (n, 2), gaps and normals per wall, velocities (n, 2) per unit
        drive speed of the last solve."""
        fl = self.flow
        xy = fl.vertex_positions(self.side)[:, :2]
        u = fl.vertex_velocities(self.side)[:, :2]
        u = u / self.ws_last if self.ws_last > 0 else np.zeros_like(u)
        return xy, self.cavity.gaps(xy), self.cavity.normals(xy), u

    def _set_indicators(self) -> None:
        for j, gf in enumerate(self.chi):
            vals = np.zeros(len(gf.vec))
            vals[self.side[self.active[j]]] = 1.0
            gf.vec.FV().NumPy()[:] = vals

    def before_solve(self, run: Run, s: float, w_s: float) -> None:
        """Before the solve at state ``run.k`` (travel ``s``): activate the vertices that the
        last velocity carries onto a wall during the coming step, and set the gap rates."""
        k, grid = run.k, run.problem.grid
        last = k >= run.n_steps  # the final state: no step follows, nothing is predicted
        ds = grid[k] - grid[k - 1] if last else grid[k + 1] - grid[k]
        st = run.stepper
        if st.scheme == "euler" or st.needs_start or st.ds_prev is None:
            a, b = 1.0, 0.0
        else:
            r = ds / st.ds_prev
            a, b = 1.0 + 0.5 * r, 0.5 * r
        xy, g, n, u = self._state()
        un = np.einsum("jnc,nc->jn", n, u)
        tol = GAP_TOL * self.cavity.size
        reach = (g - (0.0 if last else ds) * un <= tol) & ~self.released
        new = reach & ~self.active
        for j, name in enumerate(self.cavity.walls):
            if new[j].any() and self.first_contact[name] is None:
                theta = np.clip(g[j, new[j]] / np.maximum(ds * un[j, new[j]], 1e-300), 0.0, 1.0)
                self.first_contact[name] = float((s + theta.min() * ds) / self.cm.h0)
        if not last and np.all((self.active | reach).any(axis=0)[self.ring]):
            # every midplane vertex reaches a wall during the step: the cavity closes in it, and
            # with all of them held the plates could not move; the run ends at this state, whose
            # solve keeps the closing contacts free
            self.closing = True
            reach &= self.active
            new[:] = False
        changed = bool(new.any())
        self.active |= reach
        self.released[:] = False
        if changed:
            self._set_indicators()
            run.flow.S.invalidate_preconditioner()
        self.rate_gap.Set(w_s / (a * ds))
        self.rate_hist.Set(w_s * b / a)
        uprev = st.u_prev if (b != 0.0 and st.u_prev is not None) else 0.0
        self.u_prev.vec.FV().NumPy()[:] = uprev

    def pressure(self) -> Array:
        """Contact pressure ``p_N = -sigma_nn = p - n . tau . n`` (Pa, compressive positive) at
        the side vertices, per wall (zero where inactive), from the Stokes solution: the P1
        pressure at the vertex and the viscous stress ``tau = V_e[D_e]`` averaged over the
        elements around it. (The penalty's own traction sampled at the vertices would not do:
        on a P2 face a uniform pressure loads the edge midpoints and the vertex samples come
        out tensile; the consistent loads of a uniform pressure on a six-node triangle are zero
        at the vertices, Zienkiewicz & Taylor, *The Finite Element Method*, vol. 1.)"""
        fl = self.flow
        S = fl.S
        Vm = S.visc.vec.FV().NumPy().reshape(fl.ne, S.nm, S.nm)
        D = fl.element_D()
        s2 = math.sqrt(2.0)
        e = np.stack([D[:, 0, 0], D[:, 1, 1], D[:, 2, 2], s2 * D[:, 1, 2], s2 * D[:, 0, 2],
                      s2 * D[:, 0, 1]], axis=1)  # fmt: skip
        t = np.einsum("eij,ej->ei", Vm, e)  # Mandel tau; tau_12 = t_5 / sqrt 2
        tau = self._star @ np.column_stack([t[:, 0], t[:, 1], t[:, 5] / s2])
        p = S.up.components[1].vec.FV().NumPy()[self.side]
        xy = fl.vertex_positions(self.side)[:, :2]
        n = self.cavity.normals(xy)
        tnn = (n[..., 0] ** 2 * tau[:, 0] + n[..., 1] ** 2 * tau[:, 1]
               + 2.0 * n[..., 0] * n[..., 1] * tau[:, 2])  # fmt: skip
        return np.where(self.active, p[None, :] - tnn, 0.0)

    def after_solve(self, w_s: float) -> bool:
        """After the solve at a state: release the vertices whose contact pressure is tensile
        (they stay free for the next step too); returns whether any was released (the state is
        then solved again)."""
        self.ws_last = w_s
        if not self.active.any():
            return False
        p = self.pressure()
        tol = RELEASE_TOL * float(np.abs(p).max())
        rel = self.active & (p < -tol)
        if not rel.any():
            return False
        self.released |= rel
        self.active &= ~rel
        self._set_indicators()
        self.flow.S.invalidate_preconditioner()
        return True

    def after_step(self, run: Run, s_end: float) -> None:
        """After a step: put the active vertices, and any that crossed a wall, on the wall
        (along its normal); keep the volume this moves."""
        fl = self.flow
        xy, g, n, _ = self._state()
        tol = GAP_TOL * self.cavity.size
        crossed = g < -tol
        if crossed.any():
            self.max_penetration = max(self.max_penetration, float(-g.min()))
        for j, name in enumerate(self.cavity.walls):
            if (crossed[j] & ~self.active[j]).any() and self.first_contact[name] is None:
                self.first_contact[name] = float(s_end / self.cm.h0)
        newly = crossed & ~self.active
        self.active |= crossed
        move = np.einsum("jn,jn,jnc->nc", self.active, g, n)
        if not np.any(move):
            return
        v0 = float(np.sum(fl.element_volumes()))
        d = fl.disp.vec.FV().NumPy()
        n1 = len(d) // fl.dim
        free = ~fl.S.dirichlet_mask()
        for c in range(2):
            idx = c * n1 + self.side
            d[idx] += np.where(free[idx], move[:, c], 0.0)
        self.projected_volume += float(np.sum(fl.element_volumes())) - v0
        if newly.any():
            self._set_indicators()
            fl.S.invalidate_preconditioner()

    # ----------------------------------------------------------------------------- outputs
    def fill_fraction(self, outline: Array) -> float:
        """The midplane outline's area over the cavity's."""
        from .output import polygon_moments

        return abs(polygon_moments(outline)[0]) / self.cavity.area

    def record(self, run: Run, outline: Array) -> None:
        """Append the filled fraction of state ``run.k``; stop the run when the cavity is full."""
        f = self.fill_fraction(outline)
        run.hist["fill_fraction"].append(f)
        run.info["contact_projection_volume"] = self.projected_volume
        run.info["max_penetration"] = self.max_penetration
        touching = bool(np.all(self.cavity.gaps(outline).min(axis=0)
                               <= TOUCH_TOL * self.cavity.size))  # fmt: skip
        if (f >= 1.0 - self.fill_tol or touching or self.closing) and run.k < run.n_steps:
            why = ("the next step closes it" if self.closing else
                   "every outline vertex on a wall" if touching else "the fill tolerance")
            run.info["stopped"] = f"cavity full ({why}; fill fraction {f:.6g}) at step {run.k}"
            run.n_steps = run.k

    def results(self) -> dict[str, Any]:
        return {"wall_contact": dict(self.first_contact), "mold": repr(self.cavity)}


def _incidence(mesh: Any, vertices: NDArray[np.int64]) -> Any:
    """Sparse (len(vertices), ne) averaging matrix: row ``i`` is the mean over the volume
    elements that contain vertex ``vertices[i]``."""
    from scipy.sparse import csr_matrix

    where = np.full(mesh.nv, -1, dtype=np.int64)
    where[vertices] = np.arange(len(vertices))
    rows, cols = [], []
    for el in mesh.Elements():
        for v in el.vertices:
            if where[v.nr] >= 0:
                rows.append(where[v.nr])
                cols.append(el.nr)
    m = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(vertices), mesh.ne))
    count = np.asarray(m.sum(axis=1)).ravel()
    return csr_matrix(m.multiply(1.0 / np.maximum(count, 1.0)[:, None]))


class CavityRun(Run):
    """The run loop with the contact's per-step updates: activation and gap rates before each
    state's solve, release after it, projection onto the walls after each step.

    The gap rates are matched to the output interval, so the adaptive step control is off here
    (``step_tol`` is infinite: every step is the whole interval); the volume guard still holds.
    """

    def __init__(self, *args: Any, contact: WallContact, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.contact = contact
        self._midpoint = False
        self.control.tol = math.inf
        self.predict = False  # the active set changes the Dirichlet dofs between solves

    def solve_at(self, s: float) -> tuple[float, float, int, Array, Array, Array]:
        """Solve at travel ``s``; at a state (not the midpoint start), again after releases,
        until the active set holds (at most :data:`MAX_ACTIVE_SET` solves)."""
        if self._midpoint:
            out = super().solve_at(s)
            self.contact.ws_last = out[1]
            return out
        self.contact.before_solve(self, s, self.problem.speed(s)[1])
        solves = 0
        for _ in range(MAX_ACTIVE_SET):
            out = super().solve_at(s)
            solves += out[2]
            if not self.contact.after_solve(out[1]):
                break
        return out[0], out[1], solves, *out[3:]

    def _step(self, u: Array, L: Array, s: float, ds: float) -> int:
        self._midpoint = True  # a solve inside the step is the midpoint start of AB2
        try:
            out = super()._step(u, L, s, ds)
        finally:
            self._midpoint = False
        self.contact.after_step(self, s + ds)
        return out
