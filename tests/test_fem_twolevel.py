"""The two-level (P2 -> P1) velocity preconditioner (fiberflow.fem.twolevel)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.fem.mesh import cylinder_mesh  # noqa: E402
from fiberflow.fem.squeeze import paper_A0, plate_conditions, simulate  # noqa: E402
from fiberflow.fem.stokes import StokesSolver  # noqa: E402
from fiberflow.fem.twolevel import TwoLevelPreconditioner, star_blocks  # noqa: E402


def test_star_blocks_by_hand():
    """Two triangles 0-1-2 and 1-3-2; edges (0,1) (1,2) (2,0) (1,3) (3,2); two components of
    nv + nedge = 9 scalar dofs each. The star of vertex 1 holds vertex 1 and edges 0, 1, 3."""
    ev = np.array([[0, 1], [1, 2], [2, 0], [1, 3], [3, 2]])
    free = np.ones(18, dtype=bool)
    blocks = star_blocks(ev, 4, 2, free)
    assert len(blocks) == 4
    scalar_1 = {1, 4 + 0, 4 + 1, 4 + 3}
    assert set(blocks[1].tolist()) == scalar_1 | {9 + d for d in scalar_1}
    assert set(blocks[3].tolist()) == {3, 7, 8, 12, 16, 17}
    # a fixed (Dirichlet) dof leaves every block; a vertex whose dofs are all fixed, no block
    free[[0, 9, 4, 13, 6, 15]] = False  # vertex 0 and its edges 0 and 2, both components
    blocks = star_blocks(ev, 4, 2, free)
    assert len(blocks) == 3
    assert all(free[b].all() for b in blocks)
    with pytest.raises(ValueError, match="free has 5 entries"):
        star_blocks(ev, 4, 2, free[:5])


def _velocity_block(beta: float = 99.0):
    """The assembled velocity block of the coarse no-slip tensorial squeeze (paper A0)."""
    from fiberflow.fem.material import ElementLaw, model_object

    cm = cylinder_mesh(maxh=6.0, layers=2)
    S = StokesSolver(cm.mesh, plate_conditions(cm, "noslip", 0.0), eta_ref=1e5,
                     solver="iterative")  # fmt: skip
    law = ElementLaw(model_object("tensorial", None, beta), "IBOF")
    S.set_viscosity(law.secant(np.broadcast_to(paper_A0(), (cm.mesh.ne, 3, 3)), None))
    S.a_v.Assemble()
    return S


def _dot(a, b) -> float:
    return float(np.dot(a.FV().NumPy(), b.FV().NumPy()))


def test_cycle_is_symmetric_positive_and_a_good_preconditioner():
    """``x . P y = y . P x`` (to 1e-12 of the norms: round-off of one cycle) and ``x . P x > 0``
    on random vectors; CG on the velocity block with it converges in few iterations: measured 11
    at beta = 99 on this mesh, 29 with the coarse solve left out; the bound 20 tells them
    apart."""
    from ngsolve.krylovspace import CGSolver

    S = _velocity_block()
    free = ~S.dirichlet_mask()
    pre = TwoLevelPreconditioner(S.a_v.mat, S.mesh, 3, free)
    n1, nv = S.V.ndof // 3, S.mesh.nv  # per component: the vertex dofs, then the edge dofs
    assert pre.coarse_dofs == sum(int(free[c * n1:c * n1 + nv].sum()) for c in range(3))
    P = pre.operator()
    rng = np.random.default_rng(1)
    x, y = S.a_v.mat.CreateColVector(), S.a_v.mat.CreateColVector()
    x.FV().NumPy()[:] = rng.standard_normal(len(free)) * free
    y.FV().NumPy()[:] = rng.standard_normal(len(free)) * free
    Px, Py = (P * x).Evaluate(), (P * y).Evaluate()
    lhs, rhs = _dot(x, Py), _dot(y, Px)
    assert abs(lhs - rhs) <= 1e-12 * x.Norm() * Py.Norm()
    assert _dot(x, Px) > 0.0
    cg = CGSolver(S.a_v.mat, P, tol=1e-8, maxiter=200)
    sol = cg.Solve(x)
    assert cg.iterations <= 20
    res = (S.a_v.mat * sol - x).Evaluate().FV().NumPy()[free]
    assert np.linalg.norm(res) <= 1e-7 * x.Norm()


def test_factor_choice_is_checked():
    S = _velocity_block()
    with pytest.raises(ValueError, match="factor must be 'pardiso' or 'sparsecholesky'"):
        TwoLevelPreconditioner(S.a_v.mat, S.mesh, 3, ~S.dirichlet_mask(), factor="lu")


@pytest.mark.parametrize("beta", [0.0, 99.0])
def test_squeeze_with_the_twolevel_preconditioner_matches_direct(beta):
    """The no-slip tensorial run with MinRes to 1e-12 and the two-level preconditioner equals the
    direct solve to 1e-9 (the linear tolerance, amplified by the saddle system's conditioning;
    the whole-factor preconditioner meets the same bound, test_fem_squeeze), and MinRes needs
    more iterations than with the whole factor (the price of not factoring it)."""
    kw = {"bc": "noslip", "maxh": 15.0, "layers": 2, "compression": 0.03, "n_steps": 2,
          "beta": beta, "progress": False}  # fmt: skip
    d = simulate(paper_A0(), "tensorial", solver="direct", **kw)
    t = simulate(paper_A0(), "tensorial", solver="iterative", preconditioner="twolevel",
                 factor="sparsecholesky", linear_tol=1e-12, **kw)  # fmt: skip
    f = simulate(paper_A0(), "tensorial", solver="iterative", factor="sparsecholesky",
                 linear_tol=1e-12, **kw)  # fmt: skip
    np.testing.assert_allclose(t.force, d.force, rtol=1e-9)
    np.testing.assert_allclose(t.semi_axes, d.semi_axes, rtol=1e-8)
    assert np.all(t.linear_iterations > f.linear_iterations)


def test_case_file_key():
    from fiberflow.case import CaseError, parse_case

    case = parse_case('[solver]\nlinear = "iterative"\npreconditioner = "twolevel"\n')
    assert case.simulate_kwargs()["preconditioner"] == "twolevel"
    with pytest.raises(CaseError, match="solver.preconditioner"):
        parse_case('[solver]\npreconditioner = "bddc"\n')
