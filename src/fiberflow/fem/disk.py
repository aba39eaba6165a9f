"""Lagrangian finite elements for the constant-gap center-gated disk fed by an isotropic inflow.

The benchmark the paper proposes in its Discussion ("Viscosity model verification cases", Section
6): the center-gated disk of Favaloro et al. (2018) with *constant gap height* and an *isotropic*
inflow, so that only the constitutive model can make the flow front anisotropic, unlike the
compression-molding-style disk of Section 5 whose anisotropy follows from the size of an imposed
perturbation (eqs. 23-25, Fig. 8, Appendix).

Formulation (Lagrangian, as the squeeze case of Section 4.2 and :mod:`fiberflow.fem.squeeze`).
The charge fills the annulus ``r_gate(t) <= r <= r_front(phi, t)`` between two plates a gap ``h``
apart. The mesh moves with the material. The inflow is the inner (gate) surface, a material
surface pushed radially outward like a cylindrical piston: ``u = U(t) w(x3) e_r``, ``u_phi = 0``,
``u3 = 0`` on the gate, so the gate stays circular and the only source of anisotropy is the
constitutive law. ``w = 1`` with slip walls (plug), ``w = 6 zeta (1 - zeta)``,
``zeta = x3 / h``, with no-slip walls (the fully developed Poiseuille profile, the only one that is
compatible with ``u = 0`` on the plates at the gate's corners; mean 1). The flow front is traction
free. Walls: ``u3 = 0`` (slip) or ``u = 0`` (no-slip). Quasi-static Stokes flow, no inertia
(paper eq. 4), ``sigma = -p I + tau``, ``tau = V[D]`` with the model's (secant) viscosity:

    int V_e[eps(u)] : eps(v) + gamma div(u) div(v) - p div(v) - q div(u) dx = 0

(Taylor-Hood P2/P1, Boffi 1997, SIAM J. Numer. Anal. 34:664; grad-div ``gamma = graddiv * eta``,
Olshanskii & Reusken 2004, Numer. Math. 98:741; the same weak form as
:mod:`fiberflow.fem.stokes`, which is written for the squeeze cylinder's boundaries).

Slip walls make the flow plane strain (``D33 = 0``, ``D13 = D23 = 0``, in-plane fields independent
of ``x3``), so ``dim=2`` solves the in-plane problem on the cross-section with the in-plane block
(11, 22, 12) of the Mandel viscosity (Mandel 1965); forces are per unit gap height times
``h``. No-slip walls need ``dim=3`` (layered prisms through the gap,
:mod:`fiberflow.fem.disk_mesh`).

Symmetry (why the answer is what it is). In plane strain the in-plane rate is traceless,
``D = a (e1 e1 - e2 e2) + b (e1 e2 + e2 e1)``, and a rotation by 90 degrees about ``e3`` maps
``(a, b) -> (-a, -b)``. Every viscous law with an odd stress ``tau(-D) = -tau(D)`` (Newtonian,
tensorial eq. 9, IISO eqs. 6-8, their shear-thinning forms) therefore responds identically to a
flow and to its 90-degree rotation, up to an in-plane isotropic stress the pressure absorbs: the
rotated solution solves the same problem. With a homogeneous, frozen orientation, a circular
charge and an isotropic inflow, the (unique) plane-strain solution is therefore invariant under
90-degree rotations: ``r_front(0) = r_front(pi/2)``, the fitted ellipse is a circle, and the
only possible anisotropy of the front is four-fold (``cos 4 phi``). A two-fold (elliptical) front
needs ``D33 != 0`` (no-slip walls: the gate corners and the front) or a reorientation that makes
``A`` inhomogeneous. :class:`DiskResult` therefore reports both the
two-fold measures (ratio along/across the fibers, ellipse axis ratio, ``cos 2 phi`` amplitude) and
the four-fold one (``cos 4 phi`` amplitude, ``r(pi/4) / r(0)``).

Time integration: nodes and orientation in the gate travel ``s`` (``dx/ds = u / U``,
``dA/ds = f(A, L / U)``: exact reparametrizations for rate-independent orientation models and, for
laws homogeneous of degree one in ``D``, independent of the speed history), second-order
Adams-Bashforth started by the explicit midpoint rule (Hairer, Norsett & Wanner, *Solving ODEs I*,
III.5; as :mod:`fiberflow.fem.squeeze`). The gate nodes are then set to their exact positions.
Orientation: one ``A`` per element, advanced by :func:`fiberflow.orientation.step` under the
element-mean velocity gradient. IISO / shear-thinning: Picard, then Newton with the model's tangent
at the element-mean ``D`` (DESIGN.md section 5).

Mesh distortion and remeshing. Incompressibility keeps ``det F = 1``; what degrades is the shape,
measured by the stretch ratio ``kappa = sigma_max / sigma_min`` of ``F = I + Grad(d)`` on the
reference mesh (:meth:`DiskFE.check_mesh`, :class:`MeshDistortionError` beyond ``max_stretch``,
default 12). Three mechanisms: (i) radial flow moves a ring at ``R`` to
``r = sqrt(R^2 + r_g^2 - r_g0^2)`` and flattens cells by ``kappa = (r / R)^2 <= (r_g / r_g0)^2``
(Newtonian, gate 4 -> 7 mm: 2.9); (ii) the strongly anisotropic tensorial flow (``beta = 99``)
forms shear layers tangent to the gate (near the inextensible limit, plugs along and across the
fibers slide past stagnant diagonal sectors; measured ``kappa`` 6.9 at 3 mm gate travel, 12 near
4 mm); (iii) with no-slip walls the material at the walls never moves, the accumulated wall shear
is about ``6 s / h`` and limits the gate travel ``s`` to about ``h / 2`` (``kappa`` 6.2 at
``s = 1`` mm, ``h = 2`` mm). This module stays purely Lagrangian, with no remeshing and no ALE
smoothing: the orientation needs no advection, the gate and the walls act on material nodes and
the front is a material line, which is the point of the benchmark (the paper's argument for a
Lagrangian frame). The price is the limited travel; ALE smoothing of interior nodes (boundary
nodes Lagrangian) would need an advection of ``A`` (element-constant, so a finite-volume or DG
upwind transfer) and would smear the sharp four-fold front features; remeshing would need the same
transfer plus a front-tracking mesher. The defaults (gate 4 mm, front 12 mm, gate travel 3 mm in
12 steps, a front travel of about 10 %) keep every model within the limit; for no-slip use about
1 mm. Because the accumulated shape change is small when the travel is, every record also holds
the instantaneous front speed ``u . e_r`` (``speed_ratio_along_across``, ``speed_c2``,
``speed_c4``): the rate at which each mode grows, free of mesh distortion.

Units: mm, s, Pa (``eta`` in Pa s); power in Pa mm^3/s, gate pressure ``P / Q`` in Pa, gate force
``p_gate 2 pi r_gate h`` in N.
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
from ..tensors import check_orientation, to_mandel4
from ..viscosity import IISO, ShearThinning, eta_iiso, get_model
from . import output as _out
from .disk_mesh import DiskMesh, disk_mesh
from .parallel import MPIError, world
from .squeeze import MeshDistortionError, NonFiniteError, NonlinearSolveError, SimulationError
from .stokes import mandel_strain

__all__ = [
    "DiskResult",
    "GateMotion",
    "DiskStokes",
    "MeshDistortionError",
    "NonlinearSolveError",
    "SimulationError",
    "front_measures",
    "simulate_disk",
    "unidirectional",
]

Array = NDArray[np.float64]
SQ2 = math.sqrt(2.0)
PA_MM2_TO_N = 1e-6
DEFAULT_ETA = 1.0e5
#: Mandel rows/columns of the in-plane components (11, 22, 12) of a 6x6 Mandel matrix.
PLANE = np.array([0, 1, 5])
#: mean of w^2 over the gap for the gate profiles (plug 1, Poiseuille 6 z (1 - z): 6/5)
PROFILE_M2 = {"plug": 1.0, "poiseuille": 1.2}


def unidirectional(angle: float = 0.0) -> Array:
    """``A = p p``, ``p = (cos angle, sin angle, 0)``: all fibers along one in-plane direction."""
    p = np.array([math.cos(angle), math.sin(angle), 0.0])
    return np.outer(p, p)


# ---------------------------------------------------------------------------------- inflow
@dataclass(frozen=True)
class GateMotion:
    """The gate travel ``s(t)`` (mm) and speed ``U = ds/dt`` (mm/s, mean over the gap).

    Either a constant ``speed`` or a constant flow rate ``flow_rate`` (mm^3/s). For the flow rate,
    the swept volume ``2 pi h int_0^s (r_g0 + m2 s') ds' = Q t`` (``m2 = mean(w^2)``) gives
    ``t(s) = 2 pi h (r_g0 s + m2 s^2 / 2) / Q`` and ``U(s) = Q / (2 pi h (r_g0 + m2 s))``.
    """

    r_gate0: float
    gap: float
    speed: float | None = None
    flow_rate: float | None = None
    m2: float = 1.0

    def __post_init__(self) -> None:
        if (self.speed is None) == (self.flow_rate is None):
            raise ValueError("give exactly one of gate_speed (mm/s) and flow_rate (mm^3/s)")
        val = self.speed if self.speed is not None else self.flow_rate
        if not (val is not None and math.isfinite(val) and val > 0):
            what = "gate_speed" if self.speed is not None else "flow_rate"
            raise ValueError(f"{what} must be positive and finite, got {val!r}")

    def velocity(self, s: float) -> float:
        if self.speed is not None:
            return float(self.speed)
        return float(self.flow_rate / (2 * math.pi * self.gap * (self.r_gate0 + self.m2 * s)))

    def time(self, s: float) -> float:
        if self.speed is not None:
            return float(s / self.speed)
        return float(2 * math.pi * self.gap * (self.r_gate0 * s + 0.5 * self.m2 * s * s)
                     / self.flow_rate)  # fmt: skip


# -------------------------------------------------------------------------------- Stokes
def limit_blas_threads(n: int = 1) -> bool:
    """Set the thread count of the OpenBLAS that NGSolve's UMFPACK uses (if loaded).

    On a shared, oversubscribed machine OpenBLAS's spinning threads made one UMFPACK factorization
    of 4k DOFs take 2.6 s instead of 0.06 s (measured here). Skipped when ``OPENBLAS_NUM_THREADS``
    is set. Returns whether a library was found.
    """
    import ctypes
    import os

    if os.environ.get("OPENBLAS_NUM_THREADS"):
        return False
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            libs = {ln.split()[-1] for ln in fh if "libopenblas" in ln and ln.split()[-1][0] == "/"}
    except OSError:
        return False
    for lib in libs:
        try:
            ctypes.CDLL(lib).openblas_set_num_threads(int(n))
        except (OSError, AttributeError):
            continue
    return bool(libs)


def mandel_strain_2d(u):
    """In-plane Mandel vector ``(e11, e22, sqrt2 e12)`` of ``eps(u)``."""
    from ngsolve import CF, Grad

    G = Grad(u)
    return CF((G[0, 0], G[1, 1], (G[0, 1] + G[1, 0]) / SQ2))


class DiskStokes:
    """Taylor-Hood Stokes on a :class:`DiskMesh` with the gate (and walls) as Dirichlet boundary.

    Same weak form as :class:`fiberflow.fem.stokes.StokesSolver` (see the module docstring), with a
    per-element Mandel viscosity (3x3 in-plane in 2D, 6x6 in 3D) and a direct (UMFPACK) solve; the
    gate fixes every rigid mode, so no friction term is needed with slip walls.
    """

    def __init__(self, dm: DiskMesh, *, walls: str, eta_ref: float, graddiv: float = 100.0,
                 profile: str = "plug") -> None:  # fmt: skip
        from ngsolve import H1, L2, GridFunction, VectorH1

        limit_blas_threads(1)
        self.dm, self.mesh, self.dim, self.walls = dm, dm.mesh, dm.dim, walls
        self.profile = profile
        self.gamma = float(graddiv) * float(eta_ref)
        if dm.dim == 2:
            self.V = VectorH1(self.mesh, order=2, dirichlet="gate")
        elif walls == "noslip":
            self.V = VectorH1(self.mesh, order=2, dirichlet="gate|top|bottom")
        else:
            self.V = VectorH1(self.mesh, order=2, dirichletx="gate", dirichlety="gate",
                              dirichletz="gate|top|bottom")  # fmt: skip
        self.Q = H1(self.mesh, order=1)
        self.X = self.V * self.Q
        self.nm = 3 if dm.dim == 2 else 6
        self.visc = GridFunction(L2(self.mesh, order=0, dim=self.nm * self.nm))
        self.up = GridFunction(self.X)
        self.lift = GridFunction(self.V)  # Dirichlet data (the gate velocity), zero elsewhere
        self.ndof = self.X.ndof
        fd = self.V.FreeDofs()
        self.dmask = ~np.array([fd[i] for i in range(len(fd))], dtype=bool)
        self._forms()

    def eps(self, u):
        return mandel_strain_2d(u) if self.dim == 2 else mandel_strain(u)

    def viscosity_cf(self):
        from ngsolve import CF

        n = self.nm
        return CF(tuple(self.visc[i] for i in range(n * n)), dims=(n, n))

    def _forms(self) -> None:
        from ngsolve import BilinearForm, InnerProduct, div, dx

        Vm = self.viscosity_cf()
        (u, p), (v, q) = self.X.TnT()
        form = (InnerProduct(Vm * self.eps(u), self.eps(v)) + self.gamma * div(u) * div(v)
                - p * div(v) - q * div(u)).Compile()  # fmt: skip
        self.a = BilinearForm(self.X, symmetric=False)
        self.a += form * dx

    def set_viscosity(self, Vm6: Array) -> None:
        """Per-element 6x6 Mandel viscosity (Pa s); the in-plane block is used in 2D."""
        Vm = Vm6[:, PLANE[:, None], PLANE[None, :]] if self.dim == 2 else Vm6
        self.visc.vec.FV().NumPy()[:] = np.ascontiguousarray(Vm).reshape(-1)

    def gate_cf(self, U: float):
        """``U w(x3) e_r`` in the current configuration (``w`` the gate profile)."""
        from ngsolve import CF, sqrt, x, y, z

        r = sqrt(x * x + y * y)
        if self.dim == 2:
            return CF((U * x / r, U * y / r))
        w = 1.0
        if self.profile == "poiseuille":
            zeta = z / self.dm.gap
            w = 6.0 * zeta * (1.0 - zeta)
        return CF((U * w * x / r, U * w * y / r, 0.0))

    def set_gate_velocity(self, U: float) -> None:
        """Dirichlet data: gate ``U w e_r``, walls at rest (one ``Set`` call, DESIGN.md 8)."""
        self.lift.vec[:] = 0.0
        self.lift.Set(self.gate_cf(U), definedon=self.mesh.Boundaries("gate"))
        lv = self.lift.vec.FV().NumPy()
        lv[~self.dmask] = 0.0
        vel = self.up.components[0].vec.FV().NumPy()
        vel[self.dmask] = lv[self.dmask]

    def residual(self):
        """``K x`` with the current viscosity, zero on the Dirichlet rows."""
        from ngsolve import TaskManager

        with TaskManager():
            self.a.Assemble()
            r = (self.a.mat * self.up.vec).Evaluate()
        r.FV().NumPy()[: self.V.ndof][self.dmask] = 0.0
        return r

    def correct(self, r, *, assemble: bool = False) -> None:
        """``x -= K^-1 r`` on the free dofs (UMFPACK); re-assemble ``K`` first if asked."""
        from ngsolve import TaskManager

        with TaskManager():
            if assemble:
                self.a.Assemble()
            inv = self.a.mat.Inverse(self.X.FreeDofs(), inverse="umfpack")
            dx_ = (inv * r).Evaluate()
        if not np.all(np.isfinite(dx_.FV().NumPy())):
            raise FloatingPointError("the linear solve produced non-finite values")
        self.up.vec.data -= dx_

    def gate_power_and_rate(self) -> tuple[float, float]:
        """Power the gate puts in (Pa mm^3/s) and flow rate (mm^3/s), full gap height.

        Power by virtual work with the discrete reaction: the residual tested with the lifting of
        the gate velocity, ``P = int sigma : grad(w) dx = int_gate (sigma n) . u ds`` (as the plate
        force of :mod:`fiberflow.fem.squeeze`). ``Q = -int_gate u . n ds``.
        """
        from ngsolve import InnerProduct, Integrate, div, specialcf

        u, p = self.up.components
        Vm = self.viscosity_cf()
        f = InnerProduct(Vm * self.eps(u), self.eps(self.lift)) + (self.gamma * div(u) - p) * div(
            self.lift
        )
        P = float(Integrate(f, self.mesh, order=4))
        n = specialcf.normal(self.dim)
        Q = -float(Integrate(InnerProduct(u, n), self.mesh, definedon=self.mesh.Boundaries("gate"),
                             order=4))  # fmt: skip
        h = self.dm.gap if self.dim == 2 else 1.0
        return P * h, Q * h


# --------------------------------------------------------------------------- front measures
def _periodic_interp(theta: Array, r: Array, at: Array) -> Array:
    """``r(at)`` from samples ``r(theta)`` of a closed curve (angles in any order)."""
    order = np.argsort(np.mod(theta, 2 * np.pi))
    t = np.mod(theta[order], 2 * np.pi)
    rr = r[order]
    t = np.concatenate([t[-1:] - 2 * np.pi, t, t[:1] + 2 * np.pi])
    rr = np.concatenate([rr[-1:], rr, rr[:1]])
    return np.interp(np.mod(at, 2 * np.pi), t, rr)


def front_measures(xy: Array, fiber_angle: float = 0.0, n: int = 720) -> dict[str, Any]:
    """Shape measures of a flow-front outline ``xy`` (k, 2), centered at the origin.

    ``ratio_along_across = r(theta_f) / r(theta_f + pi/2)`` (``theta_f`` the fiber angle, radii
    interpolated periodically in angle between the outline vertices); ``ratio_diagonal =
    r(theta_f + pi/4) / r(theta_f)``; the fitted ellipse (:func:`fiberflow.fem.output.fit_ellipse`)
    with ``axis_ratio = a / b >= 1`` and the major axis angle (NaN when ``a - b <= 1e-6 a``, a
    circle to the fit's precision); the Fourier amplitudes ``a2 / a0``
    (two-fold, elliptical) and ``a4 / a0`` (four-fold) of ``r(theta)`` resampled at ``n`` angles,
    with ``c2 / a0``, ``c4 / a0`` the cosine coefficients relative to the fiber direction (``c2 >
    0``: front longer along the fibers; ``c4 > 0``: longer along the fibers and across them than on
    the diagonals); ``r_mean``, ``r_min``, ``r_max``; and the enclosed area.
    """
    xy = np.asarray(xy, dtype=float)
    theta = np.arctan2(xy[:, 1], xy[:, 0])
    r = np.hypot(xy[:, 0], xy[:, 1])
    grid = fiber_angle + 2 * np.pi * np.arange(n) / n
    rg = _periodic_interp(theta, r, grid)
    f = np.fft.rfft(rg) / n
    a0 = f[0].real
    fit = _out.fit_ellipse(xy)
    ab = fit["semi_axes"]
    r0, r90, r45 = (float(_periodic_interp(theta, r, np.array([fiber_angle + d]))[0])
                    for d in (0.0, np.pi / 2, np.pi / 4))  # fmt: skip
    return {
        "r_along": r0,
        "r_across": r90,
        "r_diagonal": r45,
        "ratio_along_across": r0 / r90,
        "ratio_diagonal": r45 / r0,
        "ellipse_semi_axes": ab,
        "ellipse_axis_ratio": float(ab[0] / ab[1]),
        "ellipse_angle": float(fit["angle"]) if ab[0] - ab[1] > 1e-6 * ab[0] else math.nan,
        "a2": float(2 * abs(f[2]) / a0),
        "a4": float(2 * abs(f[4]) / a0),
        "c2": float(2 * f[2].real / a0),
        "c4": float(2 * f[4].real / a0),
        "r_mean": float(a0),
        "r_min": float(r.min()),
        "r_max": float(r.max()),
        "area": _out.polygon_moments(_out.order_by_angle(xy))[0],
    }


def _speed_measures(xy: Array, uv: Array, fiber_angle: float, n: int = 720) -> dict[str, float]:
    """Front speed ``u . e_r`` along/across the fibers and its ``cos 2phi``/``cos 4phi`` parts.

    The instantaneous counterpart of :func:`front_measures` (how fast each mode grows), free of
    accumulated mesh distortion.
    """
    theta = np.arctan2(xy[:, 1], xy[:, 0])
    ur = (uv[:, 0] * xy[:, 0] + uv[:, 1] * xy[:, 1]) / np.hypot(xy[:, 0], xy[:, 1])
    at = fiber_angle + np.array([0.0, np.pi / 2, np.pi / 4])
    v0, v90, v45 = _periodic_interp(theta, ur, at)
    f = np.fft.rfft(_periodic_interp(theta, ur, fiber_angle + 2 * np.pi * np.arange(n) / n)) / n
    return {"speed_ratio_along_across": float(v0 / v90), "speed_ratio_diagonal": float(v45 / v0),
            "speed_c2": float(2 * f[2].real / f[0].real),
            "speed_c4": float(2 * f[4].real / f[0].real)}  # fmt: skip


# ------------------------------------------------------------------------------- results
_SCALARS = ("travel", "time", "gate_speed", "gate_radius", "flow_rate", "gate_power",
            "gate_pressure", "gate_force", "volume", "ratio_along_across", "ratio_diagonal",
            "ellipse_axis_ratio", "ellipse_angle", "a2", "a4", "c2", "c4", "r_mean", "r_along",
            "r_across", "r_diagonal", "max_stretch", "iterations", "wall_time", "eta_min",
            "eta_max", "speed_ratio_along_across", "speed_ratio_diagonal", "speed_c2",
            "speed_c4")  # fmt: skip


@dataclass
class DiskResult:
    """History of a disk run (arrays indexed by the output step; see :func:`front_measures`).

    ``travel`` (mm, gate travel ``s``), ``time`` (s), ``gate_speed`` (mm/s), ``gate_radius`` (mm,
    mean current gate radius at mid-gap), ``flow_rate`` (mm^3/s), ``gate_power`` (Pa mm^3/s),
    ``gate_pressure`` (Pa, ``P / Q``), ``gate_force`` (N, ``p_gate 2 pi r_gate h``), ``volume``
    (mm^3), the front measures at mid-gap, ``max_stretch`` (largest cell stretch ratio against the
    reference mesh), ``iterations`` (linear solves per step), ``eta_min``/``eta_max`` (element
    viscosity for IISO, Pa s), ``A`` (n, 3, 3; volume mean), ``front`` (list of (k, 2) mid-gap
    outlines, vertices in reference-angle order), ``front_wall`` (3D: outlines at the bottom
    wall), ``info`` (parameters, timings).
    """

    hist: dict[str, Array]
    A: Array
    front: list[Array] = field(default_factory=list)
    front_wall: list[Array] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> Array:
        hist = self.__dict__.get("hist", {})
        if name in hist:
            return hist[name]
        raise AttributeError(name)

    @property
    def final(self) -> dict[str, float]:
        """The last recorded value of every scalar history."""
        return {k: float(v[-1]) for k, v in self.hist.items() if len(v)}

    @property
    def volume_error(self) -> float:
        v = self.hist["volume"]
        return float(np.max(np.abs(v / v[0] - 1.0))) if len(v) else math.nan

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {k: v for k, v in self.hist.items()}
        d.update(A=self.A, front=self.front, front_wall=self.front_wall, info=self.info,
                 final=self.final, volume_error=self.volume_error,
                 units={"length": "mm", "time": "s", "speed": "mm/s", "flow_rate": "mm^3/s",
                        "pressure": "Pa", "power": "Pa mm^3/s", "force": "N",
                        "viscosity": "Pa s", "angle": "rad"})  # fmt: skip
        return d


# -------------------------------------------------------------------------------- the driver
class DiskFE:
    """State and one-step logic of a Lagrangian disk run (used by :func:`simulate_disk`)."""

    def __init__(self, dm: DiskMesh, vm, *, walls: str, closure: str, orient: Callable,
                 graddiv: float, eta_ref: float, nl_tol: float, max_nonlinear: int,
                 picard_steps: int, max_stretch: float, min_jacobian: float,
                 coupling: str = "implicit") -> None:  # fmt: skip
        from ngsolve import L2, GridFunction

        self.coupling = coupling

        self.dm, self.mesh, self.vm, self.dim = dm, dm.mesh, vm, dm.dim
        self.closure, self.orient = closure, orient
        profile = "poiseuille" if (walls == "noslip" and dm.dim == 3) else "plug"
        self.profile = profile
        self.S = DiskStokes(dm, walls=walls, eta_ref=eta_ref, graddiv=graddiv, profile=profile)
        self.disp = GridFunction(self.S.V)
        self.gL = GridFunction(L2(self.mesh, order=0, dim=self.dim * self.dim))
        self.gA = GridFunction(L2(self.mesh, order=0, dim=9))
        self.geta = GridFunction(L2(self.mesh, order=0))
        self.ne = self.mesh.ne
        self.nonlinear = isinstance(vm, IISO) or isinstance(vm.eta, ShearThinning)
        self.nl_tol, self.max_nonlinear, self.picard_steps = nl_tol, max_nonlinear, picard_steps
        self.max_stretch, self.min_jacobian = max_stretch, min_jacobian
        pts = np.array([v.point for v in self.mesh.vertices], dtype=float)
        self.xyz0 = pts if pts.shape[1] == 3 else np.column_stack([pts, np.zeros(len(pts))])
        self.eta_ref = eta_ref
        self.mesh.SetDeformation(self.disp)

    # ------------------------------------------------------------------ element quantities
    def element_L(self) -> Array:
        """Element-mean velocity gradient (current configuration) as (ne, 3, 3)."""
        from ngsolve import Grad

        d = self.dim
        self.gL.Set(Grad(self.S.up.components[0]).Reshape((d * d,)), bonus_intorder=2)
        Ld = self.gL.vec.FV().NumPy().reshape(self.ne, d, d)
        L = np.zeros((self.ne, 3, 3))
        L[:, :d, :d] = Ld
        return L

    def viscosity(self, A: Array, D: Array | None, *, tangent: bool = False) -> Array:
        """Mandel 6x6 secant (or tangent) viscosity per element (Pa s)."""
        AA = _closure(A, self.closure, validate=False)
        if tangent:
            T = self.vm.tangent(D, AA)
            T = 0.5 * (T + np.swapaxes(T, -1, -2))
        elif self.nonlinear:
            T = self.vm.viscosity_tensor(AA, D)
        else:
            T = self.vm.viscosity_tensor(AA)
        return to_mandel4(np.broadcast_to(T, (self.ne, 3, 3, 3, 3)))

    def _isotropic(self) -> Array:
        """``2 eta_ref Idev`` per element: the first guess of a nonlinear law."""
        from ..viscosity import Newtonian

        T = Newtonian(eta=self.eta_ref).viscosity_tensor()
        return to_mandel4(np.broadcast_to(T, (self.ne, 3, 3, 3, 3)))

    # --------------------------------------------------------------------------- solving
    def solve(self, A: Array, U: float, D: Array | None, step: int) -> tuple[int, Array]:
        """Velocity and pressure for gate speed ``U``; returns (linear solves, element D)."""
        self.S.set_gate_velocity(U)
        try:
            if not self.nonlinear:
                self.S.set_viscosity(self.viscosity(A, None))
                self.S.correct(self.S.residual())
                return 1, self._D()
            extra = 0
            if D is None:  # first solve: isotropic guess
                self.S.set_viscosity(self._isotropic())
                self.S.correct(self.S.residual())
                D, extra = self._D(), 1
            if self.coupling == "explicit":  # viscosity lagged by one step (refs [27, 40])
                self.S.set_viscosity(self.viscosity(A, D))
                self.S.correct(self.S.residual())
                return 1 + extra, self._D()
            its, D = self._nonlinear(A, D, step)
            return its + extra, D
        except FloatingPointError as e:
            raise NonFiniteError(step, f"linear solver: {e}") from e

    def _D(self) -> Array:
        L = self.element_L()
        return 0.5 * (L + np.swapaxes(L, 1, 2))

    def _nonlinear(self, A: Array, D: Array, step: int) -> tuple[int, Array]:
        """Picard for ``picard_steps`` solves, then Newton (relative change of ``D``)."""
        hist: list[float] = []
        for k in range(self.max_nonlinear):
            self.S.set_viscosity(self.viscosity(A, D))
            r = self.S.residual()
            if k < self.picard_steps:
                self.S.correct(r)
            else:
                self.S.set_viscosity(self.viscosity(A, D, tangent=True))
                self.S.correct(r, assemble=True)
            D_new = self._D()
            change = float(np.linalg.norm(D_new - D) / max(np.linalg.norm(D_new), 1e-300))
            hist.append(change)
            D = D_new
            if not np.isfinite(change):
                raise NonFiniteError(step, "non-finite velocity in the nonlinear iteration")
            if change < self.nl_tol:
                self.S.set_viscosity(self.viscosity(A, D))
                return k + 1, D
            if k >= 4 and change > 10.0 * min(hist):
                break
        hint = ""
        if isinstance(self.vm, IISO):
            hint = (f"; IISO at beta = {self.vm.beta:g} may lack strong ellipticity here (its "
                    "plane-strain tangent is indefinite for beta > ~9, see the module "
                    "docstring): lower beta, or coupling = 'explicit' (lagged viscosity)")
        raise NonlinearSolveError(
            step, "nonlinear iteration not converged (relative change of D: "
            + ", ".join(f"{h:.2e}" for h in hist) + f"; tol {self.nl_tol}){hint}")  # fmt: skip

    # -------------------------------------------------------------------------- geometry
    def positions(self, idx: NDArray[np.int64]) -> Array:
        """Current coordinates (k, 3) of vertices ``idx`` (vertex dofs lead each component)."""
        d = self.disp.vec.FV().NumPy()
        n1 = len(d) // self.dim
        cur = self.xyz0[idx].copy()
        for c in range(self.dim):
            cur[:, c] += d[c * n1 + idx]
        return cur

    def velocities(self, idx: NDArray[np.int64]) -> Array:
        """Velocity (k, dim) at vertices ``idx`` from the current solution."""
        u = self.S.up.components[0].vec.FV().NumPy()
        n1 = len(u) // self.dim
        return np.column_stack([u[c * n1 + idx] for c in range(self.dim)])

    def set_gate(self, s: float) -> None:
        """Set the displacement's Dirichlet dofs to the exact gate travel ``s w(x3) e_R``."""
        from ngsolve import GridFunction

        g = GridFunction(self.S.V)
        self.mesh.UnsetDeformation()
        try:
            g.Set(self.S.gate_cf(s), definedon=self.mesh.Boundaries("gate"))
        finally:
            self.mesh.SetDeformation(self.disp)
        m = self.S.dmask
        self.disp.vec.FV().NumPy()[m] = g.vec.FV().NumPy()[m]

    def volume(self) -> float:
        from ngsolve import CF, Integrate

        v = float(Integrate(CF(1.0), self.mesh, order=4))
        return v * self.dm.gap if self.dim == 2 else v

    def element_volumes(self) -> Array:
        from ngsolve import CF, Integrate

        return np.asarray(Integrate(CF(1.0), self.mesh, element_wise=True, order=4))

    def check_mesh(self, step: int) -> float:
        """Largest cell stretch ratio against the reference mesh; raise if too distorted.

        With ``F = I + Grad(d)`` on the reference mesh, ``q = |F|^2 / (dim det(F)^(2/dim))`` and
        the stretch ratio ``kappa = q + sqrt(q^2 - 1)`` (exact in 2D, ``sigma_max / sigma_min``;
        an estimate in 3D). Raises :class:`MeshDistortionError` if ``det F < min_jacobian`` or
        ``kappa > max_stretch`` at a quadrature point.
        """
        from ngsolve import Det, Grad, Id, IfPos, InnerProduct, Integrate, sqrt

        d = self.dim
        self.mesh.UnsetDeformation()
        try:
            F = Id(d) + Grad(self.disp)
            J = Det(F)
            q = InnerProduct(F, F) / (d * IfPos(J, J, 1e-30) ** (2.0 / d))
            kap = q + sqrt(IfPos(q * q - 1.0, q * q - 1.0, 0.0))
            bad = IfPos(self.min_jacobian - J, 1.0, 0.0) + IfPos(kap - self.max_stretch, 1.0, 0.0)
            nbad = np.asarray(Integrate(bad, self.mesh, element_wise=True, order=4))
            vol0 = np.asarray(Integrate(1.0, self.mesh, element_wise=True, order=4))
            kmean = np.asarray(Integrate(kap, self.mesh, element_wise=True, order=4)) / vol0
        finally:
            self.mesh.SetDeformation(self.disp)
        if np.any(nbad > 0) or not np.all(np.isfinite(kmean)):
            e = int(np.argmax(nbad))
            raise MeshDistortionError(
                step, f"{int(np.count_nonzero(nbad > 0))} element(s) distorted beyond det F >= "
                f"{self.min_jacobian} or stretch ratio <= {self.max_stretch} (element {e}, mean "
                f"stretch {kmean[e]:.3g}); reduce gate_travel or start with a larger gate radius")
        return float(np.max(kmean))


def _model(model: Any, eta: Any, beta: float | None):
    if isinstance(model, str):
        return get_model(model, eta=DEFAULT_ETA if eta is None else eta,
                         beta=99.0 if beta is None else beta)  # fmt: skip
    return model


def _fiber_angle(A0: Array) -> float:
    """In-plane angle of the major principal direction of ``A0`` (0 if isotropic in-plane)."""
    w, V = np.linalg.eigh(A0[:2, :2])
    if abs(w[1] - w[0]) < 1e-12:
        return 0.0
    v = V[:, 1]
    return float(math.atan2(v[1], v[0]) % math.pi)


def _check_inputs(walls: str, dim: int | None, gate_travel: float, n_steps: int,
                  coupling: str) -> int:  # fmt: skip
    if walls not in ("slip", "noslip"):
        raise ValueError(f"walls must be 'slip' or 'noslip', got {walls!r}")
    dim = dim if dim is not None else (2 if walls == "slip" else 3)
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    if walls == "noslip" and dim == 2:
        raise ValueError("no-slip walls need dim = 3 (the plane-strain model is exact only for "
                         "slip walls)")  # fmt: skip
    if not (math.isfinite(gate_travel) and gate_travel > 0):
        raise ValueError(f"gate_travel must be a positive length (mm), got {gate_travel!r}")
    if coupling not in ("implicit", "explicit"):
        raise ValueError(f"coupling must be 'implicit' or 'explicit', got {coupling!r}")
    if not (isinstance(n_steps, int) and n_steps >= 1):
        raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
    return dim


def simulate_disk(
    A0: ArrayLike | None = None,
    model: Any = "tensorial",
    *,
    eta: Any = None,
    beta: float | None = None,
    orientation_model: str | None = "folgar_tucker",
    xi: float = 1.0,
    Ci: float = 0.01,
    closure: str = "IBOF",
    r_gate: float = 4.0,
    r_front: float = 12.0,
    gap: float = 2.0,
    walls: str = "slip",
    dim: int | None = None,
    gate_speed: float | None = 1.0,
    flow_rate: float | None = None,
    gate_travel: float = 3.0,
    n_steps: int = 12,
    mesh_kind: str = "polar",
    n_phi: int = 32,
    n_r: int | None = None,
    maxh: float | None = None,
    layers: int = 4,
    graddiv: float = 100.0,
    nl_tol: float = 1e-7,
    max_nonlinear: int = 30,
    picard_steps: int = 2,
    coupling: str = "implicit",
    max_stretch: float = 12.0,
    min_jacobian: float = 0.05,
    out: str | Path | None = None,
    vtk: bool = True,
    vtk_every: int | None = None,
    progress: bool = False,
) -> DiskResult:
    """Run the constant-gap center-gated disk (see the module docstring).

    A0: initial orientation (3, 3), homogeneous; default ``e1 e1`` (unidirectional, paper Fig. 7).
    model: ``"newtonian"``, ``"tensorial"``, ``"iiso"`` or a model object; ``eta`` (Pa s, default
        1e5, or a shear-thinning law), ``beta`` (default 99, ``R_s = 100``).
    orientation_model: a name of :data:`fiberflow.orientation.MODELS` or ``None`` / ``"none"``
        (frozen orientation); ``xi``, ``Ci``, ``closure`` its parameters.
    r_gate, r_front, gap: initial gate and front radii and the gap height (mm).
    walls: ``"slip"`` (``u3 = 0``) or ``"noslip"`` (``u = 0``); dim: 2 (plane strain, slip only)
        or 3 (default: 2 for slip, 3 for no-slip).
    gate_speed (mm/s) or flow_rate (mm^3/s): the isotropic inflow (give one; ``flow_rate``
        overrides the default ``gate_speed``); gate_travel: total gate travel (mm); n_steps: steps.
    mesh_kind, n_phi, n_r, maxh, layers: :func:`fiberflow.fem.disk_mesh.disk_mesh`.
    graddiv, nl_tol, max_nonlinear, picard_steps: solver; coupling: ``"implicit"`` (IISO /
        shear-thinning viscosity iterated to convergence in every solve) or ``"explicit"`` (the
        viscosity of the previous step's ``D``, one linear solve: the explicitly updated field of
        the finite-volume codes the paper's Discussion criticizes, refs. [27, 40]; a numerical
        scheme, not the model). max_stretch, min_jacobian: the
        distortion limits of :meth:`DiskFE.check_mesh`.
    out: folder for ``results.json`` and ``vtk/disk.pvd`` (+ ``.vtu``), written atomically
        (results) every step; vtk_every: VTU interval in steps (default ``n_steps // 12``).

    Raises :class:`SimulationError` (:class:`MeshDistortionError`, :class:`NonlinearSolveError`,
    ``NonFiniteError``) naming the step; its ``partial`` attribute holds the :class:`DiskResult`
    of the states computed before the failure.
    """
    A0 = unidirectional() if A0 is None else np.asarray(A0, dtype=float)
    A0 = check_orientation(A0, name="A0")
    if A0.shape != (3, 3):
        raise ValueError(f"A0 must be one (3, 3) orientation tensor, got shape {A0.shape}")
    dim = _check_inputs(walls, dim, gate_travel, n_steps, coupling)
    if world() is not None:
        raise MPIError("the center-gated disk runs serially only; start it without mpirun "
                       "(MPI is supported by fiberflow.fem.squeeze.simulate)")  # fmt: skip
    if flow_rate is not None:
        gate_speed = None
    vm = _model(model, eta, beta)
    key = closure_name(closure)
    dm = disk_mesh(r_gate, r_front, gap, dim=dim, kind=mesh_kind, n_phi=n_phi, n_r=n_r,
                   maxh=maxh, layers=layers)  # fmt: skip
    profile = "poiseuille" if (walls == "noslip" and dim == 3) else "plug"
    motion = GateMotion(r_gate, gap, gate_speed, flow_rate, PROFILE_M2[profile])
    params = {"xi": xi, "Ci": Ci}
    if orientation_model not in (None, "none"):
        _orientation.step(A0, np.zeros((3, 3)), 0.0, orientation_model, key, **params)  # validate

    def advance(A: Array, L: Array, ds: float) -> Array:
        if orientation_model in (None, "none"):
            return A
        return np.asarray(_orientation.step(A, L, ds, orientation_model, key, **params))

    eta_ref = _eta_ref(vm, motion, r_gate, r_front)
    fe = DiskFE(dm, vm, walls=walls, closure=key, orient=advance, graddiv=graddiv,
                eta_ref=eta_ref, nl_tol=nl_tol, max_nonlinear=max_nonlinear,
                picard_steps=picard_steps, max_stretch=max_stretch,
                min_jacobian=min_jacobian, coupling=coupling)  # fmt: skip
    meta = {"A0": A0, "model": type(vm).__name__, "eta": str(vm.eta),
            "beta": getattr(vm, "beta", None), "orientation_model": orientation_model,
            "xi": xi, "Ci": Ci, "closure": key, "r_gate": r_gate, "r_front": r_front,
            "gap": gap, "walls": walls, "dim": dim, "gate_profile": profile,
            "gate_speed": gate_speed, "flow_rate": flow_rate, "gate_travel": gate_travel,
            "n_steps": n_steps, "mesh_kind": mesh_kind, "n_phi": n_phi, "n_r": dm.n_r,
            "layers": dm.layers, "ne": dm.ne, "ndof": fe.S.ndof, "graddiv": graddiv,
            "coupling": coupling, "fiber_angle": _fiber_angle(A0)}  # fmt: skip
    run = _Run(fe, meta, motion, A0, np.linspace(0.0, gate_travel, n_steps + 1), out, vtk,
               vtk_every, progress)  # fmt: skip
    return run.execute()


def _eta_ref(vm, motion: GateMotion, r_gate: float, r_front: float) -> float:
    if not isinstance(vm.eta, ShearThinning):
        return float(vm.eta)
    g = 2.0 * motion.velocity(0.0) / r_gate  # radial-flow rate at the gate
    return float(np.asarray(vm.eta(g)))


class _Run:
    """Time loop, histories and files of :func:`simulate_disk`."""

    def __init__(self, fe: DiskFE, meta: dict, motion: GateMotion, A0: Array, s_grid: Array,
                 out, vtk: bool, vtk_every: int | None, progress: bool) -> None:  # fmt: skip
        self.fe, self.meta, self.motion, self.s = fe, meta, motion, s_grid
        self.n = len(s_grid) - 1
        self.A = np.broadcast_to(A0, (fe.ne, 3, 3)).copy()
        self.k, self.u_prev, self.L_prev = 0, None, None
        self.D: Array | None = None
        self.hist: dict[str, list] = {k: [] for k in _SCALARS}
        self.Amean: list[Array] = []
        self.front: list[Array] = []
        self.front_wall: list[Array] = []
        self.info: dict[str, Any] = {"meta": meta}
        self.out = Path(out) if out is not None else None
        self.vtk_on, self.vtk = vtk and self.out is not None, None
        self.vtk_every = vtk_every or max(1, self.n // 12)
        self.progress = progress
        self.stretch = 1.0

    def result(self) -> DiskResult:
        h = {k: np.array(v, dtype=float) for k, v in self.hist.items()}
        return DiskResult(h, np.array(self.Amean), list(self.front), list(self.front_wall),
                          self.info)  # fmt: skip

    def write_results(self) -> None:
        if self.out is not None:
            _out.atomic_write_json(self.out / "results.json", self.result().to_dict())

    def write_vtk(self) -> None:
        if not self.vtk_on:
            return
        if self.vtk is None:
            self.vtk = _out.VTKSeries(self.fe, self.out, "disk")
        self.vtk.write(self.A, self.motion.time(self.s[self.k]))

    def record(self, U: float, its: int, D: Array) -> None:
        fe, s = self.fe, self.s[self.k]
        P, Q = fe.S.gate_power_and_rate()
        xy = fe.positions(fe.dm.front["mid"])[:, :2]
        m = front_measures(xy, self.meta["fiber_angle"])
        rg = float(np.mean(np.hypot(*fe.positions(fe.dm.gate)[:, :2].T)))
        if fe.dim == 3:
            self.front_wall.append(fe.positions(fe.dm.front["bottom"])[:, :2])
            rg = float(np.mean(np.hypot(*fe.positions(self._mid_gate())[:, :2].T)))
        AA = _closure(self.A, fe.closure, validate=False)
        eta = eta_iiso(D, AA, fe.vm.eta, getattr(fe.vm, "beta", 0.0)) if isinstance(
            fe.vm, IISO) else np.full(fe.ne, fe.eta_ref)  # fmt: skip
        fe.geta.vec.FV().NumPy()[:] = eta
        p_gate = P / Q
        vol = fe.element_volumes()
        vals = dict(travel=s, time=self.motion.time(s), gate_speed=U, gate_radius=rg,
                    flow_rate=Q, gate_power=P, gate_pressure=p_gate,
                    gate_force=p_gate * 2 * math.pi * rg * fe.dm.gap * PA_MM2_TO_N,
                    volume=fe.volume(), max_stretch=self.stretch, iterations=its, wall_time=0.0,
                    eta_min=float(eta.min()), eta_max=float(eta.max()))  # fmt: skip
        vals.update({k: m[k] for k in _SCALARS if k in m})
        vals.update(_speed_measures(xy, fe.velocities(fe.dm.front["mid"])[:, :2],
                                    self.meta["fiber_angle"]))  # fmt: skip
        if not all(np.isfinite(v) for k, v in vals.items() if k != "ellipse_angle"):
            raise NonFiniteError(self.k, f"non-finite output at travel {s}: {vals}")
        for k, v in vals.items():
            self.hist[k].append(v)
        self.Amean.append(np.einsum("e,eij->ij", vol, self.A) / vol.sum())
        self.front.append(xy)

    def _mid_gate(self) -> NDArray[np.int64]:
        dm = self.fe.dm
        npl = len(self.fe.xyz0) // (dm.layers + 1)
        ring = dm.gate[dm.gate < npl]
        return ring + (dm.layers // 2) * npl

    def solve_at(self, s: float) -> tuple[float, int, Array, Array, Array]:
        """Solve at gate travel ``s``; returns ``(U, solves, u/U dofs, L/U, D)``."""
        U = self.motion.velocity(s)
        its, D = self.fe.solve(self.A, U, self.D, self.k)
        self.D = D
        u = self.fe.S.up.components[0].vec.FV().NumPy() / U
        return U, its, u.copy(), self.fe.element_L() / U, D

    def advance(self) -> None:
        """State ``k`` to ``k + 1`` (AB2 in the travel ``s``, explicit-midpoint start)."""
        fe, k = self.fe, self.k
        t0 = time.perf_counter()
        U, its, u, L, D = self.solve_at(self.s[k])
        self.record(U, its, D)
        if k % self.vtk_every == 0 or k == self.n:
            self.write_vtk()
        if k < self.n:
            ds = self.s[k + 1] - self.s[k]
            d = fe.disp.vec.FV().NumPy()
            d0, A0 = d.copy(), self.A
            if self.u_prev is None:
                d[:] = d0 + 0.5 * ds * u
                fe.set_gate(self.s[k] + 0.5 * ds)
                self.A = fe.orient(A0, L, 0.5 * ds)
                _, its2, u_eff, L_eff, _ = self.solve_at(self.s[k] + 0.5 * ds)
                its += its2
            else:
                u_eff, L_eff = 1.5 * u - 0.5 * self.u_prev, 1.5 * L - 0.5 * self.L_prev
            d[:] = d0 + ds * u_eff
            fe.set_gate(self.s[k + 1])
            self.A = fe.orient(A0, L_eff, ds)
            if not (np.all(np.isfinite(d)) and np.all(np.isfinite(self.A))):
                raise NonFiniteError(k + 1, "non-finite displacement or orientation")
            self.stretch = fe.check_mesh(k + 1)
            self.u_prev, self.L_prev = u, L
            self.hist["iterations"][-1] = its
        self.hist["wall_time"][-1] = time.perf_counter() - t0
        self.k = k + 1

    def execute(self) -> DiskResult:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        cols = (TextColumn("[bold]disk {task.fields[tag]}"), BarColumn(),
                TextColumn("{task.completed}/{task.total} ratio={task.fields[q]:.4f}"),
                TimeElapsedColumn())  # fmt: skip
        tag = f"{self.meta['model']}/{self.meta['walls']}/{self.meta['dim']}D"
        t_start = time.perf_counter()
        with Progress(*cols, disable=not self.progress) as bar:
            task = bar.add_task("", total=self.n + 1, tag=tag, q=1.0)
            while self.k <= self.n:
                try:
                    self.advance()
                except SimulationError as exc:  # keep what was computed up to the failure
                    exc.partial = self.result()  # type: ignore[attr-defined]
                    self.write_results()
                    raise
                bar.update(task, advance=1, q=self.hist["ratio_along_across"][-1])
                self.write_results()
        self.info["run_seconds"] = time.perf_counter() - t_start
        self.info["volume_error"] = self.result().volume_error
        self.write_results()
        return self.result()
