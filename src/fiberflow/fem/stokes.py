"""Incompressible Stokes flow with a per-element anisotropic viscosity (Taylor-Hood P2/P1, NGSolve).

Weak form (quasi-static, no inertia, no body force; paper eq. 4 with ``sigma = -p I + tau``):
find ``u in V_D`` (P2), ``p in Q`` (P1) with, for all ``(v, q)``,

    int V_e[eps(u)] : eps(v) + gamma div(u) div(v) - p div(v) - q div(u) dx
        + kappa int_plates u_t . v_t ds = 0,

``V_e`` the viscosity (fourth-order, minor-symmetric) stored per element as a 6x6 Mandel matrix
(36 components of an L2 order-0 GridFunction; Mandel 1965, so that ``V[eps] : eps`` is a plain
matrix-vector product; the in-plane 3x3 block in 2D plane strain), ``gamma`` a grad-div
stabilization (Olshanskii & Reusken 2004; it also makes block-diagonal preconditioning work at
``beta = 99``, docs/theory.md section 8) and ``kappa`` the tangential (Navier) friction of the
boundary conditions that have one (:mod:`fiberflow.fem.boundaries`): physical plate friction, or a
tiny one on slip plates that removes the in-plane rigid null modes (two translations and the
rotation about ``e3``; docs/theory.md section 8). Dirichlet data per region and component come
from the boundary conditions. Taylor-Hood stability: Boffi (1997), SIAM J. Numer. Anal. 34:664.

Solvers:

* ``"direct"``: a sparse LU or ``L D L^T`` of the whole saddle-point matrix (also for a
  non-symmetric Newton tangent): MKL PARDISO when the ``mkl`` wheel is installed (``direct=``;
  :class:`~fiberflow.fem.pardiso.FreeDofSolver`: the symbolic analysis once per sparsity
  pattern, which the mesh topology fixes for a whole run, a numeric factorization per matrix;
  symmetric indefinite for a symmetric viscosity, nonsymmetric for a Newton tangent), NGSolve's
  UMFPACK otherwise.
* ``"iterative"``: block-diagonal preconditioned MinRes (Silvester & Wathen 1994, SIAM J. Numer.
  Anal. 31:1352) with a sparse-Cholesky velocity block and the pressure mass matrix weighted by
  ``1 / (2 eta_e + gamma)`` (element-wise effective viscosity); it needs a symmetric viscosity
  (a non-symmetric Newton tangent needs ``"direct"``).
  The Cholesky factor is reused over Picard/Newton iterations and time steps and rebuilt when the
  iteration count climbs above ``rebuild_iterations`` (docs/theory.md section 8). The velocity
  factor is MKL PARDISO (METIS ordering, :mod:`fiberflow.fem.pardiso`) when the ``mkl`` wheel is
  installed, NGSolve's ``sparsecholesky`` otherwise (``factor=``). The Krylov operator is applied
  block-wise from the velocity block (lower triangle only) and the divergence matrix, so the
  iterative path never assembles the whole saddle-point matrix: less than half the matrix memory.
* under MPI, ``preconditioner="schwarz"``: the same MinRes with the velocity block preconditioned
  by two-level additive Schwarz, one subdomain per rank (:mod:`fiberflow.fem.parallel`), instead
  of factored whole on rank 0.
* in serial runs, ``preconditioner="twolevel"``: the velocity block preconditioned by a two-level
  cycle in the polynomial degree that factors only its P1 (vertex) part
  (:mod:`fiberflow.fem.twolevel`): more MinRes iterations, a fraction of the memory, for meshes
  whose velocity factor does not fit.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import pardiso
from .boundaries import BoundaryCondition, dirichlet_regions, friction_terms
from .errors import SolverError

__all__ = ["COUPLING_BONUS_ORDER", "MEAN_BONUS_ORDER", "PLANE", "SolveInfo", "StokesSolver",
           "SolverError", "mandel_strain", "mandel_strain_2d"]

SQ2 = float(np.sqrt(2.0))
#: ``2 Idev`` as a 6x6 Mandel matrix: ``2 (I - 1 1^T / 3)`` on the normal components, 2 on the
#: shear ones.
ISO_DEV = np.diag([2.0] * 6)
ISO_DEV[:3, :3] -= 2.0 / 3.0
#: ``Vm`` counts as isotropic (:meth:`StokesSolver.set_viscosity`) within this fraction of its
#: largest entry: round-off of the models' ``2 eta Idev`` (a few ulps).
ISO_TOL = 1e-14
#: Mandel rows/columns of the in-plane components (11, 22, 12) of a 6x6 Mandel matrix.
PLANE = np.array([0, 1, 5])
#: Above this many DOFs ``solver="auto"`` picks the iterative solver.
AUTO_DIRECT_MAX_DOFS = 120_000
#: NGSolve integrates the compound (velocity x pressure) form one order higher than forms on
#: one space; the blocks get this bonus so that the block operator of the iterative solver is
#: the assembled compound matrix (tested), also on curved (deformed) elements.
BLOCK_BONUS_ORDER = 1
#: The iterative solver's preconditioners (``preconditioner=``, see :class:`StokesSolver`).
PRECONDITIONERS = ("factor", "schwarz", "twolevel")
#: With the Schwarz or two-level preconditioner the factors are rebuilt when a solve takes more
#: than this many times the iterations of the first solve after the last build (their iteration
#: counts lie far above ``rebuild_iterations``; what signals a stale preconditioner is growth).
SCHWARZ_REBUILD_GROWTH = 1.5
#: Below this many DOFs the solver runs single-threaded (no TaskManager).
THREADS_MIN_DOFS = 20_000
#: Quadrature bonus of the element-mean strain map (:meth:`StokesSolver.mean_strain_map`): with
#: it the map reproduces the flow's ``L2(order=0).Set(Grad(u), bonus_intorder=2)`` to round-off,
#: also on curved elements (tests/test_fem_newton.py).
MEAN_BONUS_ORDER = 1
#: Quadrature bonus of the mean-strain coupling form (:meth:`StokesSolver.coupling_blocks`):
#: with it the form integrates as the compound form of the residual does (tested against finite
#: differences of the residual on curved elements).
COUPLING_BONUS_ORDER = 2


@dataclass
class SolveInfo:
    """Statistics of one linear solve."""

    iterations: int = 0
    seconds: float = 0.0
    assembly_seconds: float = 0.0
    refactored: bool = False
    kind: str = "direct"
    history: list[int] = field(default_factory=list)


def mandel_strain(u):
    """Mandel vector of ``eps(u) = sym(grad u)``: ``(e11, e22, e33, s2 e23, s2 e13, s2 e12)``."""
    from ngsolve import CF, Grad

    G = Grad(u)
    return CF(
        (
            G[0, 0],
            G[1, 1],
            G[2, 2],
            (G[1, 2] + G[2, 1]) / SQ2,
            (G[0, 2] + G[2, 0]) / SQ2,
            (G[0, 1] + G[1, 0]) / SQ2,
        )
    )


def mandel_strain_2d(u):
    """In-plane Mandel vector ``(e11, e22, sqrt2 e12)`` of ``eps(u)``."""
    from ngsolve import CF, Grad

    G = Grad(u)
    return CF((G[0, 0], G[1, 1], (G[0, 1] + G[1, 0]) / SQ2))


class StokesSolver:
    """Assemble and solve the Stokes problem on any mesh for a given per-element viscosity.

    Parameters
    ----------
    mesh: the NGSolve mesh (2D: plane strain in the ``(x, y)`` plane; 3D).
    conditions: the boundary conditions (:mod:`fiberflow.fem.boundaries`); they decide the
        Dirichlet components per region, the Dirichlet data and the friction terms.
    dim: 2 or 3 (the mesh's dimension).
    eta_ref: a reference viscosity (Pa s) for ``gamma``.
    graddiv: ``gamma = graddiv * eta_ref`` (default 100, docs/theory.md section 8).
    solver: ``"direct"``, ``"iterative"`` or ``"auto"`` (direct below
        :data:`AUTO_DIRECT_MAX_DOFS`).
    factor: the iterative solver's velocity-block factorization: ``"pardiso"`` (MKL, needs the
        ``mkl`` wheel), ``"sparsecholesky"`` (NGSolve) or ``"auto"`` (PARDISO when available).
    direct: the direct solver's factorization: ``"pardiso"`` (MKL), ``"umfpack"`` (NGSolve) or
        ``"auto"`` (PARDISO when available); serial runs (under MPI ``"masterinverse"``).
    preconditioner: the iterative solver's velocity preconditioner: ``"factor"`` (the block
        factored whole; under MPI gathered to rank 0: ``masterinverse``), ``"schwarz"`` (MPI, no
        gather: two-level additive Schwarz with one subdomain per rank,
        :class:`~fiberflow.fem.parallel.SchwarzPreconditioner`; the small pressure mass matrix
        is still factored on rank 0; a serial run has one subdomain and factors the block whole)
        or ``"twolevel"`` (serial: only the P1 part factored, with ``factor``,
        :class:`~fiberflow.fem.twolevel.TwoLevelPreconditioner`).
    """

    def __init__(
        self,
        mesh,
        conditions: Sequence[BoundaryCondition],
        *,
        dim: int = 3,
        eta_ref: float = 1.0,
        graddiv: float = 100.0,
        solver: str = "auto",
        tol: float = 1e-10,
        maxiter: int = 500,
        rebuild_iterations: int = 40,
        threads: bool = True,
        factor: str = "auto",
        direct: str = "auto",
        preconditioner: str = "factor",
    ) -> None:
        from ngsolve import H1, L2, GridFunction, VectorH1

        if dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got {dim!r}")
        self.mesh, self.dim, self.conditions = mesh, dim, tuple(conditions)
        self.eta_ref = float(eta_ref)
        self.gamma = float(graddiv) * self.eta_ref
        regions = dirichlet_regions(self.conditions, dim)
        names = ("dirichletx", "dirichlety", "dirichletz")[:dim]
        self.V = VectorH1(mesh, order=2, **dict(zip(names, regions, strict=True)))
        self.Q = H1(mesh, order=1)
        self.X = self.V * self.Q
        self.nm = 6 if dim == 3 else 3  # Mandel size
        self.W = L2(mesh, order=0, dim=self.nm * self.nm)
        self.visc = GridFunction(self.W)  # Mandel matrix per element, row-major
        self.up = GridFunction(self.X)
        self.parallel = mesh.comm.size > 1  # a distributed mesh (MPI)
        self.ndof = self.X.ndofglobal  # = X.ndof in serial runs
        if solver == "auto":
            solver = "direct" if self.ndof <= AUTO_DIRECT_MAX_DOFS else "iterative"
        if solver not in ("direct", "iterative"):
            raise ValueError(f"solver must be 'direct', 'iterative' or 'auto', got {solver!r}")
        self.solver = solver
        self.tol, self.maxiter, self.rebuild_iterations = tol, maxiter, rebuild_iterations
        self.threads = threads
        self.preconditioner = _preconditioner_kind(preconditioner)
        if self.parallel and self.preconditioner == "twolevel":
            raise ValueError("preconditioner='twolevel' runs serially (its block smoother is not "
                             "distributed); under MPI use 'schwarz' or 'factor'")
        # ``factor=`` applies to serial runs; under MPI the blocks are gathered (masterinverse)
        kind = _mkl_choice("factor", factor, "sparsecholesky")
        self.factor = self._block_inverse() if self.parallel else kind
        self.direct = "masterinverse" if self.parallel else _mkl_choice("direct", direct, "umfpack")
        self._lu: pardiso.FreeDofSolver | None = None  # the PARDISO direct solver, kept
        self._pre = self._Ainv = None  # cached preconditioner and its velocity factor
        self._lifts: dict = {}
        self.loads: list = []  # LinearForms on X added to the right-hand side (mold contact)
        self._tangent: dict = {}  # forms and matrix positions of the consistent Newton tangent
        self.residual_scale = 0.0  # norm of the last residual with its Dirichlet rows
        self.deformation = None  # the mesh displacement (GridFunction) of a Lagrangian flow
        self.factor_seconds = 0.0  # wall time of the last preconditioner build
        self.linear_iterations = 0  # Krylov iterations of all solves (1 per direct solve)
        self.factorizations = 0  # factorizations of all solves
        self._forms()

    # ----------------------------------------------------------------------------------- forms
    def strain(self, u):
        """Mandel vector of ``eps(u)`` (6 components in 3D, the in-plane 3 in 2D)."""
        return mandel_strain(u) if self.dim == 3 else mandel_strain_2d(u)

    def _viscosity_cf(self):
        return self.visc.Reshape((self.nm, self.nm))

    def _friction(self, u, v):
        """``sum kappa u_t . v_t ds`` over the walls with friction (``None`` if there are none)."""
        from ngsolve import CF, InnerProduct, ds

        form = None
        for (kappa, normal), region in friction_terms(self.conditions).items():
            tang = [c for c in range(self.dim) if c != normal]
            ut, vt = CF(tuple(u[c] for c in tang)), CF(tuple(v[c] for c in tang))
            term = kappa * InnerProduct(ut, vt) * ds(region)
            form = term if form is None else form + term
        return form

    def _forms(self) -> None:
        """Build the (compiled) bilinear forms; assembled on demand in :meth:`solve`."""
        from ngsolve import BilinearForm, InnerProduct, div, dx

        Vm, eps = self._viscosity_cf(), self.strain
        (u, p), (v, q) = self.X.TnT()
        a_uu = InnerProduct(Vm * eps(u), eps(v)) + self.gamma * div(u) * div(v)
        form = (a_uu - p * div(v) - q * div(u)).Compile() * dx
        fric = self._friction(u, v)
        if fric is not None:
            form += fric
        self.a = BilinearForm(self.X, symmetric=False)
        self.a += form
        self._a_terms = len(self.a.integrators)  # more: terms added (mold contact), no a_iso
        self._iso_forms(fric)
        # separate blocks for the iterative solver
        uu, vv = self.V.TnT()
        pp, qq = self.Q.TnT()
        a_v = (
            InnerProduct(Vm * eps(uu), eps(vv)) + self.gamma * div(uu) * div(vv)
        ).Compile() * dx(bonus_intorder=BLOCK_BONUS_ORDER)
        fric = self._friction(uu, vv)
        if fric is not None:
            a_v += fric
        # lower triangle only in serial runs; under MPI ``masterinverse`` of a symmetric-storage
        # matrix broke MinRes (500 iterations, no convergence) unless MKL was installed
        self.a_v = BilinearForm(self.V, symmetric=True, symmetric_storage=not self.parallel)
        self.a_v += a_v
        self.b = BilinearForm(trialspace=self.V, testspace=self.Q)
        self.b += -div(uu) * qq * dx(bonus_intorder=BLOCK_BONUS_ORDER)
        # the Mandel trace of an isotropic 2 eta Idev is 2 eta * 5 (3D), 2 eta * 7/3 (plane)
        tr = sum(Vm[i, i] for i in range(self.nm)) / (5.0 if self.dim == 3 else 7.0 / 3.0)
        self.m_p = BilinearForm(self.Q, symmetric=True)
        self.m_p += (1.0 / (tr + self.gamma)) * pp * qq * dx

    def _iso_forms(self, fric) -> None:
        """The compound form of an isotropic viscosity ``V_e = 2 eta_e Idev`` (IISO's secant,
        paper eq. 7; Newtonian): ``2 eta_e (eps(u) : eps(v) - div u div v / 3)`` (plane strain
        too: ``eps_33 = 0``), the same matrix as the Mandel form with ``V_e``, from one scalar
        per element instead of 36 components: about 1/3 of the assembly time (measured,
        ``benchmarks/paper_fem.py``). Used where :meth:`set_viscosity` finds ``Vm`` isotropic."""
        from ngsolve import L2, BilinearForm, Grad, GridFunction, InnerProduct, div, dx

        self.eta_iso = GridFunction(L2(self.mesh, order=0))
        (u, p), (v, q) = self.X.TnT()
        Eu, Ev = Grad(u), Grad(v)
        Eu, Ev = 0.5 * (Eu + Eu.trans), 0.5 * (Ev + Ev.trans)
        a_iso = 2.0 * self.eta_iso * (InnerProduct(Eu, Ev) - div(u) * div(v) / 3.0) + (
            self.gamma * div(u) * div(v) - p * div(v) - q * div(u))  # fmt: skip
        self.a_iso = BilinearForm(self.X, symmetric=False)
        self.a_iso += a_iso.Compile() * dx
        if fric is not None:
            self.a_iso += fric
        self.isotropic = False  # whether the viscosity last set is 2 eta_e Idev

    @property
    def form(self):
        """The compound bilinear form of the current viscosity: :attr:`a_iso` for an isotropic
        one (unless terms were added to :attr:`a`), :attr:`a` otherwise."""
        if self.isotropic and len(self.a.integrators) == self._a_terms:
            return self.a_iso
        return self.a

    def set_viscosity(self, Vm: NDArray[np.float64]) -> None:
        """Store per-element Mandel viscosity matrices ``Vm`` shaped ``(ne, 6, 6)`` (Pa s); a
        plane-strain solver keeps their in-plane block (11, 22, 12)."""
        Vm = np.asarray(Vm, dtype=float)
        if Vm.shape != (self.mesh.ne, 6, 6):
            raise ValueError(f"Vm must have shape ({self.mesh.ne}, 6, 6), got {Vm.shape}")
        eta = Vm[:, 5, 5] / 2.0  # 2 eta Idev has 2 eta at (12, 12) in Mandel
        dev = ISO_DEV[None] * eta[:, None, None]
        scale = float(np.abs(Vm).max()) if len(Vm) else 0.0
        self.isotropic = not self.parallel and bool(
            np.abs(Vm - dev).max(initial=0.0) <= ISO_TOL * scale)  # fmt: skip
        if self.isotropic:
            self.eta_iso.vec.FV().NumPy()[:] = eta
        if self.dim == 2:
            Vm = Vm[:, PLANE[:, None], PLANE[None, :]]
        self.visc.vec.FV().NumPy()[:] = np.ascontiguousarray(Vm).reshape(-1)

    @property
    def symmetric_viscosity(self) -> bool:
        """Whether every element's Mandel viscosity is symmetric (over all ranks under MPI,
        where rank 0 of a distributed mesh holds no elements)."""
        Vm = self.visc.vec.FV().NumPy().reshape(-1, self.nm, self.nm)
        vmax = float(np.abs(Vm).max()) if len(Vm) else 0.0
        comm = self.mesh.comm if self.parallel else None
        tol = 1e-12 * (comm.Max(vmax) if comm else vmax)
        ok = bool(np.allclose(Vm, np.swapaxes(Vm, 1, 2), rtol=1e-12, atol=tol))
        return bool(comm.Min(float(ok)) > 0.5) if comm else ok

    # ----------------------------------------------------------------------- Dirichlet data
    def lift(self, data: Any, region: str):
        """A velocity field with ``data`` on the Dirichlet dofs of ``region``, zero elsewhere."""
        from ngsolve import GridFunction

        g = GridFunction(self.V)
        g.Set(data, definedon=self.mesh.Boundaries(region))
        g.vec.FV().NumPy()[~self.dirichlet_mask()] = 0.0
        return g

    def moving(self) -> list[BoundaryCondition]:
        """The conditions with non-zero Dirichlet data."""
        return [bc for bc in self.conditions if bc.velocity(1.0, self.dim) is not None]

    def _data(self, value: float, which: str):
        """The moving conditions' velocity (``which="velocity"``) or displacement data as one
        lifted field (one ``Set`` call: ``Set(definedon=...)`` zeroes the dofs outside)."""
        from ngsolve import GridFunction

        movers = self.moving()
        if not movers:
            return GridFunction(self.V)
        cfs = {bc.region: getattr(bc, which)(value, self.dim) for bc in movers}
        if len(cfs) == 1:
            ((region, cf),) = cfs.items()
            return self.lift(cf, region)
        return self.lift(self.mesh.BoundaryCF(cfs, default=self._zero()), "|".join(cfs))

    def _zero(self):
        from ngsolve import CF

        return CF((0.0,) * self.dim)

    def set_drive_velocity(self, speed: float, *, scale_guess: bool = False) -> None:
        """Dirichlet data at drive ``speed``: the moving conditions' velocity, zero elsewhere.

        Only the Dirichlet dofs are overwritten, so the free dofs keep the previous solution as
        the initial guess of the next solve. ``scale_guess``: where the new data are a multiple
        ``c`` of the old (a change of speed only, as in a ramp), the whole solution is scaled by
        ``c`` first: the exact solution for a linear law and for IISO (``eta_iiso`` depends on
        the direction of ``D`` only, paper eq. 7), a guess without a jump at the boundary for
        Newton otherwise. The ratio comes from the solution vector itself, so a resumed run
        scales as the uninterrupted one.
        """
        g = self._data(speed, "velocity")
        vel = self.up.components[0].vec.FV().NumPy()
        mask = self.dirichlet_mask()
        new = g.vec.FV().NumPy()[mask]
        if scale_guess:
            old = vel[mask]
            nrm = float(old @ old)
            c = float(old @ new) / nrm if nrm > 0.0 else 0.0
            if c > 0.0 and np.linalg.norm(new - c * old) <= 1e-12 * np.linalg.norm(new):
                self.up.vec.FV().NumPy()[:] *= c
        vel[mask] = new

    def drive_displacement(self, travel: float) -> NDArray[np.float64]:
        """Dirichlet dofs of the moving conditions' displacement after ``travel`` (call on the
        reference configuration)."""
        return self._data(travel, "displacement").vec.FV().NumPy()

    def reaction(self, data: Any, region: str, order: int | None = None,
                 key: str | None = None) -> float:  # fmt: skip
        """Virtual work of the discrete reaction on ``region`` against the velocity ``data``:
        the residual tested with the lifting of ``data`` (Pa mm^3/s for a velocity; Pa mm^2 for a
        unit vector: a force). A ``key`` caches the lifting (for data that do not change)."""
        from ngsolve import InnerProduct, Integrate, div

        if key is None:
            w = self.lift(data, region)
        else:
            if key not in self._lifts:  # on the reference mesh: the same in a resumed run
                self._lifts[key] = self._reference(lambda: self.lift(data, region))
            w = self._lifts[key]
        u, p = self.up.components
        f = InnerProduct(self._viscosity_cf() * self.strain(u), self.strain(w)) + (
            self.gamma * div(u) - p
        ) * div(w)
        kw = {} if order is None else {"order": order}
        return float(Integrate(f, self.mesh, **kw))

    def _reference(self, fn: Any) -> Any:
        """``fn()`` evaluated on the undeformed mesh (``deformation``: the mesh's displacement
        field, set by the Lagrangian flow)."""
        if self.deformation is None:
            return fn()
        self.mesh.UnsetDeformation()
        try:
            return fn()
        finally:
            self.mesh.SetDeformation(self.deformation)

    def dirichlet_mask(self) -> NDArray[np.bool_]:
        """Boolean mask of the velocity dofs that carry Dirichlet values."""
        if getattr(self, "_dmask", None) is None:
            fd = self.V.FreeDofs()
            self._dmask = ~np.array([fd[i] for i in range(len(fd))], dtype=bool)
        return self._dmask

    # ----------------------------------------------------------------------------------- solve
    def _tasks(self):
        """``ngsolve.TaskManager()`` for problems above :data:`THREADS_MIN_DOFS`; a no-op below,
        where the spinning worker threads cost more than they give on a shared 2-core machine."""
        from ngsolve import TaskManager

        if self.threads and not self.parallel and self.ndof >= THREADS_MIN_DOFS:
            return TaskManager()
        return contextlib.nullcontext()

    def residual(self):
        """``K x`` on the free rows, with the current viscosity, matrix-free (``Apply``).

        For a secant viscosity this is the nonlinear residual ``R(u, p)`` of the weak form above.
        """
        t0 = time.perf_counter()
        r = self.up.vec.CreateVector()
        with self._tasks():
            self.form.Apply(self.up.vec, r)
            for f in self.loads:  # r = K x - f
                f.Assemble()
                r.data -= f.vec
        self.residual_scale = float(r.Norm())  # the reactions included: the force scale
        r.FV().NumPy()[: self.V.ndof][self.dirichlet_mask()] = 0.0
        self._assembly_seconds = time.perf_counter() - t0
        return r

    def correct(self, r, *, assemble: bool = True,
                coupling: tuple[NDArray, NDArray] | None = None) -> SolveInfo:  # fmt: skip
        """Solve ``K dx = -r`` (homogeneous Dirichlet data) with the current viscosity; ``x -= dx``.

        ``assemble=True`` assembles ``K`` with the current viscosity first (secant for Picard,
        tangent for Newton); ``False`` reuses the last assembled matrix. ``coupling``: element
        blocks ``(dofs, P)`` (:meth:`mean_strain_coupling`) added to the assembled matrix, the
        consistent Newton tangent's term through the element-mean rate (direct solver only).
        """
        if coupling is not None:
            if self.solver != "direct" or not assemble:
                raise ValueError("coupling blocks need solver='direct' and assemble=True")
        t0 = time.perf_counter()
        if self.parallel:
            # consistent on all ranks: MinRes from the distributed (summed) residual of Apply
            # stagnated at 1e-8 (slip IISO, second Picard solve); cumulated, it takes the serial
            # run's iterations
            r.Cumulate()
        with self._tasks():
            if assemble and (self.solver == "direct" or self.parallel):
                self.form.Assemble()  # under MPI MinRes runs on the assembled distributed matrix
                if coupling is not None:
                    self._add_blocks(*coupling)
            elif assemble:  # the serial iterative path applies K block-wise (see _operator)
                self.a_v.Assemble()
                self.b.Assemble()
        ta = time.perf_counter() - t0 + self._assembly_seconds
        t1 = time.perf_counter()
        if self.solver == "direct":
            dx_ = self._direct_solve(r, symmetric=coupling is None and self.symmetric_viscosity)
            info = SolveInfo(1, 0.0, ta, True, "direct", [1])
        else:
            dx_, info = self._iterative(r)
            info.assembly_seconds += ta
        info.seconds = time.perf_counter() - t1
        if not self._finite(dx_):
            raise SolverError("the linear solve produced non-finite values")
        self.linear_iterations += info.iterations
        self.factorizations += int(info.refactored)
        self.up.vec.data -= dx_
        return info

    def solve(self, speed: float) -> SolveInfo:
        """Solve the (linear) problem at drive ``speed`` with the current viscosity."""
        self.set_drive_velocity(speed)
        return self.correct(self.residual())

    # ------------------------------------------------------------ consistent Newton tangent
    def _tangent_forms(self) -> dict:
        """The forms of the mean-strain map and of the coupling (built once, compiled)."""
        if "mean" in self._tangent:
            return self._tangent
        from ngsolve import L2, BilinearForm, FESpace, Grad, GridFunction, InnerProduct, Trace, dx

        nm = self.nm
        Wc = FESpace([L2(self.mesh, order=0)] * nm)  # row m * ne + K: component m, element K
        uu, ws = self.V.TrialFunction(), Wc.TestFunction()
        e = self.strain(uu)
        mean = BilinearForm(trialspace=self.V, testspace=Wc)
        mean += sum(w * e[m] for m, w in enumerate(ws)) * dx(bonus_intorder=MEAN_BONUS_ORDER)
        gN = GridFunction(L2(self.mesh, order=0, dim=nm**3))  # N[i, m, j] per element
        # G[i, m] = sum_j N[i, j, m] eps_j(u): the derivative of V[eps(u)] along D_m
        G = (gN.Reshape((nm * nm, nm)) * self.strain(self.up.components[0])).Reshape((nm, nm))
        coup = BilinearForm(trialspace=self.V, testspace=Wc)
        coup += sum(w * InnerProduct(G[:, m], e) for m, w in enumerate(ws)).Compile() * dx(
            bonus_intorder=COUPLING_BONUS_ORDER)  # fmt: skip
        W = L2(self.mesh, order=0)
        gV0 = GridFunction(L2(self.mesh, order=0, dim=nm * nm))  # V0 per element (Mandel)
        w = W.TestFunction()
        V0e = gV0.Reshape((nm, nm)) * self.strain(self.up.components[0])
        scalar = BilinearForm(trialspace=self.V, testspace=W)
        scalar += (w * InnerProduct(V0e, e)).Compile() * dx(bonus_intorder=COUPLING_BONUS_ORDER)
        # the same for V0 = 2 Idev in every element (IISO), without the 36-component field:
        # 2 (eps(u) : eps(phi) - div u div phi / 3), cf. _iso_forms
        Gu, Gt = Grad(self.up.components[0]), Grad(uu)
        Eu, Et = 0.5 * (Gu + Gu.trans), 0.5 * (Gt + Gt.trans)
        iso = 2.0 * (InnerProduct(Eu, Et) - Trace(Gu) * Trace(Gt) / 3.0)
        scalar_iso = BilinearForm(trialspace=self.V, testspace=W)
        scalar_iso += (w * iso).Compile() * dx(bonus_intorder=COUPLING_BONUS_ORDER)
        self._tangent.update(mean=mean, coupling=coup, gN=gN, scalar=scalar, gV0=gV0,
                             scalar_iso=scalar_iso)  # fmt: skip
        return self._tangent

    def _element_rows(self, form, nm: int | None = None) -> tuple[NDArray, NDArray]:
        """Assemble a (V -> component x element) form: element dofs (ne, nd), blocks
        (ne, nm, nd) (each row holds exactly the velocity dofs of its element)."""
        with self._tasks():
            form.Assemble()
        mat = form.mat.local_mat if self.parallel else form.mat
        vals, cols, ind = (np.asarray(x) for x in mat.CSR())
        ne, nm = self.mesh.ne, self.nm if nm is None else nm
        nd = len(cols) // (nm * ne) if ne else 0
        if ne and not np.all(np.diff(ind) == nd):
            raise SolverError("mean-strain form: rows do not hold one element's dofs each")
        dofs = cols.reshape(nm, ne, nd)[0].astype(np.int64)
        return dofs, vals.reshape(nm, ne, nd).transpose(1, 0, 2).copy()

    def mean_strain_map(self) -> tuple[NDArray, NDArray]:
        """The element-mean rate as the flow computes it, as a linear map of the velocity:
        ``Dbar_K = B_K u[dofs_K]`` (Mandel, ``nm`` components); returns (dofs (ne, nd), B_K
        (ne, nm, nd)).

        :meth:`LagrangianFlow.element_L <fiberflow.fem.flow.LagrangianFlow.element_L>` projects
        ``Grad(u)`` onto ``L2(order=0)`` with NGSolve's ``Set``: ``int_K f dx`` (its quadrature)
        divided by the one-point measure ``|K_ref| det J(centroid)``, which on a curved
        (deformed P2) element is not ``|K|``. The map divides by the same measure, so it is the
        derivative of exactly what the residual uses (tested).
        """
        from ngsolve import CF, Integrate

        geo = None if self.deformation is None else self.deformation.vec.FV().NumPy()
        cached = self._tangent.get("map")
        if cached is not None and (geo is None or np.array_equal(cached[0], geo)):
            return cached[1]  # the mesh has not moved since
        dofs, B = self._element_rows(self._tangent_forms()["mean"])
        vol0 = np.asarray(Integrate(CF(1.0), self.mesh, element_wise=True, order=0))
        out = (dofs, B / vol0[:, None, None])
        self._tangent["map"] = (None if geo is None else geo.copy(), out)
        return out

    def coupling_blocks(self, N: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """``C_K[a, m] = int_K (dV/dD_m [eps(u)]) : eps(phi_a) dx`` for the current velocity ``u``
        and ``N[K, i, j, m] = dV_ij / dD_m`` (ne, 6, 6, 6; a plane-strain solver takes the
        in-plane block); returns (dofs (ne, nd), C_K (ne, nd, nm))."""
        N = np.asarray(N, dtype=float)
        if N.shape != (self.mesh.ne, 6, 6, 6):
            raise ValueError(f"N must have shape ({self.mesh.ne}, 6, 6, 6), got {N.shape}")
        if self.dim == 2:
            N = N[:, PLANE[:, None, None], PLANE[None, :, None], PLANE[None, None, :]]
        f = self._tangent_forms()
        f["gN"].vec.FV().NumPy()[:] = np.ascontiguousarray(N.transpose(0, 1, 3, 2)).reshape(-1)
        dofs, C = self._element_rows(f["coupling"])
        return dofs, C.transpose(0, 2, 1)

    def scalar_coupling_blocks(self, V0: NDArray[np.float64],
                               g: NDArray[np.float64]) -> tuple[NDArray, NDArray]:  # fmt: skip
        """:meth:`coupling_blocks` for a law ``V(D) = s(D) V0`` (a scalar viscosity times a
        rate-independent ``V0``, ne x 6 x 6; IISO: ``V0 = 2 Idev``) with ``g = ds/dD`` (ne x 6,
        Mandel): ``C_K = c_K (x) g_K`` with ``c_K[a] = int_K V0 eps(u) : eps(phi_a) dx``, one
        scalar test function per element instead of ``nm``."""
        g = np.asarray(g, dtype=float)
        if g.shape != (self.mesh.ne, 6):
            raise ValueError(f"g must be ({self.mesh.ne}, 6), got {g.shape}")
        dofs, c = self._scalar_rows(V0)
        return dofs, c[:, :, None] * (g[:, PLANE] if self.dim == 2 else g)[:, None, :]

    def _scalar_rows(self, V0: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        """``c_K[a] = int_K V0 eps(u) : eps(phi_a) dx`` of :meth:`scalar_coupling_blocks`:
        (dofs (ne, nd), c (ne, nd))."""
        V0 = np.asarray(V0, dtype=float)
        if V0.shape != (self.mesh.ne, 6, 6):
            raise ValueError(f"V0 must be ({self.mesh.ne}, 6, 6), got {V0.shape}")
        if self.dim == 2:
            V0 = V0[:, PLANE[:, None], PLANE[None, :]]
        f = self._tangent_forms()
        if np.abs(V0 - ISO_DEV[None] if self.dim == 3 else V0 - ISO_DEV[PLANE[:, None], PLANE]
                  ).max(initial=0.0) <= ISO_TOL * 2.0:  # fmt: skip
            dofs, c = self._element_rows(f["scalar_iso"], nm=1)  # V0 = 2 Idev: no V0 field
            return dofs, c[:, 0, :]
        f["gV0"].vec.FV().NumPy()[:] = np.ascontiguousarray(V0).reshape(-1)
        dofs, c = self._element_rows(f["scalar"], nm=1)
        return dofs, c[:, 0, :]

    def mean_strain_coupling(self, N: NDArray[np.float64] | None = None, *,
                             factors: tuple[NDArray, NDArray] | None = None
                             ) -> tuple[NDArray, NDArray]:  # fmt: skip
        """The consistent tangent's term through the element-mean rate, as element blocks:
        ``P_K = C_K B_K`` (ne, nd, nd) on the element dofs; returns (dofs, P). Give ``N`` (the
        secant's derivative, :meth:`coupling_blocks`) or, for a scalar-viscosity law, its
        ``factors = (V0, g)`` (:meth:`scalar_coupling_blocks`).

        With ``Dbar_K(u) = B_K u`` (:meth:`mean_strain_map`) and the viscosity ``V_K(Dbar_K)``
        applied to the pointwise ``eps(u)``, the residual's derivative is ``a_V(du, v) +
        sum_K C_K(v) . Dbar_K(du)``: the secant matrix plus ``P``.
        """
        if (N is None) == (factors is None):
            raise ValueError("give one of N and factors")
        dofs, B = self.mean_strain_map()
        if N is not None:
            _, C = self.coupling_blocks(N)
            return dofs, np.einsum("kam,kmb->kab", C, B)
        V0, g = factors
        _, c = self._scalar_rows(V0)
        gB = np.einsum("km,kmb->kb", g[:, PLANE] if self.dim == 2 else g, B)
        return dofs, c[:, :, None] * gB[:, None, :]  # rank one: c_K (x) (g_K B_K)

    def _add_blocks(self, dofs: NDArray, P: NDArray) -> None:
        """Add element blocks ``P`` (ne, nd, nd) on the velocity ``dofs`` to the assembled
        compound matrix (its pattern holds every element's velocity couplings; velocity dofs
        come first in the compound numbering). The positions are computed once per mesh."""
        mat = self.form.mat.local_mat if self.parallel else self.form.mat
        vals = mat.AsVector().FV().NumPy()  # the stored values, in place
        key = ("pos", id(self.form))  # a and a_iso: each its own matrix
        pos = self._tangent.get(key)
        if pos is None or pos.shape != P.shape:
            _, cols, ind = (np.asarray(x) for x in mat.CSR())
            n = np.int64(len(ind) - 1)
            cols, ind = cols.astype(np.int64), ind.astype(np.int64)
            keys = np.repeat(np.arange(n, dtype=np.int64), np.diff(ind)) * n + cols
            want = (dofs[:, :, None] * n + dofs[:, None, :]).ravel()
            pos = np.searchsorted(keys, want)
            if not np.array_equal(keys[np.minimum(pos, len(keys) - 1)], want):
                raise SolverError("coupling blocks outside the matrix pattern")
            pos = pos.reshape(P.shape)
            self._tangent[key] = pos
        vals += np.bincount(pos.ravel(), weights=P.ravel(), minlength=len(vals))

    # ------------------------------------------------------------------------------- iterative
    def _preconditioner(self):
        """Block-diagonal ``diag(A_uu^-1, M_p(1/(2 eta_e + gamma))^-1)`` on the compound space,
        from the velocity block as last assembled (under MPI :meth:`correct` assembles only the
        compound matrix, so the block is assembled here). With ``preconditioner="schwarz"``
        under MPI the blocks are approximated where they lie (:meth:`_distributed_blocks`)."""
        self.invalidate_preconditioner()  # free the old factor before building the new one
        t0 = time.perf_counter()
        if self.parallel:
            self.a_v.Assemble()
        if self.parallel and self.preconditioner == "schwarz":
            Ainv, Minv = self._distributed_blocks()
        elif self.preconditioner == "twolevel":
            Ainv, Minv = self._twolevel_blocks()
        else:
            Ainv, Minv = self._factored_blocks()
        self.factor_seconds = time.perf_counter() - t0
        E0, E1 = self.X.Embedding(0), self.X.Embedding(1)
        self._Ainv = Ainv
        return E0 @ Ainv @ E0.T + E1 @ Minv @ E1.T

    def _factored_blocks(self):
        """The velocity block factored whole (PARDISO or sparse Cholesky; under MPI
        ``masterinverse``) and the weighted pressure mass matrix factored."""
        with self._factor_tasks():
            if self.factor == "pardiso":
                Ainv = pardiso.ngsolve_inverse(self.a_v.mat, ~self.dirichlet_mask())
            else:
                Ainv = self.a_v.mat.Inverse(self.V.FreeDofs(), inverse=self.factor)
        return Ainv, self._pressure_block()

    def _twolevel_blocks(self):
        """The velocity block by the two-level cycle (its P1 part factored with ``factor``) and
        the weighted pressure mass matrix factored."""
        from .twolevel import TwoLevelPreconditioner

        with self._factor_tasks():
            Ainv = TwoLevelPreconditioner(self.a_v.mat, self.mesh, self.dim,
                                          ~self.dirichlet_mask(), factor=self.factor).operator()
        return Ainv, self._pressure_block()

    def _factor_tasks(self):
        """The threading context of a velocity factorization: none for PARDISO (MKL runs its own
        threads), :meth:`_tasks` otherwise."""
        return contextlib.nullcontext() if self.factor == "pardiso" else self._tasks()

    def _pressure_block(self):
        """The weighted pressure mass matrix, assembled and factored (:meth:`_block_inverse`)."""
        with self._tasks():
            self.m_p.Assemble()
            return self.m_p.mat.Inverse(inverse=self._block_inverse())

    def _distributed_blocks(self):
        """Under MPI, the velocity block without gathering it: two-level additive Schwarz (one
        subdomain per rank, local factors, rigid-motion coarse space). The weighted pressure
        mass matrix (scalar P1, about 1 % of the velocity block's entries) is still factored on
        rank 0 (``masterinverse``): with its diagonal instead (our Jacobi or NGSolve's "local"
        preconditioner) NGSolve's MinRes broke down (NaN) below a relative residual of 1e-9 on
        4 ranks."""
        from . import parallel as par

        Minv = self._pressure_block()  # "masterinverse" under MPI; before the Schwarz setup
        self.schwarz = par.SchwarzPreconditioner(self.a_v.mat, ~self.dirichlet_mask(),
                                                 self._rigid_dof_modes(), par.world())
        return self.schwarz.operator(), Minv

    def _rigid_dof_modes(self) -> NDArray[np.float64]:
        """The rigid motions of the current (deformed) mesh as velocity dof vectors, one column
        each (:func:`~fiberflow.fem.parallel.rigid_modes`). They are linear: in NGSolve's
        hierarchical P2 basis the vertex dofs (first in each component block) hold their values
        and the edge dofs are zero."""
        from .parallel import rigid_modes

        n, nv, dim = self.V.ndof, self.mesh.nv, self.dim
        n1 = n // dim
        pts = np.array([v.point for v in self.mesh.vertices], dtype=float)
        pts = pts.reshape(nv, self.mesh.dim)[:, :dim]
        if self.deformation is not None:
            d = self.deformation.vec.FV().NumPy()
            pts = pts + np.stack([d[c * n1:c * n1 + nv] for c in range(dim)], axis=1)
        rm = rigid_modes(pts, dim)
        modes = np.zeros((n, rm.shape[2]))
        for c in range(dim):
            modes[c * n1:c * n1 + nv] = rm[:, c, :]
        return modes

    def _operator(self):
        """The saddle-point matrix ``[[A, B^T], [B, 0]]`` as an operator on the compound space."""
        E0, E1 = self.X.Embedding(0), self.X.Embedding(1)
        A, B = self.a_v.mat, self.b.mat
        return E0 @ A @ E0.T + E1 @ B @ E0.T + E0 @ B.T @ E1.T

    def _iterative(self, r):
        from ngsolve.krylovspace import MinResSolver

        if not self.symmetric_viscosity:
            raise SolverError(
                "the iterative solver (MinRes, symmetric velocity block) needs a symmetric "
                "viscosity; a non-symmetric (Newton) tangent needs solver='direct'"
            )
        refactored = False
        if self._pre is None:
            self._pre, refactored = self._preconditioner(), True
        K = self.a.mat if self.parallel else self._operator()
        history: list[int] = []
        while True:
            ksp = MinResSolver(K, self._pre, tol=self.tol, maxiter=self.maxiter)
            with self._tasks():
                dx_ = ksp.Solve(r)
            its = int(ksp.iterations)
            history.append(its)
            ok = its < self.maxiter and self._finite(dx_)
            if ok:
                if refactored:
                    self._fresh_iterations = its
                if its > self._rebuild_threshold():
                    self.invalidate_preconditioner()  # stale factor: refactor before the next solve
                return dx_, SolveInfo(sum(history), 0.0, 0.0, refactored, "iterative", history)
            if refactored:
                raise SolverError(f"iterative solver did not converge in {self.maxiter} iterations")
            self._pre, refactored = self._preconditioner(), True

    def _rebuild_threshold(self) -> float:
        """Iterations above which the preconditioner is rebuilt before the next solve: the fixed
        ``rebuild_iterations`` for the factored blocks; for the Schwarz (MPI) and two-level blocks
        the first solve's count after a build times :data:`SCHWARZ_REBUILD_GROWTH` (at least
        ``rebuild_iterations``)."""
        approximate = self.preconditioner == "twolevel" or (
            self.parallel and self.preconditioner == "schwarz")  # fmt: skip
        if not approximate:
            return self.rebuild_iterations
        fresh = getattr(self, "_fresh_iterations", 0)
        return max(self.rebuild_iterations, SCHWARZ_REBUILD_GROWTH * fresh)

    def invalidate_preconditioner(self) -> None:
        """Drop the cached factorization (e.g. after a large change of the viscosity)."""
        if hasattr(self._Ainv, "release"):
            self._Ainv.release()  # PARDISO memory is not Python's: free it now
        self._pre = self._Ainv = None

    # -------------------------------------------------------------------- MPI (distributed mesh)
    def _direct_solve(self, r, *, symmetric: bool):
        """``K^-1 r`` on the free dofs (zero on the Dirichlet dofs) with the assembled matrix:
        PARDISO (:attr:`direct`; ``symmetric``: the matrix is, type -2, else 11) or NGSolve's
        ``Inverse(freedofs)`` (:meth:`_direct_inverse`)."""
        if self.direct != "pardiso":
            with self._tasks():
                inv = self.form.mat.Inverse(self.X.FreeDofs(), inverse=self._direct_inverse())
                return (inv * r).Evaluate()
        if self._lu is None:
            fd = self.X.FreeDofs()  # the dofs of NGSolve's Inverse(freedofs)
            self._lu = pardiso.FreeDofSolver(np.fromiter((fd[i] for i in range(len(fd))),
                                                         dtype=bool, count=len(fd)))
        self._lu.factor(self.form.mat, symmetric=symmetric)
        dx_ = r.CreateVector()
        dx_.FV().NumPy()[:] = self._lu.solve(r.FV().NumPy())
        return dx_

    def _direct_inverse(self) -> str:
        """UMFPACK in serial runs; under MPI ``"masterinverse"``: NGSolve gathers the matrix to
        rank 0 and factors it there with its sparse direct solver, so the distributed run solves
        the same system as the serial one (also for a non-symmetric Newton tangent)."""
        return "masterinverse" if self.parallel else "umfpack"

    def _block_inverse(self) -> str:
        """NGSolve's sparse Cholesky for the factored preconditioner blocks; under MPI
        ``"masterinverse"`` (each block gathered to rank 0, see :meth:`_direct_inverse`), so
        MinRes takes the serial run's iterations. ``preconditioner="schwarz"`` factors nothing
        whole under MPI (:meth:`_distributed_blocks`)."""
        return "masterinverse" if self.parallel else "sparsecholesky"

    def _finite(self, vec) -> bool:
        """No NaN/Inf in ``vec`` on any rank (a collective call under MPI)."""
        ok = bool(np.all(np.isfinite(vec.FV().NumPy())))
        return bool(self.mesh.comm.Min(float(ok)) > 0.5) if self.parallel else ok


def _mkl_choice(name: str, value: str, fallback: str) -> str:
    """Resolve a factorization option ``name=value`` among ``"auto"``, ``"pardiso"`` and
    ``fallback`` (NGSolve's own): ``"auto"`` is PARDISO when MKL is installed."""
    if value not in ("auto", "pardiso", fallback):
        raise ValueError(f"{name} must be 'auto', 'pardiso' or '{fallback}', got {value!r}")
    if value == "auto":
        return "pardiso" if pardiso.available() else fallback
    if value == "pardiso" and not pardiso.available():
        raise ValueError(f"{name}='pardiso' needs MKL: pip install mkl (Linux x86_64)")
    return value


def _preconditioner_kind(kind: str) -> str:
    """Check ``preconditioner=``."""
    if kind not in PRECONDITIONERS:
        raise ValueError(f"preconditioner must be one of {', '.join(map(repr, PRECONDITIONERS))}, "
                         f"got {kind!r}")  # fmt: skip
    return kind
