"""Numerical practices suspected of making IISO squeeze flow elliptical (paper Sec. 6, issue #7).

**These options exist to study artifacts. None of them is a recommended setting**; all are off
by default, and with the defaults :func:`simulate_artifacts` solves the same discrete problem as
:func:`fiberflow.fem.squeeze.simulate`, iterated to consistency (by Anderson-mixed Picard,
:class:`ArtifactSqueezeFE`, unless ``nonlinear_method="picard-newton"``).

The paper's Discussion (Sec. 6) proves that the IISO law (Favaloro et al. 2018, Compos. A
115:112; paper eqs. 6-10, ``tau = 2 eta (1 + 2 beta d:AA[d]) D'``) cannot turn a homogeneous
cylinder into an ellipse, and attributes the elliptical IISO squeeze flows of its refs. [27, 30,
40] to numerical practice. The options reproduce the practices it names:

(a) ``lagged=True``: the IISO viscosity is an *explicitly updated field property*: each step's
    ``eta_iiso`` is evaluated from the element rates ``D`` of the previous solve and held fixed
    during the solve (one linear Stokes solve per step, no iteration to consistency), as in the
    finite-volume codes of [27, 40] and the CEL/explicit code of [30].
(b) ``initial_velocity``: the rate field that the first viscosity evaluation sees, instead of the
    consistent one: ``"rest"`` (``D = 0``: the isotropic value ``eta (1 + 2 beta / 15)``),
    ``"tensorial"``/``"newtonian"`` (that model's solution on the same mesh at the first step), an
    ``(ne, 3, 3)`` array of element rates, or a callable ``f(centroids (ne, 3)) -> D (ne, 3, 3)``.
    With (a) it seeds the lag; without (a) it is the starting guess of the Picard/Newton
    iteration at the first step (solver-path dependence).
(c) the mesh: ``maxh``/``layers`` (coarse), ``jitter`` (random node displacement, a fraction of
    the local spacing: ``maxh`` in plane, the layer thickness through the height; rim nodes slide
    along the circle and plate nodes stay on the plates, so the initial geometry is unchanged;
    reproducible with ``seed``), ``symmetric=False`` (full height, no midplane symmetry imposed)
    and ``mesh_kind="occ"`` (netgen's unstructured tetrahedra, no layer structure). The
    curved-side reference of ``SqueezeFE`` moves only the midside (edge) dofs of the rim, so the
    rim vertices of a jittered mesh stay on the circle and the run starts circular.

Not reproduced: explicit contact (the plates are exact Dirichlet conditions here), mass scaling
and inertia of explicit dynamics, Eulerian advection. Rounding is represented by the jitter.

Implementation: :func:`simulate_artifacts` is :func:`fiberflow.fem.squeeze.simulate` with its
numerics hooks: ``mesh`` (option c), ``fe_factory`` (:class:`ArtifactSqueezeFE`, which subclasses
:class:`fiberflow.fem.squeeze.SqueezeFE` and overrides :meth:`solve` for the lag, option a),
``D_init`` (option b) and ``integrator="euler"`` (``forward_euler``; otherwise the second-order
Adams-Bashforth node update, started by the explicit midpoint rule), so that everything except
the named practice is the consistent code path.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..closures import closure as _closure
from ..closures import closure_name
from ..tensors import check_orientation, to_mandel4
from ..viscosity import IISO, ShearThinning, get_model
from . import squeeze as _sq
from .mesh import CylinderMesh, cylinder_mesh

Array = NDArray[np.float64]
RateField = str | Array | Callable[[Array], Array] | None

__all__ = [
    "ArtifactOptions",
    "ArtifactSqueezeFE",
    "INITIAL_FIELDS",
    "InitialResponse",
    "NONLINEAR_METHODS",
    "build_fe",
    "initial_response",
    "is_iiso",
    "artifact_mesh",
    "element_centroids",
    "jitter_mesh",
    "mode2_rates",
    "noisy_rates",
    "non_circularity",
    "simulate_artifacts",
]

#: Named initial rate fields of option (b).
INITIAL_FIELDS: tuple[str, ...] = ("consistent", "rest", "tensorial", "newtonian")
EQUIBIAXIAL = np.diag([0.5, 0.5, -1.0])
#: Consistent nonlinear solvers of :class:`ArtifactSqueezeFE`.
NONLINEAR_METHODS: tuple[str, ...] = ("anderson", "picard-newton")


def _anderson_update(xs: list[Array], fs: list[Array]) -> Array:
    """Anderson mixing of the Picard images ``xs`` with residuals ``fs`` (latest last)."""
    if len(fs) < 2:
        return xs[-1]
    dF = np.column_stack([fs[i + 1] - fs[i] for i in range(len(fs) - 1)])
    dX = np.column_stack([xs[i + 1] - xs[i] for i in range(len(xs) - 1)])
    gamma, *_ = np.linalg.lstsq(dF, fs[-1], rcond=None)
    return xs[-1] - dX @ gamma


@dataclass(frozen=True)
class ArtifactOptions:
    """Which artifact-producing practices to switch on (all off: the consistent solution).

    lagged: (a) IISO viscosity from the previous solve's element rates, fixed during the solve.
    initial_velocity: (b) see the module docstring; ``None`` or ``"consistent"``: the default.
    jitter: (c) node jitter amplitude as a fraction of the local spacing, in ``[0, 0.35]``.
    seed: random seed of the jitter.
    forward_euler: first-order (forward Euler) update of the nodes and the orientation with the
        velocity of the step's start, as explicit codes do, instead of the second-order
        Adams-Bashforth/midpoint update of ``SqueezeFE`` (with the midpoint start, the very first
        lagged velocity moves no node; forward Euler moves them with it).
    """

    lagged: bool = False
    initial_velocity: RateField = None
    jitter: float = 0.0
    seed: int = 0
    forward_euler: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.jitter <= 0.35:
            raise ValueError(
                f"jitter must lie in [0, 0.35] (fraction of the element size; larger values can "
                f"invert elements), got {self.jitter!r}"
            )
        iv = self.initial_velocity
        if isinstance(iv, str) and iv not in INITIAL_FIELDS:
            raise ValueError(f"initial_velocity must be one of {INITIAL_FIELDS}, got {iv!r}")

    @property
    def label(self) -> str:
        """Short tag, e.g. ``lag+tensorial+jitter0.2``; ``consistent`` when all are off."""
        parts = []
        if self.lagged:
            parts.append("lag")
        iv = self.initial_velocity
        if iv is not None and not (isinstance(iv, str) and iv == "consistent"):
            parts.append(iv if isinstance(iv, str) else "user-field")
        if self.jitter > 0:
            parts.append(f"jitter{self.jitter:g}")
        if self.forward_euler:
            parts.append("euler")
        return "+".join(parts) or "consistent"


# ------------------------------------------------------------------------------------ meshes
def jitter_mesh(cm: CylinderMesh, amplitude: float, seed: int = 0) -> CylinderMesh:
    """Randomly displace the nodes of ``cm`` (option c), keeping the geometry.

    Interior nodes move in plane by up to ``amplitude * maxh`` (uniform in a disk) and through the
    height by up to ``amplitude * height / layers``; rim nodes move only along the circle (by an
    angle of up to ``amplitude * maxh / r0``) and nodes on the plates or the midplane keep their
    height. Returns a new :class:`CylinderMesh` (same vertex numbering, so ``rings`` stay valid).
    """
    from ngsolve import Mesh

    if amplitude == 0.0:
        return cm
    ng = cm.mesh.ngmesh
    xyz = ng.Coordinates()  # a view on netgen's points: writes go through
    rng = np.random.default_rng(seed)
    n = len(xyz)
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    tol = 1e-9 * max(cm.r0, cm.height)
    rim = np.abs(r - cm.r0) < 1e-7 * cm.r0
    flat = (np.abs(xyz[:, 2]) < tol) | (np.abs(xyz[:, 2] - cm.height) < tol)
    rho = amplitude * cm.maxh * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0.0, 2.0 * np.pi, size=n)
    dz = rng.uniform(-1.0, 1.0, size=n) * amplitude * cm.height / max(cm.layers, 1)
    dang = rng.uniform(-1.0, 1.0, size=n) * amplitude * cm.maxh / cm.r0
    new = xyz.copy()
    inner = ~rim
    new[inner, 0] += rho[inner] * np.cos(phi[inner])
    new[inner, 1] += rho[inner] * np.sin(phi[inner])
    ang = np.arctan2(xyz[rim, 1], xyz[rim, 0]) + dang[rim]
    new[rim, 0], new[rim, 1] = cm.r0 * np.cos(ang), cm.r0 * np.sin(ang)
    new[~flat, 2] += dz[~flat]
    xyz[:] = new
    mesh = Mesh(ng)
    return CylinderMesh(mesh, cm.h0, cm.r0, cm.symmetric, cm.maxh, cm.layers, cm.kind, cm.rings)


def artifact_mesh(
    h0: float,
    r0: float,
    maxh: float,
    *,
    layers: int | None = None,
    symmetric: bool = True,
    kind: str = "layered",
    jitter: float = 0.0,
    seed: int = 0,
) -> CylinderMesh:
    """:func:`fiberflow.fem.mesh.cylinder_mesh` followed by :func:`jitter_mesh`."""
    cm = cylinder_mesh(h0, r0, maxh, layers=layers, symmetric=symmetric, kind=kind)
    return jitter_mesh(cm, jitter, seed)


def element_centroids(mesh: Any) -> Array:
    """Element centroids (ne, 3) of an NGSolve mesh, in its current (deformed) configuration."""
    from ngsolve import L2, GridFunction, x, y, z

    g = GridFunction(L2(mesh, order=0, dim=3))
    g.Set((x, y, z))
    return g.vec.FV().NumPy().reshape(mesh.ne, 3).copy()


# ------------------------------------------------------------------ user-supplied rate fields
def noisy_rates(amplitude: float = 0.5, seed: int = 1) -> Callable[[Array], Array]:
    """An initial rate field for option (b): the equibiaxial rate of lubricated squeeze plus a
    seeded random deviatoric perturbation of relative size ``amplitude`` in every element."""

    def rates(centroids: Array) -> Array:
        rng = np.random.default_rng(seed)
        X = rng.standard_normal((len(centroids), 3, 3))
        X = 0.5 * (X + np.swapaxes(X, 1, 2))
        X -= np.eye(3) * (np.trace(X, axis1=1, axis2=2)[:, None, None] / 3.0)
        return EQUIBIAXIAL + amplitude * X / np.sqrt(3.0)

    return rates


def mode2_rates(
    amplitude: float = 0.5, angle: float = np.pi / 4, height: float = 3.0, r0: float = 30.0
) -> Callable[[Array], Array]:
    """An initial rate field for option (b) that carries orientation-informed anisotropy and
    varies in space: ``D = D_eq + amplitude (2 z / height - 1) (r / r0)^2 cos 2(phi - angle) P``,
    ``P = R(angle) diag(1, -1, 0) R^T`` (planar extension along the fibers for ``angle`` the fiber
    direction), ``D_eq = diag(1/2, 1/2, -1)``. ``height`` is the meshed height (half the sample
    when the mesh is symmetric).

    For lubricated squeeze an initial field whose IISO viscosity does not depend on ``z`` cannot
    do anything: with slip plates and any scalar viscosity ``eta(x1, x2)`` the homogeneous
    equibiaxial flow is exact (``div(2 eta D) = 2 D grad eta = grad(epsdot eta)`` for
    ``D = epsdot diag(1/2, 1/2, -1)``, and ``p = epsdot eta`` makes the rim traction free); this
    field therefore varies through the height as well as around the rim.
    """
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    P = R @ np.diag([1.0, -1.0, 0.0]) @ R.T

    def rates(centroids: Array) -> Array:
        x, y, z = centroids.T
        phi = np.arctan2(y, x)
        f = (2.0 * z / height - 1.0) * (x * x + y * y) / r0**2 * np.cos(2.0 * (phi - angle))
        return EQUIBIAXIAL + amplitude * f[:, None, None] * P

    return rates


# --------------------------------------------------------------------------------- the solver
class ArtifactSqueezeFE(_sq.SqueezeFE):
    """:class:`~fiberflow.fem.squeeze.SqueezeFE` with the lagged IISO viscosity of option (a).

    With ``lagged`` the secant ``2 eta_iiso(D_prev) Idev`` (Favaloro et al. 2018; paper eq. 8)
    is built from the rates ``D_prev`` of the previous solve (``D_guess``) and one linear Stokes
    solve is made; the returned rates become the next step's ``D_prev``. Otherwise the
    consistent Picard/Newton iteration of the base class runs.
    """

    def __init__(self, cm: CylinderMesh, vm: Any, *, lagged: bool = False,
                 nonlinear_method: str = "anderson", anderson_depth: int = 5,
                 **kwargs: Any) -> None:  # fmt: skip
        super().__init__(cm, vm, **kwargs)
        if nonlinear_method not in NONLINEAR_METHODS:
            raise ValueError(
                f"nonlinear_method must be one of {NONLINEAR_METHODS}, got {nonlinear_method!r}"
            )
        self.lagged = bool(lagged)
        self.method, self.depth = nonlinear_method, int(anderson_depth)

    def _nonlinear(self, A: Array, w: float, D: Array, step: int, t0: float):
        """Consistent IISO rates: ``"picard-newton"`` is the base class's iteration;
        ``"anderson"`` is Picard (secant viscosity from the element rates, one linear solve per
        iteration) on the element rates, accelerated by Anderson mixing (Anderson 1965, J. ACM
        12:547; Walker & Ni 2011, SIAM J. Numer. Anal. 49:1715). Plain Picard contracts by only
        about 0.9 per solve for no-slip IISO at beta = 99 and the undamped Newton step diverged on
        coarse meshes; Anderson mixing needs neither a tangent nor a line search."""
        if self.method == "picard-newton":
            return super()._nonlinear(A, w, D, step, t0)
        ne, hist = self.ne, []
        xs: list[Array] = []
        fs: list[Array] = []
        x = D.reshape(-1).copy()
        for k in range(self.max_nonlinear):
            phi = self._picard_map(A, w, x.reshape(ne, 3, 3), step).reshape(-1)
            f = phi - x
            change = float(np.linalg.norm(f) / max(np.linalg.norm(phi), 1e-300))
            hist.append(change)
            if not np.isfinite(change):
                raise _sq.NonFiniteError(step, "non-finite velocity in the nonlinear iteration")
            if change < self.nl_tol:
                self.last_history = hist
                return k + 1, phi.reshape(ne, 3, 3), time.perf_counter() - t0
            xs, fs = (xs + [phi])[-(self.depth + 1):], (fs + [f])[-(self.depth + 1):]
            x = _anderson_update(xs, fs)
        raise _sq.NonlinearSolveError(
            step,
            f"Anderson-Picard iteration not converged in {self.max_nonlinear} solves (relative "
            f"change of D: {', '.join(f'{h:.2e}' for h in hist)}; tol {self.nl_tol})",
        )

    def _picard_map(self, A: Array, w: float, D: Array, step: int) -> Array:
        """One Picard map: secant viscosity from ``D``, linear solve, new element rates."""
        self.S.set_viscosity(self.viscosity(A, D))
        try:
            self.S.solve(w)
        except _sq.SolverError as e:
            raise _sq.NonFiniteError(step, f"linear solver: {e}") from e
        L = self.element_L()
        return 0.5 * (L + np.swapaxes(L, 1, 2))

    def solve(self, A: Array, w: float, D_guess: Array, step: int) -> tuple[int, Array, float]:
        if not (self.lagged and self.nonlinear) or w == 0.0:
            return super().solve(A, w, D_guess, step)
        t0 = time.perf_counter()
        D = self._picard_map(A, w, D_guess, step)
        self.last_history = []
        return 1, D, time.perf_counter() - t0

    def rates_of(self, model: Any, A: Array, w: float) -> Array:
        """Element rates of another (linear) ``model`` at plate speed ``w`` (option b)."""
        AA = _closure(A, self.closure, validate=False)
        V = np.broadcast_to(to_mandel4(model.viscosity_tensor(AA)), (self.ne, 6, 6))
        self.S.set_viscosity(np.ascontiguousarray(V))
        self.S.solve(w)
        L = self.element_L()
        return 0.5 * (L + np.swapaxes(L, 1, 2))


def _initial_rates(fe: ArtifactSqueezeFE, vm: Any, A: Array, seed: RateField) -> Array:
    """The element rates (ne, 3, 3) the first viscosity evaluation sees (option b)."""
    ne = fe.ne
    if seed is None or (isinstance(seed, str) and seed == "consistent"):
        return np.broadcast_to(EQUIBIAXIAL, (ne, 3, 3)).copy()
    if isinstance(seed, str):
        if seed == "rest":
            return np.zeros((ne, 3, 3))
        eta = vm.eta if not isinstance(vm.eta, ShearThinning) else fe.eta_ref
        other = get_model(seed, eta=eta, beta=getattr(vm, "beta", 99.0))
        w = 0.5 if fe.cm.symmetric else 1.0
        return fe.rates_of(other, A, w)
    D = np.asarray(seed(element_centroids(fe.mesh)) if callable(seed) else seed, dtype=float)
    if D.shape != (ne, 3, 3):
        raise ValueError(f"initial_velocity rates must have shape ({ne}, 3, 3), got {D.shape}")
    if not np.all(np.isfinite(D)):
        raise ValueError("initial_velocity rates contain NaN or Inf")
    return 0.5 * (D + np.swapaxes(D, 1, 2))


# --------------------------------------------------------------------------------- the driver
def simulate_artifacts(
    A0: ArrayLike,
    model: Any = "iiso",
    options: ArtifactOptions | None = None,
    *,
    beta: float | None = None,
    eta: Any = None,
    compression: float = 0.1,
    bc: str = "slip",
    maxh: float | None = None,
    layers: int | None = None,
    symmetric: bool = True,
    mesh_kind: str = "layered",
    n_steps: int | None = None,
    ramp: float = 0.0,
    plate_speed: float = 1.0,
    xi: float = 1.0,
    Ci: float = 0.01,
    closure: str = "IBOF",
    h0: float = 6.0,
    r0: float = 30.0,
    orientation_model: str | None = "folgar_tucker",
    solver: str = "direct",
    graddiv: float = 100.0,
    friction: float = 1e-6,
    nl_tol: float = 1e-7,
    max_nonlinear: int = 40,
    picard_steps: int = 2,
    nonlinear_method: str = "anderson",
    linear_tol: float = 1e-10,
    min_jacobian: float = 0.05,
    out: str | Path | None = None,
    progress: bool = False,
) -> _sq.FEResult:
    """A squeeze run of :func:`fiberflow.fem.squeeze.simulate` with the artifact ``options``.

    Parameters as :func:`~fiberflow.fem.squeeze.simulate` (mm, s, Pa s; ``n_steps`` uniform in
    compression, default 1 % per step; ``ramp`` defaults to 0 here so the first step already runs
    at full speed). ``nonlinear_method``: the consistent iteration (``"anderson"``:
    Anderson-mixed Picard, default; ``"picard-newton"``: the base class's). Returns its
    :class:`~fiberflow.fem.squeeze.FEResult`; ``info["artifacts"]`` records the options. Raises
    ``ValueError`` for bad input and the :class:`~fiberflow.fem.squeeze.SimulationError`
    family when a run fails.
    """
    opts = options or ArtifactOptions()
    vm = _sq._model(model, eta, beta)
    A0 = check_orientation(np.asarray(A0, dtype=float), name="A0")
    _check_inputs(A0, compression, bc, symmetric, ramp)
    maxh = maxh if maxh is not None else _default_maxh(bc)
    cm = artifact_mesh(h0, r0, maxh, layers=layers, symmetric=symmetric, kind=mesh_kind,
                       jitter=opts.jitter, seed=opts.seed)  # fmt: skip
    iv = opts.initial_velocity
    consistent = iv is None or (isinstance(iv, str) and iv == "consistent")
    r = _sq.simulate(
        A0, vm, compression=compression, xi=xi, Ci=Ci, closure=closure, h0=h0, r0=r0, bc=bc,
        symmetric=symmetric, n_steps=n_steps or max(1, math.ceil(compression / 0.01)),
        plate_speed=plate_speed, ramp=ramp, orientation_model=orientation_model, solver=solver,
        graddiv=graddiv, friction=friction, nl_tol=nl_tol, max_nonlinear=max_nonlinear,
        picard_steps=picard_steps, linear_tol=linear_tol, min_jacobian=min_jacobian, out=out,
        progress=progress, mesh=cm,
        fe_factory=partial(ArtifactSqueezeFE, lagged=opts.lagged,
                           nonlinear_method=nonlinear_method),
        D_init=None if consistent else (lambda fe, A: _initial_rates(fe, vm, A, iv)),
        integrator="euler" if opts.forward_euler else "ab2",
    )  # fmt: skip
    r.info["artifacts"] = _options_record(opts)
    return r


def _default_maxh(bc: str) -> float:
    return 10.0 if bc == "slip" else 6.0


def build_fe(
    vm: Any,
    opts: ArtifactOptions,
    *,
    bc: str,
    maxh: float | None,
    layers: int | None,
    symmetric: bool,
    mesh_kind: str,
    closure: str,
    h0: float,
    r0: float,
    plate_speed: float,
    **solver_kw: Any,
) -> ArtifactSqueezeFE:
    """The mesh (option c) and the solver (option a) of one run; ``maxh`` defaults to 10 mm
    (slip) or 6 mm (no-slip)."""
    maxh = maxh if maxh is not None else _default_maxh(bc)
    cm = artifact_mesh(h0, r0, maxh, layers=layers, symmetric=symmetric, kind=mesh_kind,
                       jitter=opts.jitter, seed=opts.seed)  # fmt: skip
    solver_kw.setdefault("orientation", _advance(None, closure, 1.0, 0.0))
    return ArtifactSqueezeFE(cm, vm, lagged=opts.lagged, bc=bc, closure=closure,
                             eta_ref=_eta_ref(vm, plate_speed, h0), **solver_kw)  # fmt: skip


@dataclass(frozen=True)
class InitialResponse:
    """The flow of the undeformed cylinder at full plate speed (one solve, no time stepping).

    ``force`` (N) on the top plate; ``ellipse_rate = d(a/b)/dc`` at ``c = 0`` from the rim's
    radial velocity on the midplane (or bottom) ring, ``u_r(phi) ~ U0 + U2 cos 2(phi - phi2)``:
    ``a/b - 1 ~ 2 U2 t / r0`` and ``dc/dt = w / h0``, so ``ellipse_rate = 2 U2 h0 / (r0 w)``;
    ``phi2`` (rad) the direction of fastest growth; ``solves`` the linear solves it took;
    ``ne``/``ndof`` the mesh size; ``seconds`` the wall time; ``rates`` (ne, 3, 3) the element
    rates ``D`` (1/s) and ``volumes`` (ne,) the element volumes (mm^3), for pointwise checks such
    as the Legendre-Hadamard value (:mod:`fiberflow.ellipticity`).
    """

    force: float
    ellipse_rate: float
    phi2: float
    solves: int
    ne: int
    ndof: int
    layers: int
    seconds: float
    rates: Array = field(repr=False, default_factory=lambda: np.zeros((0, 3, 3)))
    volumes: Array = field(repr=False, default_factory=lambda: np.zeros(0))

    def summary(self) -> dict[str, float | int]:
        """The scalar fields (for JSON)."""
        return {k: getattr(self, k) for k in ("force", "ellipse_rate", "phi2", "solves", "ne",
                                               "ndof", "layers", "seconds")}  # fmt: skip


def initial_response(
    A0: ArrayLike,
    model: Any = "iiso",
    options: ArtifactOptions | None = None,
    *,
    beta: float | None = None,
    eta: Any = None,
    bc: str = "noslip",
    maxh: float | None = None,
    layers: int | None = None,
    symmetric: bool = True,
    mesh_kind: str = "layered",
    closure: str = "IBOF",
    h0: float = 6.0,
    r0: float = 30.0,
    plate_speed: float = 1.0,
    **solver_kw: Any,
) -> InitialResponse:
    """Force and initial ellipse growth rate of the undeformed sample, for mesh studies.

    The cheapest measure of a spurious ellipse: it needs one (nonlinear) solve per mesh instead of
    a time integration. With ``options.lagged`` the viscosity comes from
    ``options.initial_velocity`` (one linear solve). Keyword arguments go to
    :class:`ArtifactSqueezeFE` (``nl_tol``, ``max_nonlinear``, ``nonlinear_method``, ...).
    """
    t0 = time.perf_counter()
    opts = options or ArtifactOptions()
    vm = _sq._model(model, eta, beta)
    A0 = check_orientation(np.asarray(A0, dtype=float), name="A0")
    _check_inputs(A0, 0.5, bc, symmetric, 0.0)
    kw = {"solver": "direct", "graddiv": 100.0, "friction": 1e-6, "nl_tol": 1e-7,
          "max_nonlinear": 60, "picard_steps": 2, "linear_tol": 1e-10, "min_jacobian": 0.05,
          "nonlinear_method": "anderson"} | solver_kw  # fmt: skip
    fe = build_fe(vm, opts, bc=bc, maxh=maxh, layers=layers, symmetric=symmetric,
                  mesh_kind=mesh_kind, closure=closure_name(closure), h0=h0, r0=r0,
                  plate_speed=plate_speed, **kw)  # fmt: skip
    A = np.broadcast_to(A0, (fe.ne, 3, 3)).copy()
    w = plate_speed / 2.0 if fe.cm.symmetric else plate_speed
    its, D, _ = fe.solve(A, w, _initial_rates(fe, vm, A, opts.initial_velocity), 0)
    force = fe.top_force()  # full-sample force at plate_speed (as FEResult.force)
    U2, phi2 = _rim_mode2(fe)
    rate = 2.0 * U2 * h0 / (r0 * plate_speed)
    return InitialResponse(force, rate, phi2, its, fe.ne, fe.S.ndof, fe.cm.layers,
                           time.perf_counter() - t0, D, fe.element_volumes())  # fmt: skip


def _rim_mode2(fe: ArtifactSqueezeFE) -> tuple[float, float]:
    """Amplitude ``U2`` (mm/s) and phase of the ``cos 2 phi`` mode of the rim's radial velocity."""
    rings = fe.cm.rings
    idx = rings["mid"] if "mid" in rings else rings[fe.cm.bottom_name]
    u = fe.S.up.components[0].vec.FV().NumPy()
    n1 = len(u) // 3
    xy = fe.vertex_positions(idx)[:, :2]
    phi = np.arctan2(xy[:, 1], xy[:, 0])
    ur = u[idx] * np.cos(phi) + u[n1 + idx] * np.sin(phi)
    M = np.column_stack([np.ones_like(phi), np.cos(2 * phi), np.sin(2 * phi)])
    c, *_ = np.linalg.lstsq(M, ur, rcond=None)
    return float(np.hypot(c[1], c[2])), float(0.5 * np.arctan2(c[2], c[1]))


def _check_inputs(A0: Array, compression: float, bc: str, symmetric: bool, ramp: float) -> None:
    if A0.shape != (3, 3):
        raise ValueError(f"A0 must be one (3, 3) orientation tensor, got shape {A0.shape}")
    if not 0.0 < compression < 1.0:
        raise ValueError(f"compression must lie in (0, 1), got {compression!r}")
    if bc not in ("slip", "noslip"):
        raise ValueError(f"bc must be 'slip' or 'noslip', got {bc!r}")
    if symmetric and (abs(A0[0, 2]) > 1e-12 or abs(A0[1, 2]) > 1e-12):
        raise ValueError("symmetric=True needs e3 principal in A0 (A13 = A23 = 0)")
    if not 0.0 <= ramp < 1.0:
        raise ValueError(f"ramp must lie in [0, 1), got {ramp!r}")


def _advance(model: str | None, key: str, xi: float, Ci: float) -> Callable:
    from .. import orientation as _orientation

    def advance(A: Array, L: Array, dt: float) -> Array:
        if model in (None, "none"):
            return A
        return np.asarray(_orientation.step(A, L, dt, model, key, xi=xi, Ci=Ci), dtype=float)

    return advance


def _eta_ref(vm: Any, plate_speed: float, h0: float) -> float:
    if not isinstance(vm.eta, ShearThinning):
        return float(vm.eta)
    return float(np.asarray(vm.eta_at(EQUIBIAXIAL * plate_speed / h0)))


def _options_record(opts: ArtifactOptions) -> dict[str, Any]:
    d = asdict(opts)
    iv = opts.initial_velocity
    d["initial_velocity"] = iv if (iv is None or isinstance(iv, str)) else "user-field"
    d["label"] = opts.label
    return d


# ---------------------------------------------------------------------------------- measures
def non_circularity(result: _sq.FEResult) -> Array:
    """``a/b - 1`` of the midplane outline at every output step (0 for a circle).

    The outline is the rim nodes fitted by :func:`fiberflow.fem.output.fit_ellipse`.
    """
    return result.axis_ratio - 1.0


def is_iiso(model: Any) -> bool:
    """Whether ``model`` (a name or a model object) is the IISO law."""
    return (isinstance(model, str) and model.lower() == "iiso") or isinstance(model, IISO)
