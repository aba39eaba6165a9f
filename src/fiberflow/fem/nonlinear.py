"""The nonlinear iteration for rate-dependent laws (IISO, shear-thinning ``eta``).

The unknown is the field of element rates ``D``: the viscosity is evaluated from it, one linear
Stokes solve gives a velocity and so new element rates ``G(D)``; the iteration stops when the
relative change ``|G - D| / |G|`` (Frobenius norms over all elements, all ranks under MPI) is
below ``tol``. Strategies (docs/numerics.md, nonlinear iteration):

* ``"auto"`` / ``"newton"``: with the direct solver of a serial run, the exact Newton method
  (:func:`consistent_newton_step`): the tangent is the Jacobian of the discrete residual, the
  secant matrix plus the coupling through the element-mean rate at which each element's
  viscosity is evaluated, globalized by a backtracking line search on the residual norm (IISO
  with no-slip plates is not strongly elliptic, docs/theory.md section 5). A warm step starts
  with Newton, from the velocity the run loop extrapolated from the last solves
  (:class:`~fiberflow.fem.stepper.Predictor`); a cold one with ``picard_steps``
  Anderson-Picard solves until the change is below :data:`EXACT_SWITCH`; Newton goes on while
  it contracts. When the line search fails the step is undone and the step continues with
  Anderson-accelerated Picard. Under MPI, and with the iterative solver for a model with a
  symmetric tangent (MinRes), Newton uses the model's pointwise tangent at the element-mean
  ``D`` after :data:`NEWTON_SWITCH`, undone (Newton off for the run) when it does not reduce the
  change.
* ``"anderson"``: Picard with Anderson mixing of depth ``anderson_depth`` (Anderson 1965, J. ACM
  12:547; Walker & Ni 2011, SIAM J. Numer. Anal. 49:1715).
* ``"picard"``: plain Picard (no mixing, no Newton).
* ``"lagged"``: one linear solve with the viscosity of the previous rates, no iteration to
  consistency (the explicitly updated viscosity of the codes the paper's Discussion criticizes;
  a numerical practice under study, not the model).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import parallel as _par
from .errors import NonFiniteError, NonlinearSolveError

__all__ = ["Anderson", "LINE_SEARCH_STEPS", "NONLINEAR_METHODS", "NEWTON_SWITCH",
           "NonlinearIteration", "SAFETY", "consistent_newton_step", "residual_norm"]

Array = NDArray[np.float64]
NONLINEAR_METHODS = ("auto", "newton", "anderson", "picard", "lagged")
#: Newton starts once the relative change of ``D`` is below this.
NEWTON_SWITCH = 1e-2
#: Exact Newton (direct solver) starts on a cold step once the change is below this (tried on
#: the paper's no-slip IISO mesh: from 0.1 or 0.3 the line search failed at the change 0.085).
EXACT_SWITCH = 1e-2
#: A Newton step with a relative change above this (or above the change of the Newton step
#: before it) is not continued: Anderson-Picard until the change is below NEWTON_SWITCH.
NEWTON_KEEP = 0.3
#: The iteration stops after an exact Newton step whose change times the residual's reduction
#: (the next change, estimated: the step is ``J^-1 F``) is below ``tol / SAFETY``. The estimate
#: was up to 3 times below the next change observed on no-slip IISO, up to 4.1 times on the
#: paper run with the predicted guess (one more Newton step after each stop changed ``D`` by at
#: most 8e-6 for ``tol = 1e-4``; with a margin of 3 by 7.5e-5, the estimate 5.7 times below):
#: a margin of 10.
SAFETY = 10.0
#: A residual below this fraction of the residual's scale (the reactions included,
#: :attr:`StokesSolver.residual_scale`) is round-off: the line search accepts it.
ROUNDOFF = 1e-10
#: Backtracking halvings of the Newton step before the line search gives up (smallest step 1/32).
LINE_SEARCH_STEPS = 5
#: Sufficient decrease of the residual norm (Armijo): ``|F(u + a du)| <= (1 - c a) |F(u)|``.
ARMIJO = 1e-4


class Anderson:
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


@dataclass
class NonlinearIteration:
    """The iteration's settings and its state across steps (``warm``, ``newton``)."""

    method: str = "auto"
    tol: float = 1e-6
    max_iterations: int = 30
    picard_steps: int = 2
    anderson_depth: int = 5

    def __post_init__(self) -> None:
        if self.method not in NONLINEAR_METHODS:
            raise ValueError(f"nonlinear must be one of {NONLINEAR_METHODS}, got {self.method!r}")
        self.newton = self.method in ("auto", "newton")
        if self.method == "picard":
            self.anderson_depth = 0
        self.warm = False  # a good guess: Newton from the second solve
        self.history: list[float] = []

    def exact_newton(self, solver: Any) -> bool:
        """Whether the iteration uses the exact Newton tangent with ``solver``: the direct
        solver of a serial run (under MPI the pointwise tangent, as with MinRes)."""
        return self.newton and solver.solver == "direct" and not solver.parallel

    def solve(self, flow: Any, A: Array, D: Array, step: int) -> tuple[int, Array]:
        """Consistent rates for the orientation ``A`` from the guess ``D``, with the secant
        viscosity at ``D`` and the Dirichlet data already set; returns (solves, rates)."""
        S = flow.S
        if self.method == "lagged":
            S.correct(S.residual())
            return 1, flow.element_D()
        exact = self.exact_newton(S)
        newton_ok = exact or (self.newton and (S.solver == "direct"
                                               or flow.law.model.symmetric_tangent))
        u = S.up.components[0].vec
        hist: list[float] = []
        aa = Anderson(self.anderson_depth, flow.comm)
        G = None  # the element rates of the current velocity (None before the first solve)
        newton_run = 0  # consecutive exact Newton steps
        estimate = np.inf  # the next change estimated after an exact Newton step
        failed = False  # a line search failed in this step
        res = None  # the residual at (u, secant at D) and its norm, when known
        for k in range(self.max_iterations):
            if exact:  # from the first solve of a warm step, on while Newton contracts
                newton = newton_ok and (
                    (self.warm and k == 0)
                    or (newton_run >= 1 and _contracting(hist, newton_run))
                    or (k >= (1 if self.warm else self.picard_steps)
                        and hist[-1] < (NEWTON_SWITCH if failed else EXACT_SWITCH))
                )
            else:
                newton = newton_ok and (
                    (self.warm and k >= 1)
                    or (k >= self.picard_steps and bool(hist) and hist[-1] < NEWTON_SWITCH)
                )
            if newton and exact:
                if G is None:
                    G = flow.element_D()
                if D is not G:  # Newton linearizes at the rates of the current velocity
                    D, res = G, None
                    S.set_viscosity(flow.law.secant(A, D))
                out = consistent_newton_step(flow, A, D, res)
                if out is None:  # the line search failed: Picard until the change is small
                    failed, res, newton_run = True, None, 0
                    hist.append(hist[-1] if hist else np.inf)
                    continue
                G, res, f_before = out
                change = _relative_change(G, D, flow.comm)
                # the next change, estimated: this one times the residual's reduction
                estimate = change * res[1] / f_before if f_before > 0 else 0.0
            else:
                res = None
                r = S.residual()  # secant viscosity at the current D
                if newton:
                    S.set_viscosity(flow.law.tangent(A, D))
                u_old = u.FV().NumPy().copy()
                S.correct(r)
                G = flow.element_D()
                change = _relative_change(G, D, flow.comm)
                if newton and k > 0 and change > hist[-1]:
                    # Newton made it worse: undo, continue with accelerated Picard for the run
                    newton_ok = self.newton = False
                    u.FV().NumPy()[:] = u_old
                    G = None
                    S.set_viscosity(flow.law.secant(A, D))
                    hist.append(hist[-1])
                    continue
            hist.append(change)
            if not np.isfinite(change):
                raise NonFiniteError(step, "non-finite velocity in the nonlinear iteration")
            newton_run = newton_run + 1 if newton and exact else 0
            if change < self.tol or (newton and exact and SAFETY * estimate < self.tol):
                self.history, self.warm = hist, newton_ok
                if not (newton and exact):  # the line search set the secant at G already
                    S.set_viscosity(flow.law.secant(A, G))
                return k + 1, G
            if newton:
                D = G
            else:
                D = aa.update(D, G)
                S.set_viscosity(flow.law.secant(A, D))
        self.history = hist
        raise NonlinearSolveError(
            step,
            f"nonlinear iteration not converged in {self.max_iterations} solves "
            f"(last relative changes of D: {', '.join(f'{h:.2e}' for h in hist[-8:])}; "
            f"tol {self.tol}); a rate-dependent law may lack strong ellipticity here "
            "(fiberflow.ellipticity): refine the mesh, lower beta, or lag the viscosity",
        )


def residual_norm(flow: Any, A: Array, D: Array) -> tuple[Any, float]:
    """The residual ``F(u)`` with the secant viscosity at ``D`` (set on the solver) and its
    Euclidean norm over the free rows (NGSolve's ``Norm``: over all ranks under MPI)."""
    flow.S.set_viscosity(flow.law.secant(A, D))
    r = flow.S.residual()
    return r, float(r.Norm())


def consistent_newton_step(flow: Any, A: Array, D: Array,
                           res: tuple[Any, float] | None = None
                           ) -> tuple[Array, tuple[Any, float], float] | None:  # fmt: skip
    """One exact Newton step for the element-mean viscosity, with a backtracking line search;
    returns the new element rates, the residual there (:func:`residual_norm`) and the residual
    norm before, or ``None`` (velocity restored) when the search fails.

    The residual is ``F(u)(v) = sum_K int_K V_K(Dbar_K(u)) eps(u) : eps(v) dx + ...`` (the
    viscosity of element ``K`` evaluated at its mean rate ``Dbar_K``, applied to the pointwise
    ``eps(u)``), so its Jacobian is the secant matrix plus ``sum_K [int_K dV_K/dD [Dbar_K(du)]
    eps(u) : eps(v) dx]`` (:meth:`StokesSolver.mean_strain_coupling
    <fiberflow.fem.stokes.StokesSolver.mean_strain_coupling>`, from
    :meth:`ElementLaw.secant_derivative <fiberflow.fem.material.ElementLaw.secant_derivative>`).
    ``D`` must be the rates of the current velocity, with the secant at ``D`` set (``res``: the
    residual there, if known). The step ``du`` is accepted at the largest ``a = 2^-j`` (``j <=``
    :data:`LINE_SEARCH_STEPS`) with ``|F(u + a du)| <= (1 - ARMIJO a) |F(u)|`` (Armijo
    backtracking on the merit ``|F|``; Nocedal & Wright 2006, Numerical Optimization, Sec. 11.5:
    the exact Newton direction is a descent direction of it). A singular tangent (the law is
    not strongly elliptic) counts as a failed search; a residual at round-off
    (:data:`ROUNDOFF`) is accepted.
    """
    from .errors import SolverError

    S = flow.S
    r0, f0 = res if res is not None else residual_norm(flow, A, D)
    u = S.up.vec.FV().NumPy()
    u_old = u.copy()
    try:
        factors = flow.law.secant_factors(A, D)
        if factors is None:
            coupling = S.mean_strain_coupling(flow.law.secant_derivative(A, D))
        else:
            coupling = S.mean_strain_coupling(factors=factors)
        S.correct(r0, coupling=coupling)
    except SolverError:
        u[:] = u_old
        S.set_viscosity(flow.law.secant(A, D))
        return None
    step = u_old - u
    a = 1.0
    for _ in range(LINE_SEARCH_STEPS + 1):
        G = flow.element_D()
        r, f = residual_norm(flow, A, G)
        if np.isfinite(f) and (f <= (1.0 - ARMIJO * a) * f0 or f <= ROUNDOFF * S.residual_scale):
            return G, (r, f), f0
        a *= 0.5
        u[:] = u_old - a * step
    u[:] = u_old
    S.set_viscosity(flow.law.secant(A, D))
    return None


def _contracting(hist: list[float], run: int) -> bool:
    """Whether the last of ``run`` consecutive Newton steps contracted: its change below
    :data:`NEWTON_KEEP` and below the change before it (the first of a run: below
    :data:`NEWTON_KEEP` only)."""
    return hist[-1] < NEWTON_KEEP and (run < 2 or hist[-1] < hist[-2])


def _relative_change(G: Array, D: Array, comm: Any | None) -> float:
    """``|G - D| / |G|`` (Frobenius norms over all elements, all ranks under MPI)."""
    if comm is None:
        return float(np.linalg.norm(G - D) / max(np.linalg.norm(G), 1e-300))
    sq = _par.total([np.sum((G - D) ** 2), np.sum(G**2)], comm)
    return float(np.sqrt(sq[0]) / max(np.sqrt(sq[1]), 1e-300))
