"""Lagrangian finite-element squeeze flow of a fiber-filled cylinder (paper Section 4.2, Figs. 3-6).

A quasi-static Stokes solve per step (:mod:`fiberflow.fem.stokes`) replaces the paper's
Abaqus/Explicit run: no mass scaling, no contact, no explicit step limit.

Kinematics. The mesh moves with the material (Lagrangian frame, DESIGN.md section 5): the
accumulated displacement ``d`` (P2, the velocity space) is applied with ``mesh.SetDeformation``.
The nodal ODE ``dx/dt = u(x, t)`` is integrated with the second-order Adams-Bashforth formula for
variable steps (Hairer, Norsett & Wanner, *Solving ODEs I*, III.5), ``d_{n+1} = d_n + dt_n ((1 +
r/2) u_n - (r/2) u_{n-1})``, ``r = dt_n / dt_{n-1}``, started by the explicit midpoint rule (one
extra solve). Each step therefore needs one Stokes solve, at the configuration where the outputs
(force, outline) are reported. Second order keeps the volume drift ``O(dt^2)`` (DESIGN.md section 5:
a midpoint update kept it to a few 1e-6). The plate positions are set exactly from the prescribed
motion after each update.

Orientation. One ``A`` per element (the velocity gradient of P2 is linear in a tetrahedron; its
element mean is second-order accurate at the centroid, and an element-constant ``D`` keeps
``eta_iiso`` well defined, DESIGN.md section 5). It is advanced with
:func:`fiberflow.orientation.step` (the same code as the analytical path) under the element-mean
velocity gradient, extrapolated to the step midpoint like the nodes. The viscosity follows as a 6x6
Mandel matrix per element.

Nonlinear laws (IISO, shear-thinning ``eta``): Picard (secant viscosity from the element-mean
``D``) for ``picard_steps`` iterations, then Newton with the model's tangent at the element-mean
``D`` (DESIGN.md section 5), until the relative change of the element rates ``D`` is below
``nl_tol``; :class:`NonlinearSolveError` otherwise. Measured: with slip plates Newton takes 2
solves per step. With no-slip plates IISO loses strong ellipticity and this element-mean tangent
(which drops the coupling through the element mean of ``D``) stops reducing the change; the run
then switches to Anderson-accelerated Picard (Walker & Ni 2011), about 8-15 solves per step.
With the iterative linear solver Newton is not used (its tangent is not symmetric; MinRes with
the reused factor makes each Picard solve cheap).

Boundary conditions (Fig. 3): the bottom plate (or the midplane of the symmetric half) has
``u3 = 0``; the top plate moves down with a smooth-step speed (Abaqus smooth step
``xi^3 (10 - 15 xi + 6 xi^2)`` over the first ``ramp`` fraction of the run, constant ``plate_speed``
afterwards). ``bc="slip"`` prescribes only ``u3`` on the plates; ``"noslip"`` all components.

Units: mm, s, Pa (``eta`` in Pa s). Force on the top plate, by virtual work with the discrete
reaction (residual tested with the lifting of ``e3`` on the top plate):
``F = -int_top sigma33 ds [Pa mm^2] * 1e-6 = N``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import orientation as _orientation
from ..closures import closure as _closure
from ..closures import closure_name
from ..orientation import paper_A0
from ..tensors import check_orientation, to_mandel4
from ..viscosity import IISO, ShearThinning, eta_iiso, get_model
from . import output as _out
from . import parallel as _par
from .mesh import CylinderMesh, cylinder_mesh
from .stokes import SolverError, StokesSolver

__all__ = [
    "FEResult",
    "MeshDistortionError",
    "NonFiniteError",
    "NonlinearSolveError",
    "SimulationError",
    "paper_A0",
    "simulate",
    "smooth_step",
]

Array = NDArray[np.float64]
DEFAULT_ETA = 1.0e5
PA_MM2_TO_N = 1e-6
_INTEGRATORS = ("ab2", "euler")
#: Elements per chunk of the viscosity evaluation (bounds its temporary memory).
VISCOSITY_CHUNK = 16384


# ------------------------------------------------------------------------------------- errors
class SimulationError(RuntimeError):
    """A squeeze run stopped; ``step`` and ``cause`` say where and why; the last good state is in
    the checkpoint (``checkpoint``, if an output folder was given)."""

    def __init__(self, step: int, cause: str, checkpoint: Path | None = None) -> None:
        self.step, self.cause, self.checkpoint = step, cause, checkpoint
        where = f"; last good state in {checkpoint}" if checkpoint else ""
        super().__init__(f"step {step}: {cause}{where}")


class MeshDistortionError(SimulationError):
    """An element inverted or became too distorted (Jacobian determinant check)."""


class NonlinearSolveError(SimulationError):
    """The Picard/Newton iteration diverged or did not converge."""


class NonFiniteError(SimulationError):
    """NaN or Inf in the velocity, the orientation or the force."""


# ------------------------------------------------------------------------------------- helpers
def smooth_step(xi: ArrayLike) -> Array:
    """Abaqus smooth step ``xi^3 (10 - 15 xi + 6 xi^2)`` clipped to ``[0, 1]`` (C2 continuous)."""
    x = np.clip(np.asarray(xi, dtype=float), 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


@dataclass(frozen=True)
class PlateMotion:
    """Speed ``v S(t / t_r)`` and its integral, the plate displacement ``delta(t)`` (mm)."""

    speed: float
    t_ramp: float

    def velocity(self, t: float) -> float:
        if self.t_ramp <= 0:
            return self.speed
        return float(self.speed * smooth_step(t / self.t_ramp))

    def displacement(self, t: float) -> float:
        v, tr = self.speed, self.t_ramp
        if tr <= 0 or t >= tr:
            return v * (t - tr / 2.0) if tr > 0 else v * t
        x = t / tr
        return v * tr * (2.5 * x**4 - 3.0 * x**5 + x**6)

    def time_at(self, delta: float) -> float:
        """Inverse of :meth:`displacement` (bisection on the ramp, closed form after it)."""
        v, tr = self.speed, self.t_ramp
        if delta <= 0.0:
            return 0.0
        if tr <= 0:
            return delta / v
        if delta >= v * tr / 2.0:
            return delta / v + tr / 2.0
        lo, hi = 0.0, tr
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.displacement(mid) < delta else (lo, mid)
        return 0.5 * (lo + hi)


def _total_time(motion_speed: float, delta_end: float, ramp: float) -> float:
    """Run time such that the ramp takes the fraction ``ramp`` of it: ``T = delta/v + t_r/2``."""
    return delta_end / motion_speed / (1.0 - ramp / 2.0)


@dataclass
class FEResult:
    """History of a finite-element squeeze run (arrays indexed by the output step).

    Same field names as :class:`fiberflow.analytic.lubricated.SqueezeResult` where meaningful:
    ``compression`` (1 - h/h0), ``height`` (mm), ``time`` (s), ``semi_axes`` (n, 2; major first,
    mm; of the midplane outline), ``angle`` (rad, major axis against ``e1``; NaN while circular to
    1e-9), ``A`` (n, 3, 3; volume mean), ``force`` (N). FE-specific: ``plate_speed`` (mm/s at that
    instant), ``semi_axes_top``/``angle_top`` (outline at the top plate), ``volume`` (mm^3, full
    sample), ``A_min``/``A_max`` (n, 3, 3; element-wise extremes), ``iterations`` (solves per
    step), ``linear_iterations`` (Krylov iterations per step; 1 per direct solve),
    ``factorizations`` (factorizations per step), ``wall_time`` (s per step),
    ``outline_mid``/``outline_top`` (lists of (k, 2) polylines), ``sigma33_normalized``
    (``F / (area_top eta epsdot)``), ``info``.
    """

    compression: Array
    height: Array
    time: Array
    semi_axes: Array
    angle: Array
    A: Array
    force: Array
    plate_speed: Array
    semi_axes_top: Array
    angle_top: Array
    volume: Array
    A_min: Array
    A_max: Array
    iterations: Array
    wall_time: Array
    sigma33_normalized: Array
    linear_iterations: Array
    factorizations: Array
    outline_mid: list[Array] = field(default_factory=list)
    outline_top: list[Array] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def semi_axes_mid(self) -> Array:
        return self.semi_axes

    @property
    def angle_mid(self) -> Array:
        return self.angle

    @property
    def axis_ratio(self) -> Array:
        return self.semi_axes[:, 0] / self.semi_axes[:, 1]

    @property
    def volume_error(self) -> float:
        return float(np.max(np.abs(self.volume / self.volume[0] - 1.0)))


_HISTORY_KEYS = (
    "compression", "height", "time", "semi_axes", "angle", "A", "force", "plate_speed",
    "semi_axes_top", "angle_top", "volume", "A_min", "A_max", "iterations", "wall_time",
    "sigma33_normalized", "linear_iterations", "factorizations",
)  # fmt: skip


class _Anderson:
    """Anderson acceleration of the Picard map ``D -> G(D)`` (Anderson 1965, J. ACM 12:547;
    Walker & Ni 2011, SIAM J. Numer. Anal. 49:1715), depth ``m`` (``m = 0``: plain Picard)."""

    def __init__(self, m: int, comm: Any | None = None) -> None:
        self.m, self.X, self.F, self.comm = m, [], [], comm

    def update(self, x: Array, g: Array) -> Array:
        f = (g - x).ravel()
        self.X.append(g.ravel().copy())
        self.F.append(f.copy())
        if self.m == 0 or len(self.F) < 2:
            return g
        self.X, self.F = self.X[-(self.m + 1) :], self.F[-(self.m + 1) :]
        dF = np.diff(np.array(self.F), axis=0).T
        dG = np.diff(np.array(self.X), axis=0).T
        if self.comm is not None:  # the least-squares problem over all elements of all ranks
            dF, f = _par.gather_rows(dF, self.comm), _par.gather_rows(f, self.comm)
        gamma, *_ = np.linalg.lstsq(dF, f, rcond=None)
        return (g.ravel() - dG @ gamma).reshape(g.shape)


# --------------------------------------------------------------------------------- the driver
class SqueezeFE:
    """State and one-step logic of a Lagrangian squeeze run (used by :func:`simulate`)."""

    def __init__(self, cm: CylinderMesh, vm, *, bc: str, closure: str, orientation: Callable,
                 solver: str, graddiv: float, friction: float, nl_tol: float,
                 max_nonlinear: int, picard_steps: int, min_jacobian: float,
                 eta_ref: float, linear_tol: float, nonlinear: str = "auto",
                 factor: str = "auto") -> None:  # fmt: skip
        from ngsolve import L2, GridFunction

        self.cm, self.mesh, self.vm, self.bc = cm, cm.mesh, vm, bc
        self.comm = cm.comm  # mpi4py communicator of a distributed mesh, else None
        self.closure, self.orient = closure, orientation
        self.S = StokesSolver(cm, bc=bc, eta_ref=eta_ref, graddiv=graddiv, friction=friction,
                              solver=solver, tol=linear_tol, factor=factor)  # fmt: skip
        self.disp = GridFunction(self.S.V)
        self.gL = GridFunction(L2(self.mesh, order=0, dim=9))
        self.gA = GridFunction(L2(self.mesh, order=0, dim=9))
        self.geta = GridFunction(L2(self.mesh, order=0))
        self.ne, self.nv = self.mesh.ne, self.mesh.nv  # rank-local under MPI
        self.ne_global = int(_par.total(self.ne, self.comm))
        self.warm = False
        self.nonlinear = isinstance(vm, IISO) or isinstance(vm.eta, ShearThinning)
        self.nl_tol, self.max_nonlinear, self.picard_steps = nl_tol, max_nonlinear, picard_steps
        self.newton_switch = 1e-2
        self.newton = nonlinear in ("auto", "newton") and self.S.solver == "direct"
        self.anderson_depth = 0 if nonlinear == "picard" else 5
        self.min_jacobian = min_jacobian
        self.xyz0 = np.array([v.point for v in self.mesh.vertices]).reshape(-1, 3)
        self.eta_ref = eta_ref
        self._curve_side()
        self.mesh.SetDeformation(self.disp)

    def _curve_side(self) -> None:
        """Initial displacement that puts the P2 nodes of the lateral surface on the cylinder.

        The straight-sided mesh is inscribed in the circle; moving the side dofs by the radial
        projection ``x (r0/r - 1)`` gives an isoparametric P2 geometry (error ``O(h^3)`` instead
        of ``O(h^2)`` in the radius, so the volume and the plate area are right to ~1e-5 on coarse
        meshes). The displacement is measured from this curved reference.

        The rim vertices already lie on the circle, so only the edge (midside) dofs move: the
        projection uses the dual (interpolating) basis (``Set(..., dual=True)``: vertex dofs are
        point values, edge dofs moments), and the vertex dofs are then set to exactly zero. A
        plain ``Set`` is a local L2 fit that moves the rim vertices by up to ~0.01 mm (maxh 10),
        which a jittered mesh showed as an initial ``a/b - 1 ~ 1e-5``.
        """
        from ngsolve import CF, sqrt, x, y

        r0 = self.cm.r0
        rr = sqrt(x * x + y * y)
        self.disp.Set(CF((x * (r0 / rr - 1.0), y * (r0 / rr - 1.0), 0.0)),
                      definedon=self.mesh.Boundaries("side"), dual=True)  # fmt: skip
        d = self.disp.vec.FV().NumPy()
        n1 = len(d) // 3  # vertex dofs come first in each component
        for c in range(3):
            d[c * n1 : c * n1 + self.nv] = 0.0
        self.disp0 = d.copy()

    # ---------------------------------------------------------------- per-element quantities
    def element_L(self) -> Array:
        """Element-mean velocity gradient ``L_ij = du_i/dx_j`` (current configuration), (ne,3,3)."""
        from ngsolve import Grad

        self.gL.Set(Grad(self.S.up.components[0]).Reshape((9,)), bonus_intorder=2)
        return self.gL.vec.FV().NumPy().reshape(self.ne, 3, 3).copy()

    def viscosity(self, A: Array, D: Array | None, *, tangent: bool = False) -> Array:
        """Mandel 6x6 secant (or tangent) viscosity per element, Pa s.

        Evaluated in chunks of :data:`VISCOSITY_CHUNK` elements: the closure's fourth-order
        temporaries (~3 kB per element) would otherwise add ~0.2 GB on 70k elements, on top of
        the factorization that sets the memory peak of large runs. Pointwise, so chunking does
        not change the result."""
        out = np.empty((len(A), 6, 6))
        for i in range(0, len(A), VISCOSITY_CHUNK):
            s = slice(i, i + VISCOSITY_CHUNK)
            out[s] = self._viscosity(A[s], None if D is None else D[s], tangent)
        return out

    def _viscosity(self, A: Array, D: Array | None, tangent: bool) -> Array:
        AA = _closure(A, self.closure, validate=False)
        if tangent:
            T = self.vm.tangent(D, AA)
            T = 0.5 * (T + np.swapaxes(T, -1, -2))  # minor symmetry in (k, l)
        else:
            T = self.vm.viscosity_tensor(AA, D) if self.nonlinear else self.vm.viscosity_tensor(AA)
        # Newtonian returns one tensor for all elements: broadcast it to the batch.
        return np.broadcast_to(to_mandel4(T), (len(A), 6, 6))

    # ------------------------------------------------------------------------------- solving
    def solve(self, A: Array, w: float, D_guess: Array, step: int) -> tuple[int, Array, float]:
        """Velocity and pressure for plate speed ``w``; returns (solves, element D, seconds)."""
        t0 = time.perf_counter()
        if w == 0.0:
            self.S.up.vec[:] = 0.0
            self.S.set_viscosity(self.viscosity(A, D_guess))
            return 0, np.zeros((self.ne, 3, 3)), 0.0
        self.S.set_viscosity(self.viscosity(A, D_guess))
        try:
            if not self.nonlinear:
                self.S.solve(w)
                L = self.element_L()
                return 1, 0.5 * (L + np.swapaxes(L, 1, 2)), time.perf_counter() - t0
            return self._nonlinear(A, w, D_guess, step, t0)
        except SolverError as e:
            raise NonFiniteError(step, f"linear solver: {e}") from e

    def _nonlinear(self, A: Array, w: float, D: Array, step: int, t0: float):
        self.S.set_plate_velocity(w)
        u = self.S.up.components[0].vec
        hist: list[float] = []
        newton_ok = self.newton
        aa = _Anderson(self.anderson_depth, self.comm)
        for k in range(self.max_nonlinear):
            r = self.S.residual()  # secant viscosity at the current D
            newton = newton_ok and (
                (self.warm and k >= 1) or (k >= self.picard_steps and hist[-1] < self.newton_switch)
            )
            if newton:
                self.S.set_viscosity(self.viscosity(A, D, tangent=True))
            u_old = u.FV().NumPy().copy()
            self.S.correct(r)
            L = self.element_L()
            G = 0.5 * (L + np.swapaxes(L, 1, 2))
            change = self._relative_change(G, D)
            if newton and k > 0 and change > hist[-1]:
                # Newton made it worse (IISO is not strongly elliptic, DESIGN.md section 5): undo,
                # continue with accelerated Picard for this step
                newton_ok = self.newton = False  # for the rest of the run
                u.FV().NumPy()[:] = u_old
                self.S.set_viscosity(self.viscosity(A, D))
                hist.append(hist[-1])
                continue
            hist.append(change)
            if not np.isfinite(change):
                raise NonFiniteError(step, "non-finite velocity in the nonlinear iteration")
            if change < self.nl_tol:
                self.last_history = hist
                self.warm = newton_ok  # good guess next step: Newton from the second solve
                self.S.set_viscosity(self.viscosity(A, G))
                return k + 1, G, time.perf_counter() - t0
            D = G if newton else aa.update(D, G)
            self.S.set_viscosity(self.viscosity(A, D))
        self.last_history = hist
        raise NonlinearSolveError(
            step,
            f"nonlinear iteration not converged in {self.max_nonlinear} solves "
            f"(last relative changes of D: {', '.join(f'{h:.2e}' for h in hist[-8:])}; "
            f"tol {self.nl_tol})",
        )

    def _relative_change(self, G: Array, D: Array) -> float:
        """``|G - D| / |G|`` (Frobenius norms over all elements, all ranks under MPI)."""
        if self.comm is None:
            return float(np.linalg.norm(G - D) / max(np.linalg.norm(G), 1e-300))
        sq = _par.total([np.sum((G - D) ** 2), np.sum(G**2)], self.comm)
        return float(np.sqrt(sq[0]) / max(np.sqrt(sq[1]), 1e-300))

    def top_force(self) -> float:
        """Compression force on the top plate (N), from the discrete reaction (virtual work)."""
        from ngsolve import CF, GridFunction, InnerProduct, Integrate, div

        if not hasattr(self, "_lift"):
            self._lift = GridFunction(self.S.V)
            self._lift.Set(CF((0, 0, 1)), definedon=self.mesh.Boundaries("top"))
            lv = self._lift.vec.FV().NumPy()
            lv[~self.S._dirichlet_mask()] = 0.0
        from .stokes import mandel_strain

        u, p = self.S.up.components
        Vm = self.S._viscosity_cf()
        wv = self._lift
        f = InnerProduct(Vm * mandel_strain(u), mandel_strain(wv)) + (
            self.S.gamma * div(u) - p
        ) * div(wv)
        return -float(Integrate(f, self.mesh)) * PA_MM2_TO_N

    # ---------------------------------------------------------------------------- geometry
    def vertex_positions(self, idx: NDArray[np.int64]) -> Array:
        """Current coordinates of vertices ``idx`` (vertex dofs come first in each component)."""
        d = self.disp.vec.FV().NumPy()
        n1 = len(d) // 3
        return self.xyz0[idx] + np.column_stack([d[c * n1 + idx] for c in range(3)])

    def ring_names(self) -> list[str]:
        """Labels of the lateral rings (``"top"``, ``"mid"``, ``"bottom"``) of this mesh."""
        return list(self.cm.rings if self.comm is None else self.cm.ring_heights)

    def ring_positions(self, name: str) -> Array:
        """Current coordinates (k, 3) of the rim vertices of ring ``name``, ordered by their angle
        in the reference configuration (:attr:`CylinderMesh.rings`).

        Under MPI the rim vertices are found by reference coordinates (``r = r0`` at the ring's
        height), gathered from all ranks, and the copies of vertices shared by ranks dropped.
        """
        if self.comm is None:
            return self.vertex_positions(self.cm.rings[name])
        idx = _par.rim_vertices(self.xyz0, self.cm.r0, self.cm.ring_heights[name])
        rows = _par.gather_rows(np.hstack([self.xyz0[idx], self.vertex_positions(idx)])
                                .reshape(-1, 6), self.comm)  # fmt: skip
        rows = rows[_par.unique_points(rows[:, :3], tol=1e-9 * self.cm.r0)]
        return rows[np.argsort(np.arctan2(rows[:, 1], rows[:, 0])), 3:]

    def volume(self) -> float:
        """Volume of the (full) sample, mm^3."""
        from ngsolve import CF, Integrate

        v = float(Integrate(CF(1.0), self.mesh, order=4))
        return 2.0 * v if self.cm.symmetric else v

    def element_volumes(self) -> Array:
        from ngsolve import CF, Integrate

        return np.asarray(Integrate(CF(1.0), self.mesh, element_wise=True, order=4))

    def check_mesh(self, step: int) -> float:
        """Minimum of ``det(dx/dX)`` over the quadrature points (reference mesh); raises
        :class:`MeshDistortionError` below ``min_jacobian`` (inverted elements have ``< 0``)."""
        from ngsolve import Det, Grad, Id, IfPos, Integrate

        self.mesh.UnsetDeformation()
        try:
            J = Det(Id(3) + Grad(self.disp))
            bad = np.asarray(
                Integrate(IfPos(self.min_jacobian - J, 1.0, 0.0), self.mesh, element_wise=True,
                          order=4)  # fmt: skip
            )
            jmean = np.asarray(Integrate(J, self.mesh, element_wise=True, order=4))
            vol0 = np.asarray(Integrate(1.0, self.mesh, element_wise=True, order=4))
        finally:
            self.mesh.SetDeformation(self.disp)
        ratio = jmean / vol0
        # under MPI every rank raises the same error, naming the worst element of the first
        # rank that has a bad one (its local element number, prefixed by the rank)
        nbad = int(np.count_nonzero(bad > 0))
        ntot = int(_par.total(nbad, self.comm))
        msg = None
        if nbad or not np.all(np.isfinite(ratio)):
            e = int(np.argmax(bad)) if nbad else int(np.argmin(ratio))
            msg = f"element {e}, mean det {ratio[e]:.3g}"
        where = _par.first_error(msg, self.comm)
        if where is not None:
            raise MeshDistortionError(
                step,
                f"{ntot} element(s) inverted or distorted: Jacobian determinant below "
                f"{self.min_jacobian} ({where}); reduce the step or the compression",
            )
        return float(_par.minimum(np.min(ratio) if len(ratio) else None, self.comm))

    def set_plates(self, delta: float) -> None:
        """Set the displacement's Dirichlet dofs to the exact plate motion (top: ``-delta``)."""
        from ngsolve import CF, GridFunction

        g = GridFunction(self.S.V)
        dz = delta / 2.0 if self.cm.symmetric else delta
        g.Set(CF((0.0, 0.0, -dz)), definedon=self.mesh.Boundaries("top"))
        mask = self.S._dirichlet_mask()
        self.disp.vec.FV().NumPy()[mask] = self.disp0[mask] + g.vec.FV().NumPy()[mask]


# ------------------------------------------------------------------------------- the driver
def _model(model, eta, beta):
    if isinstance(model, str):
        return get_model(model, eta=DEFAULT_ETA if eta is None else eta,
                         beta=99.0 if beta is None else beta)  # fmt: skip
    return model


def _stats(A: Array, vol: Array, comm: Any | None = None) -> tuple[Array, Array, Array]:
    """Volume mean, elementwise min and max of the element orientations (over all ranks)."""
    s = _par.total(np.append(np.einsum("e,eij->ij", vol, A).ravel(), vol.sum()), comm)
    some = len(A) > 0
    amin = _par.minimum(A.min(axis=0) if some else None, comm)
    amax = _par.maximum(A.max(axis=0) if some else None, comm)
    return s[:9].reshape(3, 3) / s[9], amin, amax


def _fit(xy: Array) -> tuple[Array, float]:
    f = _out.fit_ellipse(xy)
    ab, ang = f["semi_axes"], f["angle"]
    if abs(ab[0] - ab[1]) <= 1e-9 * ab[0]:
        ang = float("nan")
    return ab, ang


def simulate(
    A0: ArrayLike,
    model: Any = "tensorial",
    *,
    beta: float | None = None,
    compression: float = 0.5,
    eta: Any = None,
    xi: float = 1.0,
    Ci: float = 0.01,
    closure: str = "IBOF",
    h0: float = 6.0,
    r0: float = 30.0,
    bc: str = "slip",
    maxh: float | None = None,
    layers: int | None = None,
    symmetric: bool = True,
    mesh_kind: str = "layered",
    n_steps: int | None = None,
    plate_speed: float = 1.0,
    ramp: float = 0.1,
    orientation_model: str | None = "folgar_tucker",
    orientation_step: Callable | None = None,
    solver: str = "auto",
    factor: str = "auto",
    graddiv: float = 100.0,
    friction: float = 1e-6,
    nl_tol: float | None = None,
    max_nonlinear: int = 30,
    picard_steps: int = 2,
    nonlinear: str = "auto",
    linear_tol: float = 1e-10,
    min_jacobian: float = 0.05,
    out: str | Path | None = None,
    resume: bool = False,
    vtk_every: int | None = None,
    progress: bool = True,
    mesh: CylinderMesh | None = None,
    fe_factory: Callable[..., SqueezeFE] | None = None,
    D_init: Array | Callable[[SqueezeFE, Array], Array] | None = None,
    integrator: str = "ab2",
) -> FEResult:
    """Finite-element squeeze flow of the paper's cylinder (Section 4.2); see the module docstring.

    Parameters as :func:`fiberflow.analytic.lubricated.squeeze` (``A0`` in the global frame,
    ``model`` a name with ``eta`` (Pa s, default 1e5) and ``beta`` (default 99) or a model object,
    ``compression`` the final ``1 - h/h0``, Folgar-Tucker ``xi``, ``Ci``, ``closure``, ``h0``,
    ``r0`` in mm), plus:

    bc: ``"slip"`` (lubricated) or ``"noslip"``.
    maxh, layers, symmetric, mesh_kind: the mesh (:func:`fiberflow.fem.mesh.cylinder_mesh`;
        default ``maxh`` 6 mm for slip (the exact solution is homogeneous, any mesh reproduces it)
        and 3 mm for no-slip, with 4 element layers through the full thickness; see the mesh
        study in the report for finer meshes).
    n_steps: steps, uniform in compression (default: 0.5 % compression per step for slip, 1 %
        for no-slip; the update is second order).
    plate_speed, ramp: final plate speed (mm/s) reached by a smooth step over the first ``ramp``
        fraction of the run (``ramp=0``: constant speed, as the analytical solution).
    orientation_model: a name of :data:`fiberflow.orientation.MODELS`; ``orientation_step`` a
        replacement for :func:`fiberflow.orientation.step` (same signature).
    solver: ``"direct"``, ``"iterative"`` or ``"auto"``; factor (the iterative solver's
        velocity factorization: ``"pardiso"``, ``"sparsecholesky"`` or ``"auto"``), graddiv,
        friction, linear_tol: see :class:`fiberflow.fem.stokes.StokesSolver`.
    nl_tol, max_nonlinear, picard_steps, nonlinear: the nonlinear iteration, to a relative change
        of the element rates ``D`` below ``nl_tol`` (default 1e-6 slip, 1e-4 no-slip, where the
        iteration converges only linearly). ``nonlinear="auto"``/``"newton"``:
        ``picard_steps`` Picard solves, Newton with the model tangent once the change is below
        1e-2 (from the second solve on later steps), falling back to Anderson-accelerated Picard
        for the rest of the step when a Newton solve does not reduce the change (IISO with no-slip
        plates is not strongly elliptic); ``"anderson"``: Anderson-accelerated Picard only;
        ``"picard"``: plain Picard.
    min_jacobian: smallest admissible ``det(dx/dX)`` at a quadrature point.
    out: output folder (``results.json``, ``checkpoint.npz``, ``vtk/squeeze.pvd``); ``resume``
        continues from its checkpoint (and starts afresh when the folder has none; the result's
        ``info["resumed_at_step"]`` says which). ``vtk_every``: VTU output interval in steps. Under
        ``mpirun -np 3`` (:mod:`fiberflow.fem.parallel`) rank 0 writes ``results.json``, the
        VTU series has one piece per rank with elements, and the checkpoints are per rank
        (``checkpoint-rank<r>of3.npz``).
    progress: show a rich progress bar.

    Hooks for studying the numerics (:mod:`fiberflow.fem.artifacts`); the defaults are the
    consistent code path and none of them is a recommended setting:

    mesh: a prebuilt :class:`~fiberflow.fem.mesh.CylinderMesh` (e.g. jittered) used instead of
        :func:`~fiberflow.fem.mesh.cylinder_mesh`; its ``h0``, ``r0`` and ``symmetric`` must match
        the arguments, ``maxh``/``layers``/``mesh_kind`` are then ignored. The run deforms it.
    fe_factory: a callable with the constructor signature of :class:`SqueezeFE` (e.g. a
        subclass, or a ``functools.partial`` of one) used instead of :class:`SqueezeFE`.
    D_init: the initial element rates ``D`` (1/s; an ``(ne, 3, 3)`` array, or a callable
        ``f(fe, A) -> (ne, 3, 3)`` evaluated once the solver is built, ``A`` the element
        orientations): the starting guess of the first nonlinear solve (and, for a lagged
        viscosity, its seed) instead of the equibiaxial ``diag(1/2, 1/2, -1)``.
    integrator: ``"ab2"`` (second-order Adams-Bashforth, midpoint start; default) or
        ``"euler"`` (forward Euler, one solve per step, first order).
    """
    if integrator not in _INTEGRATORS:
        raise ValueError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}")
    vm = _model(model, eta, beta)
    A0 = check_orientation(np.asarray(A0, dtype=float), name="A0")
    if A0.shape != (3, 3):
        raise ValueError(f"A0 must be one (3, 3) orientation tensor, got shape {A0.shape}")
    c_end = float(compression)
    if not 0.0 < c_end < 1.0:
        raise ValueError(f"compression must lie in (0, 1), got {compression!r}")
    if symmetric and (abs(A0[0, 2]) > 1e-12 or abs(A0[1, 2]) > 1e-12):
        raise ValueError("symmetric=True needs e3 principal in A0 (A13 = A23 = 0)")
    if maxh is None:
        maxh = 6.0 if bc == "slip" else 3.0
    if n_steps is None:
        n_steps = max(1, math.ceil(c_end / (0.005 if bc == "slip" else 0.01)))
    if nl_tol is None:
        nl_tol = 1e-6 if bc == "slip" else 1e-4
    if not 0.0 <= ramp < 1.0:
        raise ValueError(f"ramp must lie in [0, 1), got {ramp!r}")
    key = closure_name(closure)
    params = {"xi": xi, "Ci": Ci}
    step_fn = orientation_step or _orientation.step
    comm = _par.world()

    def advance(A: Array, L: Array, dt: float) -> Array:
        if orientation_model in (None, "none"):
            return A
        kw = dict(params)
        if comm is not None and step_fn is _orientation.step:  # the serial run's substeps
            rates = np.sqrt(np.einsum("eij,eij->e", L, L))
            kw["rate"] = float(_par.maximum(rates.max() if len(rates) else None, comm))
        return np.asarray(step_fn(A, L, dt, orientation_model, key, **kw), dtype=float)

    eta_ref = float(vm.eta) if not isinstance(vm.eta, ShearThinning) else float(
        np.asarray(vm.eta_at(np.diag([0.5, 0.5, -1.0]) * plate_speed / h0))
    )
    t_setup = time.perf_counter()
    _par.check_size(comm)
    if mesh is None:
        cm = cylinder_mesh(h0, r0, maxh, layers=layers, symmetric=symmetric, kind=mesh_kind,
                           comm=comm)  # fmt: skip
    else:
        if comm is not None and mesh.comm is None:
            raise ValueError(
                "under MPI, mesh= must be a distributed CylinderMesh "
                "(cylinder_mesh(..., comm=...)); leave it out to let simulate build it"
            )
        cm = mesh
        if (cm.h0, cm.r0, cm.symmetric) != (h0, r0, symmetric):
            raise ValueError(
                f"mesh is for h0={cm.h0}, r0={cm.r0}, symmetric={cm.symmetric}; the run asks "
                f"for h0={h0}, r0={r0}, symmetric={symmetric}"
            )
        maxh, mesh_kind = cm.maxh, cm.kind
    fe = (fe_factory or SqueezeFE)(cm, vm, bc=bc, closure=key, orientation=advance, solver=solver,
                   graddiv=graddiv, friction=friction, nl_tol=nl_tol,
                   max_nonlinear=max_nonlinear, picard_steps=picard_steps,
                   min_jacobian=min_jacobian, eta_ref=eta_ref, linear_tol=linear_tol,
                   nonlinear=nonlinear, factor=factor)  # fmt: skip
    delta_end = c_end * h0
    T = _total_time(plate_speed, delta_end, ramp)
    motion = PlateMotion(plate_speed, ramp * T)
    c_grid = np.linspace(0.0, c_end, n_steps + 1)
    t_grid = np.array([motion.time_at(c * h0) for c in c_grid])
    meta = {
        "A0": A0, "model": type(vm).__name__, "eta": str(vm.eta), "beta": getattr(vm, "beta", None),
        "xi": xi, "Ci": Ci, "closure": key, "h0": h0, "r0": r0, "bc": bc, "maxh": maxh,
        "layers": cm.layers, "symmetric": symmetric, "mesh_kind": mesh_kind, "n_steps": n_steps,
        "compression": c_end, "plate_speed": plate_speed, "ramp": ramp, "solver": fe.S.solver,
        "ndof": fe.S.ndof, "ne": fe.ne_global, "graddiv": graddiv, "friction": friction,
        "orientation_model": orientation_model, "integrator": integrator,
    }  # fmt: skip
    if comm is not None:
        meta["mpi_ranks"] = comm.size
    run = _Run(fe, meta, c_grid, t_grid, motion, A0, out, vtk_every, progress, integrator)
    if D_init is not None:
        run.set_D_guess(D_init(fe, run.A) if callable(D_init) else D_init)
    if resume and out is not None and _resume_found(run.ckpt_path, comm):
        run.load()
    run.info["setup_seconds"] = time.perf_counter() - t_setup
    return run.execute()


def checkpoint_name(comm: Any | None) -> str:
    """``checkpoint.npz``; under MPI one file per rank, ``checkpoint-rank<r>of<n>.npz``."""
    if comm is None:
        return "checkpoint.npz"
    return f"checkpoint-rank{comm.rank}of{comm.size}.npz"


def _resume_found(path: Path, comm: Any | None) -> bool:
    """Whether ``path`` (this rank's checkpoint) exists; under MPI every rank must have its own,
    and checkpoints of another number of ranks (or of a serial run) are refused."""
    if comm is None:
        if not path.exists() and any(path.parent.glob("checkpoint-rank*.npz")):
            raise ValueError(
                f"cannot resume in {path.parent}: it holds the per-rank checkpoints of an MPI "
                "run; resume it with mpirun and the same number of ranks"
            )
        return path.exists()
    have = comm.allgather(path.exists())
    if all(have):
        return True
    others = sorted(p.name for p in path.parent.glob("checkpoint*.npz"))
    if any(have) or others:
        raise ValueError(
            f"cannot resume in {path.parent}: the checkpoint files there ({', '.join(others)}) "
            f"are not one per rank of this {comm.size}-rank run; resume with the number of "
            "ranks (or serially) as the run that wrote them"
        )
    return False


class _Run:
    """Time loop, histories, files (results.json, checkpoint.npz, VTU series)."""

    def __init__(self, fe: SqueezeFE, meta, c_grid, t_grid, motion, A0, out, vtk_every, progress,
                 integrator: str = "ab2"):  # fmt: skip
        self.integrator = integrator
        self.fe, self.meta, self.c, self.t, self.motion = fe, meta, c_grid, t_grid, motion
        self.n_steps = len(c_grid) - 1
        self.A = np.broadcast_to(A0, (fe.ne, 3, 3)).copy()
        self.k = 0
        self.u_prev = None  # velocity dofs of the last solve (previous step)
        self.L_prev = None
        self.dt_prev = None
        self.D_guess = np.broadcast_to(np.diag([0.5, 0.5, -1.0]), (fe.ne, 3, 3)).copy()
        self.hist: dict[str, list] = {k: [] for k in _HISTORY_KEYS}
        self.outlines: dict[str, list] = {"mid": [], "top": []}
        self.info: dict[str, Any] = {"meta": meta}
        self.out = Path(out) if out is not None else None
        self.comm = fe.comm
        self.root = _par.is_root(self.comm)  # writes results.json and shows the progress bar
        name = checkpoint_name(self.comm)
        self.ckpt_path = (self.out / name) if self.out else Path("/nonexistent")
        self.vtk_every = vtk_every or max(1, self.n_steps // 20)
        self.progress = progress and self.root
        self.vtk = None
        self.speed_floor = 1e-3 * motion.speed

    def set_D_guess(self, D: ArrayLike) -> None:
        """Initial element rates (the ``D_init`` hook of :func:`simulate`), symmetrized."""
        D = np.asarray(D, dtype=float)
        if D.shape != (self.fe.ne, 3, 3):
            raise ValueError(f"D_init must have shape ({self.fe.ne}, 3, 3), got {D.shape}")
        if not np.all(np.isfinite(D)):
            raise ValueError("D_init contains NaN or Inf")
        self.D_guess = 0.5 * (D + np.swapaxes(D, 1, 2))

    # -------------------------------------------------------------------------- persistence
    def save(self) -> None:
        if self.out is None:
            return
        arrays = {"disp": self.fe.disp.vec.FV().NumPy().copy(), "A": self.A,
                  "D_guess": self.D_guess, "step": np.array(self.k)}  # fmt: skip
        if self.u_prev is not None:
            arrays.update(u_prev=self.u_prev, L_prev=self.L_prev, dt_prev=np.array(self.dt_prev))
        if self.comm is not None:  # this rank's piece: resume checks it is the same one
            arrays["xyz0"] = self.fe.xyz0
        for key, vals in self.hist.items():
            arrays["h_" + key] = np.array(vals, dtype=float)
        for key, ols in self.outlines.items():
            for i, o in enumerate(ols):
                arrays[f"o_{key}_{i}"] = o
        _out.save_checkpoint(self.ckpt_path, arrays, self.meta)
        self.write_results()

    def load(self) -> None:
        arrays, meta = _out.load_checkpoint(self.ckpt_path)
        mine = _out._jsonable(self.meta)
        diff = [k for k in mine if k in meta and meta[k] != mine[k] and k != "solver"]
        if diff:
            raise ValueError(f"checkpoint {self.ckpt_path} is for other parameters: {diff}")
        if self.comm is not None:
            self._check_piece(arrays)
        self.fe.disp.vec.FV().NumPy()[:] = arrays["disp"]
        self.A = arrays["A"].copy()
        self.D_guess = arrays["D_guess"].copy()
        self.k = int(arrays["step"])
        if "u_prev" in arrays:
            self.u_prev, self.L_prev = arrays["u_prev"], arrays["L_prev"]
            self.dt_prev = float(arrays["dt_prev"])
        n_rec = len(arrays["h_compression"])
        for key in self.hist:  # counters a checkpoint of an older version lacks: zero
            self.hist[key] = list(arrays.get("h_" + key, np.zeros(n_rec)))
        for key in self.outlines:
            n = len(self.hist["compression"])
            self.outlines[key] = [arrays[f"o_{key}_{i}"] for i in range(n)]
        self.info["resumed_at_step"] = self.k

    def _check_piece(self, arrays: dict[str, Array]) -> None:
        """Refuse (on every rank) a per-rank checkpoint of another mesh partition."""
        xyz = arrays.get("xyz0")
        same = (
            xyz is not None
            and xyz.shape == self.fe.xyz0.shape
            and np.array_equal(xyz, self.fe.xyz0)
        )
        msg = None if same else f"{self.ckpt_path} holds another piece of the mesh"
        msg = _par.first_error(msg, self.comm)
        if msg is not None:
            raise ValueError(
                f"cannot resume: {msg}; resume with the same number of MPI ranks "
                "and the same fiberflow/netgen versions, or start afresh"
            )

    def result(self) -> FEResult:
        h = {k: np.array(v, dtype=float) for k, v in self.hist.items()}
        for key in ("iterations", "linear_iterations", "factorizations"):
            h[key] = h[key].astype(int)
        return FEResult(**h, outline_mid=list(self.outlines["mid"]),
                        outline_top=list(self.outlines["top"]), info=self.info)  # fmt: skip

    def write_results(self) -> None:
        if self.out is None or not self.root:  # every rank holds the same histories
            return
        r = self.result()
        d = {k: getattr(r, k) for k in _HISTORY_KEYS}
        d["semi_axes_mid"], d["angle_mid"] = r.semi_axes, r.angle
        d["outline_mid"], d["outline_top"] = r.outline_mid, r.outline_top
        d["units"] = {"length": "mm", "time": "s", "force": "N", "stress": "Pa",
                      "angle": "rad", "volume": "mm^3"}  # fmt: skip
        d["info"] = self.info
        d["complete"] = self.k > self.n_steps  # False while running or after a failure
        _out.atomic_write_json(self.out / "results.json", d)

    def write_vtk(self, time_: float) -> None:
        if self.out is None:
            return
        if self.vtk is None:
            self.vtk = _out.VTKSeries(self.fe, self.out, "squeeze")
        self.vtk.write(self.A, time_)

    # ------------------------------------------------------------------------------- steps
    def record(self, w: float, w_s: float, its: int, D: Array) -> None:
        """Outputs of the state ``k`` (plate speed ``w``, solved at ``w_s``)."""
        fe, k = self.fe, self.k
        F_s = fe.top_force()
        F = F_s * (w / w_s)  # exact for stresses homogeneous of degree one in D
        vol = fe.element_volumes()
        mean, amin, amax = _stats(self.A, vol, fe.comm)
        if not (np.isfinite(F) and np.all(np.isfinite(mean))):
            raise NonFiniteError(k, f"non-finite force ({F}) or orientation")
        rings = fe.ring_names()
        mid = fe.ring_positions("mid" if "mid" in rings else "bottom")[:, :2]
        top = fe.ring_positions("top")[:, :2]
        mid, top = _out.order_by_angle(mid), _out.order_by_angle(top)
        ab, ang = _fit(mid)
        abt, angt = _fit(top)
        area_top = _out.polygon_moments(top)[0]
        h = fe.cm.h0 * (1.0 - self.c[k])
        eta0 = self.fe.eta_ref
        s33n = F_s / PA_MM2_TO_N / (area_top * eta0 * (w_s / h))
        AA = _closure(self.A, fe.closure, validate=False)
        beta = getattr(fe.vm, "beta", 0.0)
        fe.geta.vec.FV().NumPy()[:] = eta_iiso(D, AA, fe.vm.eta, beta)
        vals = dict(compression=self.c[k], height=h, time=self.t[k], semi_axes=ab, angle=ang,
                    A=mean, force=F, plate_speed=w, semi_axes_top=abt, angle_top=angt,
                    volume=_par.total(vol.sum(), fe.comm) * (2.0 if fe.cm.symmetric else 1.0),
                    A_min=amin,
                    A_max=amax, iterations=its, wall_time=0.0,
                    sigma33_normalized=s33n, linear_iterations=0, factorizations=0)  # fmt: skip
        for key, v in vals.items():
            self.hist[key].append(v)
        self.outlines["mid"].append(mid)
        self.outlines["top"].append(top)

    def solve_at(self, delta: float) -> tuple[float, float, int, Array, Array]:
        """Solve at plate displacement ``delta``; returns ``(w, w_s, solves, L/w_s, D)``.

        The solve runs at ``w_s = max(w, speed_floor)``: at ``t = 0`` the smooth step gives
        ``w = 0``, where the flow field per unit plate speed is still defined.
        """
        fe = self.fe
        w = self.motion.velocity(self.motion.time_at(delta))
        w_s = max(w, self.speed_floor)
        w_half = w_s / 2.0 if fe.cm.symmetric else w_s
        its, D, _ = fe.solve(self.A, w_half, self.D_guess, self.k)
        self.D_guess = D
        return w, w_s, its, fe.element_L() / w_s, D

    def advance(self) -> None:
        """From state ``k`` to ``k + 1``: solve at ``k``, record, update the nodes and ``A``.

        The update is written in the plate displacement ``delta`` instead of time:
        ``dx/d delta = u / w`` and ``dA/d delta = f(A, L / w)``, exact reparametrizations for
        rate-independent orientation models (Folgar-Tucker is homogeneous of degree one in ``L``)
        and, for viscosity laws homogeneous of degree one in ``D`` (constant ``eta``), independent
        of the speed history: the smooth-step ramp then costs no accuracy. Second-order
        Adams-Bashforth in ``delta``, started with the explicit midpoint rule.
        """
        fe, k = self.fe, self.k
        t0 = time.perf_counter()
        counts0 = (fe.S.linear_iterations, fe.S.factorizations)
        h0 = fe.cm.h0
        w, w_s, its, L, D = self.solve_at(self.c[k] * h0)
        u = fe.S.up.components[0].vec.FV().NumPy() / w_s
        self.record(w, w_s, its, D)
        if self.out is not None and (k % self.vtk_every == 0 or k == self.n_steps):
            self.write_vtk(self.t[k])
        if k == self.n_steps:
            self._count(t0, counts0)
            self.k = k + 1  # finished
            return
        dd = (self.c[k + 1] - self.c[k]) * h0
        d = fe.disp.vec.FV().NumPy()
        d0, A0 = d.copy(), self.A
        if self.integrator == "euler":  # forward Euler: the velocity of the step's start
            u_eff, L_eff = u, L
        elif self.u_prev is None:  # explicit midpoint start (one extra solve)
            d[:] = d0 + 0.5 * dd * u
            self.A = fe.orient(A0, L, 0.5 * dd)
            _, ws2, its2, L_eff, _ = self.solve_at((self.c[k] * h0) + 0.5 * dd)
            its += its2
            u_eff = fe.S.up.components[0].vec.FV().NumPy() / ws2
        else:
            r = dd / self.dt_prev
            u_eff = (1.0 + 0.5 * r) * u - 0.5 * r * self.u_prev
            L_eff = (1.0 + 0.5 * r) * L - 0.5 * r * self.L_prev
        d[:] = d0 + dd * u_eff
        fe.set_plates(self.c[k + 1] * h0)
        self.A = fe.orient(A0, L_eff, dd)
        finite = np.all(np.isfinite(d)) and np.all(np.isfinite(self.A))
        if not _par.all_ranks(finite, fe.comm):
            raise NonFiniteError(k + 1, "non-finite displacement or orientation after the update")
        fe.check_mesh(k + 1)
        self.u_prev, self.L_prev, self.dt_prev = u, L, dd
        self.hist["iterations"][-1] = its
        self._count(t0, counts0)
        self.k = k + 1

    def _count(self, t0: float, counts0: tuple[int, int]) -> None:
        """Wall time, Krylov iterations and factorizations of the step just recorded."""
        S = self.fe.S
        self.hist["wall_time"][-1] = time.perf_counter() - t0
        self.hist["linear_iterations"][-1] = S.linear_iterations - counts0[0]
        self.hist["factorizations"][-1] = S.factorizations - counts0[1]

    def execute(self) -> FEResult:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        cols = (TextColumn("[bold]squeeze {task.fields[tag]}"), BarColumn(),
                TextColumn("{task.completed}/{task.total} c={task.fields[c]:.4f} "
                           "F={task.fields[F]:.4g} N"), TimeElapsedColumn())  # fmt: skip
        tag = f"{self.meta['model']}/{self.meta['bc']}"
        t_start = time.perf_counter()
        if self.k == 0:
            self.save()  # the initial state is the first good state on disk
        with Progress(*cols, disable=not self.progress, transient=False) as bar:
            task = bar.add_task("", total=self.n_steps + 1, completed=self.k, tag=tag, c=0.0,
                                F=0.0)  # fmt: skip
            while self.k <= self.n_steps:
                try:
                    self.advance()
                except SimulationError as e:
                    e.checkpoint = self.ckpt_path if self.out else None
                    if self.out:
                        e.args = (f"{e.args[0]}; last good state in {self.ckpt_path}",)
                    raise
                bar.update(task, advance=1, c=self.hist["compression"][-1],
                           F=self.hist["force"][-1])  # fmt: skip
                self.save()
        self.info["run_seconds"] = time.perf_counter() - t_start
        self.info["volume_error"] = self.result().volume_error
        self.info["ndof"] = self.fe.S.ndof
        self.write_results()
        return self.result()
