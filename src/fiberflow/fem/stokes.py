"""Incompressible Stokes flow with a per-element anisotropic viscosity (Taylor-Hood P2/P1, NGSolve).

Weak form (quasi-static, no inertia, no body force; paper eq. 4 with ``sigma = -p I + tau``):
find ``u in V_D`` (P2), ``p in Q`` (P1) with, for all ``(v, q)``,

    int V_e[eps(u)] : eps(v) + gamma div(u) div(v) - p div(v) - q div(u) dx
        + kappa int_plates u_t . v_t ds = 0,

``V_e`` the viscosity (fourth-order, minor-symmetric) stored per element as a 6x6 Mandel matrix
(36 components of an L2 order-0 GridFunction; Mandel 1965, so that ``V[eps] : eps`` is a plain
matrix-vector product), ``gamma`` a grad-div stabilization (Olshanskii & Reusken 2004, Numer. Math.
98:741; it also makes block-diagonal preconditioning work at ``beta = 99``, DESIGN.md section 8) and
``kappa`` a tiny tangential friction on slip plates that removes the in-plane rigid null modes
(two translations and the rotation about ``e3``; DESIGN.md section 8). Taylor-Hood stability: Boffi
(1997), SIAM J. Numer. Anal. 34:664.

Solvers:

* ``"direct"``: UMFPACK on the whole saddle-point matrix (also for a non-symmetric Newton tangent).
* ``"iterative"``: block-diagonal preconditioned MinRes (Silvester & Wathen 1994, SIAM J. Numer.
  Anal. 31:1352) with a sparse-Cholesky velocity block and the pressure mass matrix weighted by
  ``1 / (2 eta_e + gamma)`` (element-wise effective viscosity); it needs a symmetric viscosity
  (a non-symmetric Newton tangent needs ``"direct"``).
  The Cholesky factor is reused over Picard/Newton iterations and time steps and rebuilt when the
  iteration count climbs above ``rebuild_iterations`` (DESIGN.md section 8). The velocity factor
  is MKL PARDISO (METIS ordering, :mod:`fiberflow.fem.pardiso`) when the ``mkl`` wheel is
  installed, NGSolve's ``sparsecholesky`` otherwise (``factor=``). The Krylov operator is applied
  block-wise from the velocity block (lower triangle only) and the divergence matrix, so the
  iterative path never assembles the whole saddle-point matrix: less than half the matrix memory.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from . import pardiso
from .mesh import CylinderMesh

__all__ = ["SolveInfo", "StokesSolver", "SolverError", "mandel_strain"]

SQ2 = float(np.sqrt(2.0))
#: Above this many DOFs ``solver="auto"`` picks the iterative solver.
AUTO_DIRECT_MAX_DOFS = 120_000
#: NGSolve integrates the compound (velocity x pressure) form one order higher than forms on
#: one space; the blocks get this bonus so that the block operator of the iterative solver is
#: the assembled compound matrix (tested), also on curved (deformed) elements.
BLOCK_BONUS_ORDER = 1
#: Below this many DOFs the solver runs single-threaded (no TaskManager).
THREADS_MIN_DOFS = 20_000


class SolverError(RuntimeError):
    """The linear solver failed (did not converge or produced non-finite values)."""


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


class StokesSolver:
    """Assemble and solve the Stokes problem on a :class:`CylinderMesh` for a given viscosity.

    Parameters
    ----------
    cm: the mesh.
    bc: ``"slip"`` (only ``u3`` on the plates) or ``"noslip"`` (all components on the plates).
        The midplane of a symmetric mesh always has ``u3 = 0`` and free in-plane components.
    eta_ref: a reference viscosity (Pa s) for ``gamma`` and ``kappa``.
    graddiv: ``gamma = graddiv * eta_ref`` (default 100, DESIGN.md section 8).
    friction: ``kappa = friction * eta_ref / h`` on slip plates (default 1e-6).
    solver: ``"direct"``, ``"iterative"`` or ``"auto"`` (direct below
        :data:`AUTO_DIRECT_MAX_DOFS`).
    factor: the iterative solver's velocity-block factorization: ``"pardiso"`` (MKL, needs the
        ``mkl`` wheel), ``"sparsecholesky"`` (NGSolve) or ``"auto"`` (PARDISO when available).
    """

    def __init__(
        self,
        cm: CylinderMesh,
        *,
        bc: str = "slip",
        eta_ref: float = 1.0,
        graddiv: float = 100.0,
        friction: float = 1e-6,
        solver: str = "auto",
        tol: float = 1e-10,
        maxiter: int = 500,
        rebuild_iterations: int = 40,
        threads: bool = True,
        factor: str = "auto",
    ) -> None:
        from ngsolve import H1, L2, GridFunction, VectorH1

        if bc not in ("slip", "noslip"):
            raise ValueError(f"bc must be 'slip' or 'noslip', got {bc!r}")
        self.cm, self.mesh, self.bc = cm, cm.mesh, bc
        self.eta_ref = float(eta_ref)
        self.gamma = float(graddiv) * self.eta_ref
        self.kappa = float(friction) * self.eta_ref / cm.height if bc == "slip" else 0.0
        low = cm.bottom_name
        plates = "top" if cm.symmetric else "top|bottom"
        if bc == "slip":
            dz, dxy = f"top|{low}", ""
        else:
            dz = f"top|{low}"
            dxy = plates
        self.V = VectorH1(self.mesh, order=2, dirichletx=dxy, dirichlety=dxy, dirichletz=dz)
        self.Q = H1(self.mesh, order=1)
        self.X = self.V * self.Q
        self.W = L2(self.mesh, order=0, dim=36)
        self.visc = GridFunction(self.W)  # Mandel 6x6 per element, row-major
        self.up = GridFunction(self.X)
        self.parallel = self.mesh.comm.size > 1  # a distributed mesh (MPI)
        self.ndof = self.X.ndofglobal  # = X.ndof in serial runs
        if solver == "auto":
            solver = "direct" if self.ndof <= AUTO_DIRECT_MAX_DOFS else "iterative"
        if solver not in ("direct", "iterative"):
            raise ValueError(f"solver must be 'direct', 'iterative' or 'auto', got {solver!r}")
        self.solver = solver
        self.tol, self.maxiter, self.rebuild_iterations = tol, maxiter, rebuild_iterations
        self.threads = threads
        # ``factor=`` applies to serial runs; under MPI the blocks are gathered (masterinverse)
        kind = _factor_kind(factor)
        self.factor = self._block_inverse() if self.parallel else kind
        self._plates = plates
        self._pre = self._Ainv = None  # cached preconditioner and its velocity factor
        self.factor_seconds = 0.0  # wall time of the last preconditioner build
        self.linear_iterations = 0  # Krylov iterations of all solves (1 per direct solve)
        self.factorizations = 0  # factorizations of all solves
        self._forms()

    # ----------------------------------------------------------------------------------- forms
    def _viscosity_cf(self):
        return self.visc.Reshape((6, 6))

    def _forms(self) -> None:
        """Build the (compiled) bilinear forms; assembled on demand in :meth:`solve`."""
        from ngsolve import CF, BilinearForm, InnerProduct, div, ds, dx

        Vm = self._viscosity_cf()
        (u, p), (v, q) = self.X.TnT()
        a_uu = InnerProduct(Vm * mandel_strain(u), mandel_strain(v)) + self.gamma * div(u) * div(v)
        form = (a_uu - p * div(v) - q * div(u)).Compile() * dx
        if self.kappa > 0:
            ut = CF((u[0], u[1]))
            vt = CF((v[0], v[1]))
            form += self.kappa * InnerProduct(ut, vt) * ds(self._plates)
        self.a = BilinearForm(self.X, symmetric=False)
        self.a += form
        # separate blocks for the iterative solver
        uu, vv = self.V.TnT()
        pp, qq = self.Q.TnT()
        a_v = (
            InnerProduct(Vm * mandel_strain(uu), mandel_strain(vv)) + self.gamma * div(uu) * div(vv)
        ).Compile() * dx(bonus_intorder=BLOCK_BONUS_ORDER)
        if self.kappa > 0:
            a_v += (
                self.kappa * InnerProduct(CF((uu[0], uu[1])), CF((vv[0], vv[1]))) * ds(self._plates)
            )
        # lower triangle only in serial runs; under MPI ``masterinverse`` of a symmetric-storage
        # matrix broke MinRes (500 iterations, no convergence) unless MKL was installed
        self.a_v = BilinearForm(self.V, symmetric=True, symmetric_storage=not self.parallel)
        self.a_v += a_v
        self.b = BilinearForm(trialspace=self.V, testspace=self.Q)
        self.b += -div(uu) * qq * dx(bonus_intorder=BLOCK_BONUS_ORDER)
        tr = sum(Vm[i, i] for i in range(6))  # = 2 eta * 5 for an isotropic 2 eta Idev
        self.m_p = BilinearForm(self.Q, symmetric=True)
        self.m_p += (1.0 / (tr / 5.0 + self.gamma)) * pp * qq * dx

    def set_viscosity(self, Vm: NDArray[np.float64]) -> None:
        """Store per-element Mandel viscosity matrices ``Vm`` shaped ``(ne, 6, 6)`` (Pa s)."""
        Vm = np.asarray(Vm, dtype=float)
        if Vm.shape != (self.mesh.ne, 6, 6):
            raise ValueError(f"Vm must have shape ({self.mesh.ne}, 6, 6), got {Vm.shape}")
        self.visc.vec.FV().NumPy()[:] = Vm.reshape(-1)

    @property
    def symmetric_viscosity(self) -> bool:
        """Whether every element's Mandel viscosity is symmetric (over all ranks under MPI,
        where rank 0 of a distributed mesh holds no elements)."""
        Vm = self.visc.vec.FV().NumPy().reshape(-1, 6, 6)
        vmax = float(np.abs(Vm).max()) if len(Vm) else 0.0
        comm = self.mesh.comm if self.parallel else None
        tol = 1e-12 * (comm.Max(vmax) if comm else vmax)
        ok = bool(np.allclose(Vm, np.swapaxes(Vm, 1, 2), rtol=1e-12, atol=tol))
        return bool(comm.Min(float(ok)) > 0.5) if comm else ok

    # ----------------------------------------------------------------------------------- solve
    def set_plate_velocity(self, w: float) -> None:
        """Dirichlet data: top plate moves with ``u3 = -w`` (mm/s); everything else at rest.

        Only the Dirichlet dofs are overwritten, so the free dofs keep the previous solution as
        the initial guess of the next solve.
        """
        from ngsolve import CF, GridFunction

        g = GridFunction(self.V)
        g.Set(CF((0.0, 0.0, -w)), definedon=self.mesh.Boundaries("top"))
        vel = self.up.components[0].vec.FV().NumPy()
        mask = self._dirichlet_mask()
        vel[mask] = g.vec.FV().NumPy()[mask]

    def _dirichlet_mask(self) -> NDArray[np.bool_]:
        """Boolean mask of the velocity dofs that carry Dirichlet values."""
        if getattr(self, "_dmask", None) is None:
            fd = self.V.FreeDofs()
            self._dmask = ~np.array([fd[i] for i in range(len(fd))], dtype=bool)
        return self._dmask

    def _tasks(self):
        """``ngsolve.TaskManager()`` for problems above :data:`THREADS_MIN_DOFS`; a no-op below,
        where the spinning worker threads cost more than they give on a shared 2-core machine."""
        import contextlib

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
            self.a.Apply(self.up.vec, r)
        r.FV().NumPy()[: self.V.ndof][self._dirichlet_mask()] = 0.0
        self._assembly_seconds = time.perf_counter() - t0
        return r

    def correct(self, r, *, assemble: bool = True) -> SolveInfo:
        """Solve ``K dx = -r`` (homogeneous Dirichlet data) with the current viscosity; ``x -= dx``.

        ``assemble=True`` assembles ``K`` with the current viscosity first (secant for Picard,
        tangent for Newton); ``False`` reuses the last assembled matrix.
        """
        t0 = time.perf_counter()
        if self.parallel:
            # consistent on all ranks: MinRes from the distributed (summed) residual of Apply
            # stagnated at 1e-8 (slip IISO, second Picard solve); cumulated, it takes the serial
            # run's iterations
            r.Cumulate()
        with self._tasks():
            if assemble and (self.solver == "direct" or self.parallel):
                self.a.Assemble()  # under MPI MinRes runs on the assembled distributed matrix
            elif assemble:  # the serial iterative path applies K block-wise (see _operator)
                self.a_v.Assemble()
                self.b.Assemble()
        ta = time.perf_counter() - t0 + self._assembly_seconds
        t1 = time.perf_counter()
        if self.solver == "direct":
            with self._tasks():
                inv = self.a.mat.Inverse(self.X.FreeDofs(), inverse=self._direct_inverse())
                dx_ = (inv * r).Evaluate()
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

    def solve(self, w: float) -> SolveInfo:
        """Solve the (linear) problem for the plate speed ``w`` with the current viscosity."""
        self.set_plate_velocity(w)
        return self.correct(self.residual())

    # ------------------------------------------------------------------------------- iterative
    def _preconditioner(self):
        """Block-diagonal ``diag(A_uu^-1, M_p(1/(2 eta_e + gamma))^-1)`` on the compound space,
        from the velocity block as last assembled (under MPI :meth:`correct` assembles only the
        compound matrix, so the block is assembled here)."""
        self.invalidate_preconditioner()  # free the old factor before building the new one
        t0 = time.perf_counter()
        if self.parallel:
            self.a_v.Assemble()
        if self.factor == "pardiso":  # outside the TaskManager: MKL runs its own threads
            Ainv = pardiso.ngsolve_inverse(self.a_v.mat, ~self._dirichlet_mask())
        else:
            with self._tasks():
                Ainv = self.a_v.mat.Inverse(self.V.FreeDofs(), inverse=self.factor)
        with self._tasks():
            self.m_p.Assemble()
            Minv = self.m_p.mat.Inverse(inverse=self._block_inverse())
        self.factor_seconds = time.perf_counter() - t0
        E0, E1 = self.X.Embedding(0), self.X.Embedding(1)
        self._Ainv = Ainv
        return E0 @ Ainv @ E0.T + E1 @ Minv @ E1.T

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
                if its > self.rebuild_iterations:
                    self.invalidate_preconditioner()  # stale factor: refactor before the next solve
                return dx_, SolveInfo(sum(history), 0.0, 0.0, refactored, "iterative", history)
            if refactored:
                raise SolverError(f"iterative solver did not converge in {self.maxiter} iterations")
            self._pre, refactored = self._preconditioner(), True

    def invalidate_preconditioner(self) -> None:
        """Drop the cached factorization (e.g. after a large change of the viscosity)."""
        if hasattr(self._Ainv, "release"):
            self._Ainv.release()  # PARDISO memory is not Python's: free it now
        self._pre = self._Ainv = None

    # -------------------------------------------------------------------- MPI (distributed mesh)
    def _direct_inverse(self) -> str:
        """UMFPACK in serial runs; under MPI ``"masterinverse"``: NGSolve gathers the matrix to
        rank 0 and factors it there with its sparse direct solver, so the distributed run solves
        the same system as the serial one (also for a non-symmetric Newton tangent)."""
        return "masterinverse" if self.parallel else "umfpack"

    def _block_inverse(self) -> str:
        """NGSolve's sparse Cholesky for the preconditioner's blocks; under MPI
        ``"masterinverse"`` (each block gathered to rank 0, see :meth:`_direct_inverse`), so
        MinRes takes the serial run's iterations."""
        return "masterinverse" if self.parallel else "sparsecholesky"

    def _finite(self, vec) -> bool:
        """No NaN/Inf in ``vec`` on any rank (a collective call under MPI)."""
        ok = bool(np.all(np.isfinite(vec.FV().NumPy())))
        return bool(self.mesh.comm.Min(float(ok)) > 0.5) if self.parallel else ok



def _factor_kind(factor: str) -> str:
    """Resolve ``factor=`` (``"auto"``: PARDISO when MKL is installed)."""
    if factor not in ("auto", "pardiso", "sparsecholesky"):
        raise ValueError(f"factor must be 'auto', 'pardiso' or 'sparsecholesky', got {factor!r}")
    if factor == "auto":
        return "pardiso" if pardiso.available() else "sparsecholesky"
    if factor == "pardiso" and not pardiso.available():
        raise ValueError("factor='pardiso' needs MKL: pip install mkl (or fiberflow[fast])")
    return factor
