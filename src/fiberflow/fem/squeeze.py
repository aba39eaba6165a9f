"""Squeeze flow of a fiber-filled cylinder between parallel plates (paper Section 4.2, Figs. 3-6).

A configuration of the Lagrangian engine (:mod:`fiberflow.fem.flow`, :mod:`fiberflow.fem.run`):
the cylinder mesh (:mod:`fiberflow.fem.mesh`), a top plate moving down and a bottom plate (or the
midplane of the symmetric half) at rest, the lateral surface free; one quasi-static Stokes solve
per step replaces the paper's Abaqus/Explicit run (no mass scaling; contact of the free surface
with the plates only where asked for: ``plate_contact``, :mod:`fiberflow.fem.plate_contact`).

Boundary conditions (Fig. 3): the top plate moves down with a smooth-step speed (Abaqus smooth
step ``xi^3 (10 - 15 xi + 6 xi^2)`` over the first ``ramp`` fraction of the run, constant
``plate_speed`` afterwards). ``bc="slip"`` prescribes only ``u3`` on the plates, with a tiny
tangential friction that removes the in-plane rigid modes; ``"noslip"`` all components. The
lateral P2 nodes are curved onto the cylinder (isoparametric geometry).

Units: mm, s, Pa (``eta`` in Pa s). Force on the top plate by virtual work with the discrete
reaction, in N.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..case import Case, CaseError, api_signature, split_hooks
from ..closures import closure_name
from ..orientation import paper_A0
from ..tensors import check_orientation
from . import initial, probes
from . import output as _out
from . import parallel as _par
from .boundaries import FreeSurface, MovingPlate, SymmetryPlane, Wall
from .charge import Ellipse, Outline, Polygon, Rectangle, prism_mesh
from .errors import (
    AccuracyError,
    MeshDistortionError,
    NonFiniteError,
    NonlinearSolveError,
    SimulationError,
)
from .evolution import custom_update, orientation_update
from .flow import LagrangianFlow
from .material import ElementLaw, model_object, reference_viscosity
from .mesh import CylinderMesh, cylinder_mesh
from .meshfile import FileCharge
from .mold import CavityRun, WallContact, cavity_from, cavity_of, charge_points, check_inside
from .motion import PlateMotion, smooth_step, total_time
from .nonlinear import NonlinearIteration
from .plate_contact import PlateContact, PlateContactRun
from .run import Run, checkpoint_name, resume_found
from .size import check_size
from .smoothing import flow_rate_filter

__all__ = [
    "AccuracyError",
    "FEResult",
    "MeshDistortionError",
    "NonFiniteError",
    "NonlinearSolveError",
    "SimulationError",
    "checkpoint_name",
    "paper_A0",
    "simulate",
    "smooth_step",
]

Array = NDArray[np.float64]
EQUIBIAXIAL = np.diag([0.5, 0.5, -1.0])
#: The nonlinear tolerance (relative change of the element rates) when the case gives none,
#: per plate condition.
DEFAULT_NL_TOL: dict[str, float] = {"slip": 1e-6, "friction": 1e-6, "noslip": 1e-4}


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
    (``F / (area_top eta epsdot)``), ``force_full_speed`` (N: the force at the final plate speed,
    exact for laws homogeneous of degree one in ``D``; during the smooth-step start ``force`` is
    smaller), ``mean_pressure`` (Pa: the force over the charge's contact area with the top plate),
    ``info``; with a mold (:mod:`fiberflow.fem.mold`) ``fill_fraction`` (n,) and
    ``wall_contact`` (wall name -> compression at first contact, or ``None``); with
    ``plate_contact`` (:mod:`fiberflow.fem.plate_contact`) ``contact_force`` (N, the share of
    ``force`` that the free surface stuck to the top plate carries) and ``contact_area`` (mm^2,
    that stuck surface), and ``info["plate_contact"]`` (compression at the first stuck vertex,
    or ``None``). A finished run
    with an output folder also writes
    ``orientation.csv``, the final orientation per element (:meth:`Run.write_orientation`).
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
    force_full_speed: Array
    mean_pressure: Array
    plate_overlap: Array
    outline_mid: list[Array] = field(default_factory=list)
    outline_top: list[Array] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    fill_fraction: Array | None = None  # with a mold: midplane area over cavity area
    contact_force: Array | None = None  # with plate_contact: the stuck free surface's share (N)
    contact_area: Array | None = None  # with plate_contact: stuck free surface on the top (mm^2)
    wall_contact: dict[str, float | None] | None = None  # with a mold: compression at contact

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


HISTORY_KEYS = (
    "compression", "height", "time", "semi_axes", "angle", "A", "force", "plate_speed",
    "semi_axes_top", "angle_top", "volume", "A_min", "A_max", "iterations", "wall_time",
    "sigma33_normalized", "linear_iterations", "factorizations", "force_full_speed",
    "mean_pressure", "plate_overlap",
)  # fmt: skip
UNITS = {"length": "mm", "time": "s", "force": "N", "stress": "Pa", "angle": "rad",
         "volume": "mm^3"}  # fmt: skip


def plate_conditions(cm: CylinderMesh, bc: str, kappa: float,
                     k_plates: tuple[float, float] = (0.0, 0.0)) -> list:  # fmt: skip
    """The squeeze's boundary conditions: top plate moving down, bottom plate or midplane.

    ``bc``: ``"slip"`` (only ``u3`` prescribed; tangential penalty ``kappa`` against the rigid
    in-plane modes), ``"noslip"`` (all components) or ``"friction"`` (Navier friction: traction
    ``-k u_t`` with ``k_plates = (k_top, k_bottom)`` in Pa s/mm, plus ``kappa``; Barone & Caulk
    1986, J. Appl. Mech. 53:361).
    """
    slip = bc != "noslip"
    k_top, k_bottom = k_plates if bc == "friction" else (0.0, 0.0)
    rate = -0.5 if cm.symmetric else -1.0  # plate velocity per unit drive speed
    top = MovingPlate("top", slip=slip, kappa=kappa + k_top, rate=rate)
    low = (SymmetryPlane("mid") if cm.symmetric
           else Wall("bottom", slip=slip, kappa=kappa + k_bottom))  # fmt: skip
    return [top, low, FreeSurface("side")]


#: Overlap (relative to the charge's height) beyond which the charge has crossed a plate plane.
OVERLAP_TOL = 1e-9


def plate_overlap(flow: LagrangianFlow, cm: CylinderMesh, compression: float) -> float:
    """How far (mm) a vertex of the charge lies beyond the plate planes at ``compression``: the
    top plate at ``z = height (1 - compression)``, the bottom plate (or the symmetric half's
    midplane) at ``z = 0``; 0 while every vertex lies between them (global under MPI).

    The squeeze has no contact between the free surface and the plates beyond the charge's
    original faces: next to a no-slip rim the free surface rolls over toward the plate and, once
    it reaches it, passes through it, where real material would touch and stick. The axisymmetric
    reference (:mod:`fiberflow.verify.axisym_squeeze`) shows when this happens and how much the
    force changes with sticking contact (docs/numerics.md)."""
    z = flow.vertex_positions(np.arange(flow.nv))[:, 2] if flow.nv else None
    top = cm.top_plate(compression)
    local = None if z is None else max(float(z.max()) - top, -float(z.min()), 0.0)
    return float(_par.maximum(local, flow.comm))


def curve_cylinder(flow: LagrangianFlow, r0: float) -> None:
    """Put the lateral P2 nodes on the cylinder ``r = r0`` (radial projection ``x (r0/r - 1)``):
    the volume and the plate area are then right to ~1e-5 on coarse meshes."""
    from ngsolve import CF, sqrt, x, y

    rr = sqrt(x * x + y * y)
    flow.curve(CF((x * (r0 / rr - 1.0), y * (r0 / rr - 1.0), 0.0)), "side")


class SqueezeProblem:
    """What the squeeze records at each state, and its result (see :class:`FEResult`)."""

    name = "squeeze"
    max_stretch = None

    def __init__(self, cm: CylinderMesh, motion: PlateMotion, c_grid: Array, meta: dict,
                 eta_ref: float, min_jacobian: float) -> None:  # fmt: skip
        self.cm, self.motion, self.c, self.meta = cm, motion, c_grid, meta
        self.grid = c_grid * cm.h0  # plate displacements (mm)
        self.t = np.array([motion.time_at(d) for d in self.grid])
        self.eta_ref, self.min_jacobian = eta_ref, min_jacobian
        self.speed_floor = 1e-3 * motion.speed
        self._side: NDArray[np.int64] | None = None  # free-surface triangles, for slices
        self.mold: WallContact | None = None  # the cavity's contact, when a mold is given
        self.contact: PlateContact | None = None  # the plates' sticking contact, when on

    def speed(self, s: float) -> tuple[float, float]:
        """The plate speed at displacement ``s``; solved at no less than 1e-3 of the final
        speed (at ``t = 0`` the smooth step gives 0, where the flow per unit speed is defined)."""
        w = self.motion.velocity(self.motion.time_at(s))
        return w, max(w, self.speed_floor)

    def time(self, k: int) -> float:
        return float(self.t[k])

    def ring(self, flow: LagrangianFlow, name: str) -> Array:
        """Current coordinates of the lateral ring ``name``, in reference-angle order."""
        cm = self.cm
        idx = cm.rings.get(name) if flow.comm is None else None
        return probes.rim_positions(flow, idx, cm.r0, cm.ring_heights.get(name, 0.0))

    def mid_outline(self, flow: LagrangianFlow, h: float) -> Array:
        """The outline (k, 2) at mid-height ``h / 2``: the lateral ring there, or (serially, a
        mesh without one) the slice of the free surface (:func:`probes.slice_outline`)."""
        names = self.cm.rings if flow.comm is None else self.cm.ring_heights
        if "mid" in names or flow.comm is not None:
            return self.ring(flow, "mid" if "mid" in names else "bottom")[:, :2]
        if self._side is None:
            self._side = probes.surface_faces(flow.mesh, "side")
        xyz = flow.vertex_positions(np.arange(flow.nv))
        return probes.slice_outline(xyz, self._side, 0.5 * h)

    def record(self, run: Run, w: float, w_s: float, its: int, D: Array) -> None:
        flow, k, cm = run.flow, run.k, self.cm
        F_s = probes.plate_force(flow, "top")
        if self.contact is not None:
            F_c = self.contact.force()
            F_s += F_c
            run.hist["contact_force"].append(F_c * (w / w_s))
            run.hist["contact_area"].append(self.contact.area())
        F = F_s * (w / w_s)  # exact for stresses homogeneous of degree one in D
        vol = flow.element_volumes()
        mean, amin, amax = probes.orientation_stats(run.A, vol, flow.comm)
        if not (np.isfinite(F) and np.all(np.isfinite(mean))):
            raise NonFiniteError(k, f"non-finite force ({F}) or orientation")
        h = cm.h0 * (1.0 - self.c[k])
        mid = _out.boundary_order(self.mid_outline(flow, h))
        top = _out.boundary_order(self.ring(flow, "top")[:, :2])
        ab, ang = probes.ellipse(mid)
        abt, angt = probes.ellipse(top)
        area_top = _out.polygon_moments(top)[0]
        s33n = F_s / probes.PA_MM2_TO_N / (area_top * self.eta_ref * (w_s / h))
        vals = dict(compression=self.c[k], height=h, time=self.t[k], semi_axes=ab, angle=ang,
                    A=mean, force=F, plate_speed=w, semi_axes_top=abt, angle_top=angt,
                    volume=probes.volume(flow, vol) * (2.0 if cm.symmetric else 1.0),
                    A_min=amin, A_max=amax, iterations=its, wall_time=0.0,
                    sigma33_normalized=s33n, linear_iterations=0, factorizations=0,
                    force_full_speed=F_s * (self.motion.speed / w_s),
                    mean_pressure=F / probes.PA_MM2_TO_N / probes.boundary_area(flow, "top"),
                    plate_overlap=self.overlap(run))
        for key, v in vals.items():
            run.hist[key].append(v)
        run.series["mid"].append(mid)
        run.series["top"].append(top)
        if self.mold is not None:
            self.mold.record(run, mid)

    def overlap(self, run: Run) -> float:
        """:func:`plate_overlap` of state ``run.k``; warns (once, on the root rank) at the first
        state with one: the flow from there on lacks the plate contact."""
        c, tol = float(self.c[run.k]), OVERLAP_TOL * self.cm.h0
        depth = plate_overlap(run.flow, self.cm, c)
        first = depth > tol and not any(d > tol for d in run.hist["plate_overlap"])
        if first and _par.is_root(run.flow.comm):
            warnings.warn(f"the free surface passed through a plate plane by {depth:.3g} mm at "
                          f"compression {c:.4g} (step {run.k}): the squeeze has no plate contact "
                          "there, so the force and shape from here on miss the material that "
                          "would touch and stick (results.json: plate_overlap, "
                          "info.plate_crossing; plate_contact = true sticks it)", RuntimeWarning,
                          stacklevel=2)  # fmt: skip
        return depth

    def result(self, run: Run) -> FEResult:
        h = {k: np.array(v, dtype=float) for k, v in run.hist.items()}
        crossed = np.nonzero(h["plate_overlap"] > OVERLAP_TOL * self.cm.h0)[0]
        run.info["plate_crossing"] = float(h["compression"][crossed[0]]) if len(crossed) else None
        for key in ("iterations", "linear_iterations", "factorizations"):
            h[key] = h[key].astype(int)
        wc = None if self.mold is None else dict(self.mold.first_contact)
        if self.contact is not None:
            run.info["plate_contact"] = self.contact.first
        return FEResult(**h, outline_mid=list(run.series["mid"]),
                        outline_top=list(run.series["top"]), info=run.info,
                        wall_contact=wc)  # fmt: skip

    def results_json(self, run: Run) -> dict[str, Any]:
        r = self.result(run)
        d = {k: getattr(r, k) for k in HISTORY_KEYS}
        d["semi_axes_mid"], d["angle_mid"] = r.semi_axes, r.angle
        d["outline_mid"], d["outline_top"] = r.outline_mid, r.outline_top
        d["units"], d["info"] = UNITS, run.info
        if self.mold is not None:
            d["fill_fraction"] = r.fill_fraction
            d |= self.mold.results()
        if self.contact is not None:
            d["contact_force"], d["contact_area"] = r.contact_force, r.contact_area
        return d

    def progress(self, run: Run) -> str:
        return f"c={run.hist['compression'][-1]:.4f} F={run.hist['force'][-1]:.4g} N"


def squeeze_flow(cm: CylinderMesh, law: ElementLaw, *, bc: str, update: Callable,
                 nonlinear: NonlinearIteration, eta_ref: float, friction: float,
                 k_plates: tuple[float, float] = (0.0, 0.0),
                 flow_class: Callable[..., LagrangianFlow] = LagrangianFlow,
                 **solver: Any) -> LagrangianFlow:  # fmt: skip
    """The Lagrangian flow of a squeeze on ``cm``: plates, curved side, solver options
    (``graddiv``, ``solver``, ``tol``, ``factor``, ``direct``, ``preconditioner``); slip and
    friction plates get the tangential penalty ``kappa = friction * eta_ref / height`` that
    removes the in-plane rigid modes."""
    kappa = friction * eta_ref / cm.height if bc != "noslip" else 0.0
    conditions = plate_conditions(cm, bc, kappa, k_plates)
    flow = flow_class(cm.mesh, conditions, law, dim=3, orientation=update,
                      nonlinear=nonlinear, eta_ref=eta_ref, comm=cm.comm, **solver)  # fmt: skip
    if cm.outline is None:
        curve_cylinder(flow, cm.r0)
    elif cm.outline.curving() is not None:
        flow.curve(cm.outline.curving(), "side")
    return flow


def check_inputs(A0: Array, c_end: float, symmetric: bool, ramp: float, bc: str) -> None:
    """The squeeze's own checks beyond the case's: one ``A0``, the symmetric half's ``e3``."""
    if A0.shape != (3, 3):
        raise ValueError(f"A0 must be one (3, 3) orientation tensor, got shape {A0.shape}")
    if not 0.0 < c_end < 1.0:
        raise ValueError(f"compression must lie in (0, 1), got {c_end!r}")
    if symmetric and (abs(A0[0, 2]) > 1e-12 or abs(A0[1, 2]) > 1e-12):
        raise ValueError("symmetric=True needs e3 principal in A0 (A13 = A23 = 0)")
    if not 0.0 <= ramp < 1.0:
        raise ValueError(f"ramp must lie in [0, 1), got {ramp!r}")
    if bc not in ("slip", "noslip", "friction"):
        raise ValueError(f"bc must be 'slip', 'noslip' or 'friction', got {bc!r}")


def _mesh(mesh: CylinderMesh | None, h0: float, r0: float, maxh: float, layers: int | None,
          symmetric: bool, kind: str, comm: Any | None,
          charge: Outline | None = None,
          rim_maxh: float | None = None) -> CylinderMesh:  # fmt: skip
    if rim_maxh is not None and (charge is not None or mesh is not None):
        raise ValueError("rim_maxh grades the built-in cylinder mesh: leave it out with a charge "
                         "outline, a charge file or mesh=")  # fmt: skip
    if charge is not None:
        if comm is not None or mesh is not None or kind != "layered":
            raise ValueError("a charge outline is meshed serially in layers: leave out mpirun, "
                             "mesh= and mesh_kind")  # fmt: skip
        if isinstance(charge, FileCharge):
            if symmetric:
                raise ValueError("a charge from a file is meshed at its full height: set "
                                 "symmetric=False")  # fmt: skip
            return charge.mesh(h0, maxh)
        return prism_mesh(charge, h0, maxh, layers=layers, symmetric=symmetric)
    if mesh is None:
        return cylinder_mesh(h0, r0, maxh, layers=layers, symmetric=symmetric, kind=kind,
                             comm=comm, rim_maxh=rim_maxh)  # fmt: skip
    if comm is not None and mesh.comm is None:
        raise ValueError("under MPI, mesh= must be a distributed CylinderMesh "
                         "(cylinder_mesh(..., comm=...)); leave it out to let simulate build it")
    if (mesh.h0, mesh.r0, mesh.symmetric) != (h0, r0, symmetric):
        raise ValueError(
            f"mesh is for h0={mesh.h0}, r0={mesh.r0}, symmetric={mesh.symmetric}; the run asks "
            f"for h0={h0}, r0={r0}, symmetric={symmetric}"
        )
    return mesh


def simulate(A0: ArrayLike, model: Any = None, **kwargs: Any) -> FEResult:
    """Finite-element squeeze flow of the paper's cylinder (Section 4.2); see the module docstring.

    The keywords and their defaults are those of :class:`fiberflow.case.Case` (kind
    ``"squeeze"``; ``inspect.signature(simulate)`` lists them); each is validated as in a case
    file.

    Parameters as :func:`fiberflow.analytic.lubricated.squeeze` (``A0`` in the global frame,
    ``model`` a name with ``eta`` (Pa s, default 1e5) and ``beta`` (default 99) or a model object,
    ``compression`` the final ``1 - h/h0``, Folgar-Tucker ``xi``, ``Ci``, ``closure``, ``h0``,
    ``r0`` in mm), plus:

    bc: ``"slip"`` (lubricated), ``"noslip"`` or ``"friction"``: Navier (hydrodynamic) friction on
        the plates, tangential traction ``-k (u - u_plate)_t`` with ``k = plate_friction``
        (Pa s/mm; ``plate_friction_bottom`` for a different bottom plate), the law Barone and
        Caulk (1986) used for SMC.
    maxh, layers, symmetric, mesh_kind: the mesh (:func:`fiberflow.fem.mesh.cylinder_mesh`;
        default ``maxh`` 6 mm for slip (the exact solution is homogeneous, any mesh reproduces it)
        and 3 mm for no-slip, with 4 element layers through the full thickness).
    n_steps: steps, uniform in compression (default: 0.5 % compression per step for slip, 1 %
        for no-slip; the update is second order).
    plate_speed, ramp: final plate speed (mm/s) reached by a smooth step over the first ``ramp``
        fraction of the run (``ramp=0``: constant speed, as the analytical solution).
    orientation_model: a name of :data:`fiberflow.orientation.MODELS`; ``orientation_step`` a
        replacement for :func:`fiberflow.orientation.step` (same signature).
    solver, factor, direct, graddiv, linear_tol: the linear solver (:class:`~.stokes.StokesSolver`);
        friction: the slip plates' tangential friction ``kappa = friction * eta / height``.
    nl_tol, max_nonlinear, picard_steps, nonlinear: the nonlinear iteration
        (:mod:`fiberflow.fem.nonlinear`: ``"auto"``, ``"newton"``, ``"anderson"``, ``"picard"``,
        ``"lagged"``), to a relative change of the element rates below ``nl_tol`` (default 1e-6
        slip, 1e-4 no-slip, where the iteration converges only linearly).
    min_jacobian: smallest admissible ``det(dx/dX)`` at a quadrature point.
    out: output folder (``results.json``, ``checkpoint.npz``, ``vtk/squeeze.pvd``); ``resume``
        continues from its checkpoint (and starts afresh when the folder has none; the result's
        ``info["resumed_at_step"]`` says which). ``vtk_every``: VTU output interval in steps. Under
        ``mpirun -np N`` (:mod:`fiberflow.fem.parallel`) rank 0 writes ``results.json``, the
        VTU series has one piece per rank and the checkpoints are per rank.
    progress: show a rich progress bar.

    Hooks for studying the numerics (:mod:`fiberflow.fem.artifacts`), none a recommended setting:
    mesh: a prebuilt :class:`~fiberflow.fem.mesh.CylinderMesh` (its ``h0``, ``r0`` and
        ``symmetric`` must match; ``maxh``/``layers``/``mesh_kind`` are then ignored).
    fe_factory: deprecated; a replacement for :class:`~fiberflow.fem.flow.LagrangianFlow` (same
        constructor signature).
    D_init: the initial element rates ``D`` (an ``(ne, 3, 3)`` array, or ``f(flow, A)``) instead
        of the equibiaxial ``diag(1/2, 1/2, -1)``.
    integrator: ``"ab2"`` (default) or ``"euler"`` (:mod:`fiberflow.fem.stepper`).
    charge: the plan-view outline of a prismatic charge (:mod:`fiberflow.fem.charge`: an
        ellipse, a rectangle, a polygon) instead of the cylinder of radius ``r0``, or a
        :class:`~fiberflow.fem.meshfile.FileCharge` (STEP solid or mesh file; the keywords
        ``shape="step"``/``"mesh"``, ``charge_file``, ``charge_boundaries`` build one).
    mold: the cavity's side walls (:mod:`fiberflow.fem.mold`: a cavity object, or a dict
        ``{"shape": "rectangle", "length": .., "width": ..}``, ``"circle"`` with ``diameter``,
        ``"polygon"`` with ``points``) instead of the keywords ``mold_shape``, ``mold_length``,
        ``mold_width``, ``mold_diameter``, ``mold_points`` (case file ``[mold]``); the charge must
        lie inside it. The result then has ``fill_fraction`` and ``wall_contact``, and the run
        ends when the cavity is full (``mold_fill_tol``).
    """
    data, hooks = split_hooks("squeeze", {"A0": A0, "model": model, **kwargs})
    return run(Case.from_kwargs("squeeze", **data), **hooks)


simulate.__signature__ = api_signature("squeeze")  # type: ignore[attr-defined]


def run(case: Case, *, mesh: CylinderMesh | None = None, fe_factory: Callable | None = None,
        D_init: Any = None, orientation_step: Callable | None = None,
        charge: Outline | None = None,
        orientation_field: Callable[[Array], ArrayLike] | None = None,
        mold: Any = None) -> FEResult:  # fmt: skip
    """Run the squeeze ``case`` (:class:`fiberflow.case.Case`, kind ``"squeeze"``) with the
    numerics hooks of :func:`simulate`."""
    kw = case.simulate_kwargs()
    if fe_factory is not None:
        warnings.warn("simulate(fe_factory=...) is deprecated: the artifact options are engine "
                      "options now (nonlinear='lagged', integrator, mesh, D_init); it is called "
                      "with the constructor signature of fiberflow.fem.flow.LagrangianFlow",
                      DeprecationWarning, stacklevel=3)  # fmt: skip
    charge = charge if charge is not None else charge_of(case)
    cavity = cavity_from(mold) if mold is not None else cavity_of(case)
    if cavity is not None:
        check_inside(cavity, charge_points(charge, kw["r0"]))
    check_contact(kw, cavity)
    bc, h0, compression = kw["bc"], kw["h0"], kw["compression"]
    vm = model_object(kw["model"], kw["eta"], kw["beta"])
    A0 = check_orientation(np.asarray(kw["A0"], dtype=float), name="A0")
    check_inputs(A0, float(compression), kw["symmetric"], kw["ramp"], bc)
    maxh = kw["maxh"] if kw["maxh"] is not None else (3.0 if bc != "slip" else 6.0)
    n_steps = kw["n_steps"] or max(1, math.ceil(compression / (0.01 if bc != "slip" else 0.005)))
    comm, t_setup = _par.world(), time.perf_counter()
    _par.check_size(comm)
    if mesh is None and not (isinstance(charge, FileCharge) and charge.kind == "mesh"):
        check_size(kw, maxh, charge)  # a mesh file's size is the file's, not maxh's
    cm = _mesh(mesh, h0, kw["r0"], maxh, kw["layers"], kw["symmetric"], kw["mesh_kind"], comm,
               charge, kw["rim_maxh"])  # fmt: skip
    flow = _flow(kw, cm, vm, comm, fe_factory, orientation_step)
    meta = _meta(kw, vm, cm, flow, n_steps, charge)
    meta["mold"] = None if cavity is None else repr(cavity)
    motion = PlateMotion(kw["plate_speed"], kw["ramp"] * total_time(
        kw["plate_speed"], compression * h0, kw["ramp"]))  # fmt: skip
    problem = SqueezeProblem(cm, motion, np.linspace(0.0, compression, n_steps + 1), meta,
                             flow.eta_ref, kw["min_jacobian"])  # fmt: skip
    A_el = initial_orientation(flow, cm, A0, kw, orientation_field)
    run_class, extra, keys = _contact(kw, cavity, problem, flow, cm)
    r = run_class(
            flow, problem, A_el, hist_keys=HISTORY_KEYS + keys,
            series_keys=("mid", "top"),
            D_guess=np.broadcast_to(EQUIBIAXIAL, (flow.ne, 3, 3)).copy(), out=kw["out"],
            vtk_every=kw["vtk_every"], progress=kw["progress"],
            integrator=kw["integrator"], overwrite=kw["overwrite"],
            volume_tol=kw["volume_tol"], step_tol=kw["step_tol"], length=cm.h0,
            **extra)  # fmt: skip
    if D_init is not None:
        r.set_D_guess(D_init(flow, r.A) if callable(D_init) else D_init)
    if kw["resume"] and kw["out"] is not None and resume_found(r.ckpt_path, comm):
        if cavity is not None:
            raise ValueError("resume with a mold is not supported (the contact's active set is "
                             "not checkpointed): start afresh with resume = false")  # fmt: skip
        r.load()
    r.info["setup_seconds"] = time.perf_counter() - t_setup
    return r.execute()


def check_contact(kw: dict, cavity: Any) -> None:
    """Refuse ``plate_contact`` where it does not apply (before meshing)."""
    if not kw["plate_contact"]:
        return
    if kw["bc"] != "noslip":
        raise ValueError("plate_contact sticks the free surface to no-slip plates: it needs "
                         f"bc = 'noslip', got {kw['bc']!r}")  # fmt: skip
    if cavity is not None:
        raise ValueError("plate_contact and a mold cannot be combined yet: the mold's wall "
                         "contact has its own run loop")  # fmt: skip


def _contact(kw: dict, cavity: Any, problem: SqueezeProblem, flow: LagrangianFlow,
             cm: CylinderMesh) -> tuple[type[Run], dict[str, Any], tuple[str, ...]]:  # fmt: skip
    """The run class, its contact keyword and the extra history keys: the mold's wall contact
    or the plates' sticking contact (``plate_contact``), or neither."""
    if kw["plate_contact"]:
        problem.contact = PlateContact(flow, cm)
        return PlateContactRun, {"plate_contact": problem.contact}, ("contact_force",
                                                                      "contact_area")
    if cavity is not None:
        problem.mold = WallContact(cavity, flow, cm, fill_tol=kw["mold_fill_tol"])
        return CavityRun, {"contact": problem.mold}, ("fill_fraction",)
    return Run, {}, ()


def initial_orientation(flow: LagrangianFlow, cm: CylinderMesh, A0: Array, kw: dict,
                        field: Callable[[Array], ArrayLike] | None) -> Array:  # fmt: skip
    """The element orientations at the start (:mod:`fiberflow.fem.initial`): ``A0`` everywhere,
    or the ``orientation_layers``, the ``orientation_file`` or a callable ``field(x)`` of the
    element centroids (mm, ``z`` from the bottom plate)."""
    layers, path = kw["orientation_layers"], kw["orientation_file"]
    given = [n for n, v in (("orientation_layers", layers), ("orientation_file", path),
                            ("orientation_field", field)) if v is not None]  # fmt: skip
    if not given:
        return np.broadcast_to(A0, (flow.ne, 3, 3))
    if len(given) > 1:
        raise ValueError(f"give one initial orientation field, got {', '.join(given)}")
    if cm.symmetric:
        raise ValueError(f"{given[0]} needs symmetric=False: the half mesh would impose mirror "
                         "symmetry about the midplane on the orientation")  # fmt: skip
    x = flow.element_centroids()
    if layers is not None:
        return initial.layered(x[:, 2], layers, cm.h0)
    if path is not None:
        return initial.from_file(path, x, field=kw["orientation_field_name"])
    return initial.evaluate(field, x)


def charge_of(case: Case) -> Outline | None:
    """The charge outline of the case's ``[geometry] shape`` (``None`` for the cylinder)."""
    g = case.geometry
    need = {"ellipse": ("diameters",), "rectangle": ("length", "width"), "polygon": ("points",),
            "step": ("file",), "mesh": ("file",)}
    for key in need.get(g.shape, ()):
        if getattr(g, key) is None:
            raise CaseError(f"geometry.{key} is required for shape = {g.shape!r}")
    for key in ("file", "boundaries"):
        if getattr(g, key) is not None and g.shape not in ("step", "mesh"):
            raise CaseError(f"geometry.{key} is only for shape = 'step' or 'mesh', got shape = "
                            f"{g.shape!r}")  # fmt: skip
    if g.shape == "ellipse":
        return Ellipse(g.diameters[0] / 2.0, g.diameters[1] / 2.0)
    if g.shape == "rectangle":
        return Rectangle(g.length, g.width)
    if g.shape == "polygon":
        return Polygon(tuple(tuple(p) for p in g.points))
    if g.shape in ("step", "mesh"):
        return FileCharge.of(g.shape, case.simulate_kwargs()["charge_file"], g.boundaries)
    return None


def _flow(kw: dict, cm: CylinderMesh, vm: Any, comm: Any, fe_factory: Callable | None,
          orientation_step: Callable | None) -> LagrangianFlow:  # fmt: skip
    """The Lagrangian flow of the squeeze keywords ``kw`` on ``cm``."""
    key = closure_name(kw["closure"])
    eta_ref = reference_viscosity(vm, EQUIBIAXIAL * kw["plate_speed"] / kw["h0"])
    tol = kw["nl_tol"] if kw["nl_tol"] is not None else DEFAULT_NL_TOL[kw["bc"]]
    length = kw["iiso_length"]
    method = kw["nonlinear"]
    if length is not None and method == "newton":
        raise ValueError("nonlinear = 'newton' is not available with iiso_length (the nonlocal "
                         "average couples the elements): use 'auto', 'anderson' or 'picard'")
    if length is not None and method == "auto":
        method = "anderson"  # 'auto' without a Newton tangent
    it = NonlinearIteration(method, tol, kw["max_nonlinear"], kw["picard_steps"])
    model, params = kw["orientation_model"], {"xi": kw["xi"], "Ci": kw["Ci"]}
    update = (orientation_update(model, key, comm, **params) if orientation_step is None
              else custom_update(orientation_step, model, key, **params))  # fmt: skip
    k = kw["plate_friction"]
    k_bottom = kw["plate_friction_bottom"]
    flow = squeeze_flow(cm, ElementLaw(vm, key), bc=kw["bc"], update=update, nonlinear=it,
                        eta_ref=eta_ref, friction=kw["friction"],
                        k_plates=(k, k if k_bottom is None else k_bottom),
                        flow_class=fe_factory or LagrangianFlow, graddiv=kw["graddiv"],
                        solver=kw["solver"], tol=kw["linear_tol"], factor=kw["factor"],
                        direct=kw["direct"], preconditioner=kw["preconditioner"])  # fmt: skip
    if length is not None:
        flow.law.rate_filter = flow_rate_filter(flow, length, mirror=cm.symmetric)
    return flow


def _meta(kw: dict, vm: Any, cm: CylinderMesh, flow: LagrangianFlow, n_steps: int,
          charge: Outline | None) -> dict[str, Any]:  # fmt: skip
    """The run's parameters as written to ``results.json`` and checked on resume."""
    names = ("xi", "Ci", "h0", "r0", "bc", "symmetric", "compression", "plate_speed", "ramp",
             "graddiv", "friction", "orientation_model", "integrator", "plate_friction",
             "plate_friction_bottom", "iiso_length", "plate_contact")  # fmt: skip
    meta = {"A0": kw["A0"], "model": type(vm).__name__, "eta": str(vm.eta),
            "beta": getattr(vm, "beta", None), "closure": closure_name(kw["closure"]),
            "maxh": cm.maxh, "layers": cm.layers, "mesh_kind": cm.kind, "n_steps": n_steps,
            "solver": flow.S.solver, "ndof": flow.S.ndof, "ne": flow.ne_global,
            "charge": None if charge is None else repr(charge)}  # fmt: skip
    meta |= {k: kw[k] for k in names}
    if flow.comm is not None:
        meta["mpi_ranks"] = flow.comm.size
    return meta
