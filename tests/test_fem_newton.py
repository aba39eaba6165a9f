"""The consistent Newton tangent of the element-mean viscosity (issue 15, item 3).

The viscosity of element ``K`` is evaluated at its mean rate ``Dbar_K(u)`` and applied to the
pointwise ``eps(u)``; the exact Jacobian adds the coupling through ``Dbar_K``. Checked here: the
derivative of ``eta_iiso`` (paper eq. 7) and of the Mandel secant against finite differences, the
mean-strain map against what the flow computes (NGSolve's order-0 ``Set``, on curved elements),
the whole tangent against finite differences of the discrete residual, the line search's
fallback, and the solves per step of a coarse no-slip IISO run.
"""

from __future__ import annotations

import numpy as np
import pytest

from fiberflow.closures import closure
from fiberflow.tensors import from_mandel2, to_mandel2
from fiberflow.viscosity import IISO, PowerLaw, Tensorial

RNG = np.random.default_rng(15)


def _orientations(n: int) -> np.ndarray:
    """Random valid second-order orientation tensors (symmetric, trace 1, PSD)."""
    M = RNG.standard_normal((n, 3, 3))
    A = M @ np.swapaxes(M, 1, 2)
    return A / np.trace(A, axis1=1, axis2=2)[:, None, None]


def _rates(n: int) -> np.ndarray:
    M = RNG.standard_normal((n, 3, 3))
    return 0.5 * (M + np.swapaxes(M, 1, 2))


# ------------------------------------------------------------------------- model derivatives
@pytest.mark.parametrize("eta", [1e5, PowerLaw(K=1e5, n=0.4)])
def test_eta_gradient_matches_central_differences(eta):
    m = IISO(eta=eta, beta=99.0)
    D, AA = _rates(50), closure(_orientations(50), "IBOF")
    E = _rates(50)
    h = 1e-6  # central differences: truncation ~h^2 |D|^-2 ~ 1e-12, round-off ~1e-16/h ~ 1e-10
    fd = (m.eta_iiso(D + h * E, AA) - m.eta_iiso(D - h * E, AA)) / (2 * h)
    an = np.einsum("kij,kij->k", m.eta_gradient(D, AA), E)
    np.testing.assert_allclose(an, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


def test_eta_gradient_consistent_with_tangent_and_zero_at_rest():
    """``tangent = 2 eta_iiso Idev + 2 D' (x) d eta_iiso/dD`` (product rule of paper eq. 8)."""
    from fiberflow.tensors import I4_DEV, dev

    m = IISO(eta=2.0, beta=9.0)
    D, AA = _rates(20), closure(_orientations(20), "IBOF")
    T = m.tangent(D, AA)
    s, g = m.eta_iiso(D, AA), m.eta_gradient(D, AA)
    ref = 2 * s[:, None, None, None, None] * I4_DEV + 2 * dev(D)[..., None, None] * g[
        :, None, None]
    np.testing.assert_allclose(T, ref, rtol=1e-12, atol=1e-12 * np.abs(T).max())
    assert np.all(m.eta_gradient(np.zeros((2, 3, 3)), AA[:2]) == 0.0)


def test_secant_derivative_analytic_and_by_differences():
    """IISO: ``2 Idev (x) d eta_iiso/dD``; a law without ``eta_gradient`` (shear-thinning
    tensorial) by central differences, compared with its closed form ``d V/d D_m = V eta'/eta *
    2 d_m`` (``d gdot = 2 d : dD``)."""
    from fiberflow.fem.material import ElementLaw

    A, D = _orientations(30), _rates(30)
    law = ElementLaw(IISO(eta=1e5, beta=99.0), "IBOF")
    N = law.secant_derivative(A, D)
    h = 1e-6 * np.linalg.norm(D, axis=(1, 2))
    for m in range(6):
        E = from_mandel2(np.eye(6)[m]) * h[:, None, None]
        fd = (law.secant(A, D + E) - law.secant(A, D - E)) / (2 * h[:, None, None])
        np.testing.assert_allclose(N[..., m], fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    pl = PowerLaw(K=1e5, n=0.5, gdot_min=1e-9)
    law = ElementLaw(Tensorial(eta=pl, beta=9.0), "IBOF")
    N = law.secant_derivative(A, D)  # FD_STEP = 1e-5: error ~1e-10 relative
    V = law.secant(A, D)
    Dd = D - np.trace(D, axis1=1, axis2=2)[:, None, None] * np.eye(3) / 3
    g = np.sqrt(2 * np.einsum("kij,kij->k", Dd, Dd))
    dlog = pl.gdot_deta(g) / pl(g) / g  # eta' / eta
    ref = V[..., None] * (dlog[:, None] * to_mandel2(2 * Dd / g[:, None, None]))[:, None, None]
    np.testing.assert_allclose(N, ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())
    assert not np.any(ElementLaw(Tensorial(eta=1.0, beta=9.0), "IBOF").secant_derivative(A, D))


# ------------------------------------------------------------------------ the FE tangent
ngsolve = pytest.importorskip("ngsolve")

SMALL = dict(model="iiso", eta=1e5, beta=99.0, bc="noslip", compression=0.02, maxh=15.0,
             n_steps=2, layers=2, progress=False)


@pytest.fixture(scope="module")
def flow():
    """The flow of a two-step no-slip IISO run, at its end: a deformed (curved P2) mesh."""
    from fiberflow.fem import paper_A0, simulate

    box = {}

    def grab(fl, A):
        box["flow"], box["A"] = fl, np.broadcast_to(paper_A0(), (fl.ne, 3, 3)).copy()
        return np.broadcast_to(np.diag([0.5, 0.5, -1.0]), (fl.ne, 3, 3)).copy()

    simulate(paper_A0(), D_init=grab, **SMALL)
    return box["flow"], box["A"]


def test_mean_strain_map_is_what_the_flow_computes(flow):
    """On curved elements NGSolve's order-0 ``Set`` is not the physical mean (it divides by the
    one-point measure): the map must reproduce it, to round-off."""
    fl, _ = flow
    dofs, B = fl.S.mean_strain_map()
    u = fl.S.up.components[0].vec.FV().NumPy()
    Dm = np.einsum("kmb,kb->km", B, u[dofs])
    ref = to_mandel2(fl.element_D())
    np.testing.assert_allclose(Dm, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    from ngsolve import CF, Integrate

    vol = np.asarray(Integrate(CF(1.0), fl.mesh, element_wise=True, order=6))
    vol0 = np.asarray(Integrate(CF(1.0), fl.mesh, element_wise=True, order=0))
    assert np.abs(vol0 / vol - 1).max() > 1e-8  # the mesh is curved: the distinction matters


def _residual(fl, A, x):
    S = fl.S
    S.up.vec.FV().NumPy()[:] = x
    S.set_viscosity(fl.law.secant(A, fl.element_D()))
    return S.residual().FV().NumPy().copy()


def test_tangent_matches_finite_differences_of_the_residual(flow):
    fl, A = flow
    S = fl.S
    x0 = S.up.vec.FV().NumPy().copy()
    nV = S.V.ndof
    free = np.ones(len(x0), bool)
    free[:nV][S.dirichlet_mask()] = False
    dx = RNG.standard_normal(len(x0)) * free
    dofs, B = S.mean_strain_map()
    scale = np.linalg.norm(to_mandel2(fl.element_D()))
    dx *= scale / np.linalg.norm(np.einsum("kmb,kb->km", B, dx[:nV][dofs]))  # |Dbar(dx)| = |Dbar|
    D = fl.element_D()
    dofs, P = S.mean_strain_coupling(fl.law.secant_derivative(A, D))
    dofs2, P2 = S.mean_strain_coupling(factors=fl.law.secant_factors(A, D))  # IISO: V0 (x) g
    assert np.array_equal(dofs, dofs2)
    np.testing.assert_allclose(P2, P, rtol=0, atol=1e-13 * np.abs(P).max())  # same sums
    S.set_viscosity(fl.law.secant(A, D))
    v = S.up.vec.CreateVector()
    w = v.CreateVector()
    v.FV().NumPy()[:] = dx
    S.a.Apply(v, w)
    Kdx = w.FV().NumPy().copy()
    Jdx = Kdx.copy()
    np.add.at(Jdx, dofs, np.einsum("kab,kb->ka", P, dx[:nV][dofs]))
    h = 1e-4  # central differences, relative step 1e-4 of the rates: truncation ~1e-8
    fd = (_residual(fl, A, x0 + h * dx) - _residual(fl, A, x0 - h * dx)) / (2 * h)
    _residual(fl, A, x0)
    err = np.linalg.norm((Jdx - fd)[free]) / np.linalg.norm(fd[free])
    err_secant = np.linalg.norm((Kdx - fd)[free]) / np.linalg.norm(fd[free])
    assert err < 1e-6, err  # observed 4e-8 (the O(h^2) truncation)
    assert err_secant > 1e-2, err_secant  # the coupling matters: without it 4e-2 off


def test_failed_line_search_restores_the_velocity(flow, monkeypatch):
    import fiberflow.fem.nonlinear as nl

    fl, A = flow
    x0 = fl.S.up.vec.FV().NumPy().copy()
    D = fl.element_D()
    fl.S.set_viscosity(fl.law.secant(A, D))
    monkeypatch.setattr(nl, "ARMIJO", 2.0)  # no step can reduce |F| by (1 - 2a): always fails
    assert nl.consistent_newton_step(fl, A, D) is None
    assert np.array_equal(fl.S.up.vec.FV().NumPy(), x0)


def test_newton_converges_quadratically_near_a_solution(flow):
    """From a converged state with the plate speed raised by 1 %: ``eta_iiso`` depends on the
    direction of ``D`` only (paper eq. 7), so the exact solution is 1.01 times the converged
    one, and each Newton error is at most ``M e^2`` of the one before (quadratic convergence;
    ``M = 300``: observed 24, 36, 41, the nonlinearity of ``beta = 99``)."""
    from fiberflow.fem.nonlinear import NonlinearIteration, consistent_newton_step

    fl, A = flow
    S = fl.S
    it = NonlinearIteration("anderson", tol=1e-12, max_iterations=300)
    _, D = it.solve(fl, A, fl.element_D(), 0)
    exact = 1.01 * D
    u = S.up.components[0].vec.FV().NumPy()
    u[S.dirichlet_mask()] *= 1.01  # the plates' new speed: a jump in the boundary layer
    S.set_viscosity(fl.law.secant(A, D))
    e = []
    for _ in range(4):
        D, _, _ = consistent_newton_step(fl, A, D)
        e.append(np.linalg.norm(D - exact) / np.linalg.norm(exact))
    assert all(e[k + 1] < 300 * e[k] ** 2 for k in range(3)), e
    assert e[3] < 1e-5, e  # observed 5e-7


def test_coarse_noslip_iiso_solves_per_step():
    """Exact Newton: few solves per step once warm. Coarse paper case (maxh 15, 2 layers, 7
    steps to 14 %): step 0 starts cold (Anderson-Picard from the equibiaxial guess, then Newton,
    plus the starting midpoint solve), steps 1-2 are still on the ramp; every later step is warm
    and takes at most 3 solves (observed 1-3: the predicted guess is 1e-2 off on these large
    steps, and one or two Newton solves reach the tolerance by the residual estimate). The mean
    over all steps, the cold ones included, is bounded by 6 (observed 4.63 = 37/8; 4.75 = 38/8
    before the predictor; Anderson-Picard with the pointwise tangent took 11 = 88/8, issue 15)."""
    from fiberflow.fem import paper_A0, simulate

    r = simulate(paper_A0(), model="iiso", eta=1e5, beta=99.0, bc="noslip", compression=0.14,
                 maxh=15.0, n_steps=7, layers=2, progress=False)  # fmt: skip
    its = np.asarray(r.iterations)
    assert np.all(its[3:] <= 3), its
    assert its.mean() <= 6.0, its


def test_predictor_gives_one_solve_per_warm_step():
    """The extrapolated first guess (:class:`fiberflow.fem.stepper.Predictor`) on a coarse
    no-slip IISO run with the paper run's step (maxh 15, 2 layers, 15 steps to 14 %; 2 s).
    After the orientation's start near the plates (steps 0-7: the guess is 1e-2 off there) the
    quadratic extrapolation is within about 1.5e-3 of the rates, so one exact Newton solve
    reaches the stopping estimate (``SAFETY * estimate < tol``): observed one solve on each of
    steps 8-15, two without the predictor (the first solve absorbs the step's change of about
    2e-2). The mean over all steps is bounded by 3.5: observed 50 solves / 15 steps = 3.33, 55 /
    15 = 3.67 without the predictor."""
    from fiberflow.fem import paper_A0, simulate

    r = simulate(paper_A0(), model="iiso", eta=1e5, beta=99.0, bc="noslip", compression=0.14,
                 maxh=15.0, n_steps=15, layers=2, progress=False)  # fmt: skip
    its = np.asarray(r.iterations)
    assert its[8:].mean() <= 1.5, its
    assert its.sum() / 15 <= 3.5, its


def test_predictor_extrapolates_quadratics_exactly_and_checkpoints():
    """Lagrange extrapolation through the last three solves is exact for a solution quadratic
    in the travel (unevenly spaced, at another drive speed each: the guess is per unit speed,
    returned at the last speed); with two solves it is linear; a repeat at the same travel
    replaces the last solve; the checkpoint arrays restore the same prediction."""
    from fiberflow.fem.stepper import Predictor

    a, b, c = RNG.standard_normal((3, 7))

    def x(s):
        return a + b * s + c * s * s

    p = Predictor()
    assert p.increment(1.0) is None
    p.push(0.0, 2.0 * x(0.0), 2.0)
    assert p.increment(1.0) is None
    p.push(0.3, 0.5 * (x(0.3) + 1.0), 0.5)
    p.push(0.3, 0.5 * x(0.3), 0.5)  # the same travel again: replaces the last solve
    lin = x(0.3) + (0.9 - 0.3) / 0.3 * (x(0.3) - x(0.0))
    np.testing.assert_allclose(p.increment(0.9), 0.5 * (lin - x(0.3)), rtol=1e-12, atol=1e-12)
    p.push(0.5, 3.0 * x(0.5), 3.0)
    np.testing.assert_allclose(p.increment(0.9), 3.0 * (x(0.9) - x(0.5)), rtol=1e-12,
                               atol=1e-12)  # fmt: skip
    assert p.increment(0.5) is None  # no extrapolation to a travel already solved
    q = Predictor()
    q.restore(p.state())
    assert np.array_equal(q.increment(0.9), p.increment(0.9))


def test_drive_speed_change_scales_the_guess(flow):
    """``set_drive_velocity(scale_guess=True)``: new Dirichlet data ``c`` times the old scale the
    whole solution by ``c`` (exact for IISO, paper eq. 7); without it only the data change."""
    from fiberflow.fem.nonlinear import NonlinearIteration

    fl, _ = flow
    S = fl.S
    x0 = S.up.vec.FV().NumPy().copy()
    free = ~S.dirichlet_mask()
    S.set_drive_velocity(1.0)
    x1 = S.up.vec.FV().NumPy().copy()
    S.set_drive_velocity(2.5, scale_guess=True)
    x2 = S.up.vec.FV().NumPy().copy()
    np.testing.assert_allclose(x2, 2.5 * x1, rtol=1e-14, atol=1e-14 * np.abs(x1).max())
    S.set_drive_velocity(1.0)
    nV = S.V.ndof
    assert np.array_equal(S.up.vec.FV().NumPy()[:nV][free], x2[:nV][free])  # not scaled back
    S.up.vec.FV().NumPy()[:] = x0
    assert NonlinearIteration("auto").exact_newton(S)  # serial, direct
    assert not NonlinearIteration("anderson").exact_newton(S)


def test_isotropic_scalar_rows_match_the_field_form(flow):
    """For ``V0 = 2 Idev`` (IISO) the coupling rows come from a form without the 36-component
    ``V0`` field; on the curved mesh they equal the field form's rows to round-off (1e-13 of
    the largest: the same products summed in another order)."""
    from fiberflow.fem.stokes import ISO_DEV

    fl, _ = flow
    S = fl.S
    V0 = np.broadcast_to(ISO_DEV, (fl.ne, 6, 6)).copy()
    dofs, c = S._scalar_rows(V0)
    f = S._tangent_forms()
    f["gV0"].vec.FV().NumPy()[:] = V0.reshape(-1)
    dofs_ref, c_ref = S._element_rows(f["scalar"], nm=1)
    assert np.array_equal(dofs, dofs_ref)
    np.testing.assert_allclose(c, c_ref[:, 0, :], rtol=0, atol=1e-13 * np.abs(c_ref).max())
    V0[0, 0, 1] += 1e-6  # not 2 Idev: the field form
    _, c2 = S._scalar_rows(V0)
    assert not np.array_equal(c2, c)
