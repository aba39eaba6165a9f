"""MKL PARDISO Cholesky (optional ``mkl`` wheel) and its use as the Stokes velocity factor.

Oracles: scipy's SuperLU (``spsolve``) for the factor, NGSolve's own ``sparsecholesky`` for the
inverse on free dofs, the assembled compound matrix for the iterative solver's block operator.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from fiberflow.fem import pardiso

needs_mkl = pytest.mark.skipif(not pardiso.available(), reason="MKL PARDISO not installed (mkl)")


def _spd(n: int = 400, seed: int = 0) -> sp.csr_matrix:
    """2D five-point Laplacian plus a random symmetric perturbation and a diagonal shift."""
    m = int(np.sqrt(n))
    T = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    L = sp.kronsum(T, T)
    R = sp.random(m * m, m * m, density=2.0 / n, random_state=seed)
    R = 0.1 * (R + R.T)
    return (L + R + sp.identity(m * m) * (abs(R).sum(axis=1).max() + 0.1)).tocsr()


@needs_mkl
def test_solve_matches_superlu_full_and_upper():
    """Round-off only: the matrix is well conditioned (cond < 1e3), so 1e-10 relative."""
    M = _spd()
    b = np.random.default_rng(1).standard_normal((M.shape[0], 3))
    ref = spsolve(M.tocsc(), b)
    for given in (M, sp.triu(M, format="csr"), M.tocoo()):
        f = pardiso.PardisoCholesky(given)
        x = f.solve(b)
        assert np.linalg.norm(x - ref) <= 1e-10 * np.linalg.norm(ref)
        assert f.nnz_factor >= sp.triu(M).nnz and f.factor_bytes > 0
    np.testing.assert_allclose(f.solve(b[:, 0]), ref[:, 0], rtol=1e-10, atol=0)


@needs_mkl
def test_single_precision_is_a_preconditioner():
    """Single precision factor: error ~ cond * 6e-8; cond < 1e3 here, so below 1e-4, above 1e-12
    (it must not silently be the double factor)."""
    M = _spd()
    b = np.random.default_rng(2).standard_normal(M.shape[0])
    ref = spsolve(M.tocsc(), b)
    err = np.linalg.norm(pardiso.PardisoCholesky(M, single=True).solve(b) - ref)
    assert 1e-12 * np.linalg.norm(ref) < err < 1e-4 * np.linalg.norm(ref)


@needs_mkl
def test_errors_are_named():
    M = _spd()
    with pytest.raises(pardiso.PardisoError, match="not positive definite"):
        pardiso.PardisoCholesky(-M)
    with pytest.raises(ValueError, match="row 2 of the upper triangle is empty"):
        Z = M.tolil()
        Z[2, :] = 0.0
        Z[:, 2] = 0.0
        pardiso.PardisoCholesky(Z.tocsr())
    with pytest.raises(ValueError, match="square"):
        pardiso.PardisoCholesky(sp.csr_matrix(np.ones((2, 3))))
    f = pardiso.PardisoCholesky(M)
    with pytest.raises(ValueError, match="rows"):
        f.solve(np.ones(3))
    f.release()
    f.release()  # idempotent
    with pytest.raises(pardiso.PardisoError, match="released"):
        f.solve(np.ones(M.shape[0]))


def test_missing_library_is_reported(monkeypatch, tmp_path):
    monkeypatch.setenv("FIBERFLOW_MKL_RT", str(tmp_path / "libmkl_rt.so.none"))
    pardiso._library.cache_clear()
    try:
        assert not pardiso.available()
        with pytest.raises(pardiso.PardisoError, match="pip install mkl"):
            pardiso.PardisoCholesky(sp.identity(3, format="csr"))
    finally:
        monkeypatch.delenv("FIBERFLOW_MKL_RT")
        pardiso._library.cache_clear()


@needs_mkl
@pytest.mark.parametrize("storage", ["full", "lower"])
def test_ngsolve_inverse_matches_sparsecholesky(storage):
    """The BaseMatrix wrapper on free dofs equals NGSolve's ``Inverse(freedofs)`` (round-off),
    for full and for symmetric (lower-triangle) storage."""
    ngs = pytest.importorskip("ngsolve")
    from netgen.geom2d import unit_square

    mesh = ngs.Mesh(unit_square.GenerateMesh(maxh=0.1))
    V = ngs.H1(mesh, order=2, dirichlet="left|bottom")
    u, v = V.TnT()
    lower = storage == "lower"
    a = ngs.BilinearForm(V, symmetric=lower, symmetric_storage=lower)
    a += (ngs.grad(u) * ngs.grad(v) + u * v) * ngs.dx
    a.Assemble()
    free = np.array([V.FreeDofs()[i] for i in range(V.ndof)])
    inv = pardiso.ngsolve_inverse(a.mat, free)
    ref = a.mat.Inverse(V.FreeDofs(), inverse="sparsecholesky")
    b = a.mat.CreateColVector()
    b.FV().NumPy()[:] = np.random.default_rng(3).standard_normal(V.ndof)
    x, y = (inv * b).Evaluate().FV().NumPy(), (ref * b).Evaluate().FV().NumPy()
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-11 * np.abs(y).max())
    assert np.all(x[~free] == 0.0)
    inv.release()


# --------------------------------------------------- the whole saddle-point system (direct)
def _saddle(n: int = 300, m: int = 60, seed: int = 1, skew: float = 0.0) -> sp.csr_matrix:
    """``[[K, B^T], [B, 0]]``: ``K`` the SPD test matrix (plus ``skew`` times a random
    nonsymmetric part), ``B`` a random full-rank ``m x n`` block, a zero diagonal block."""
    K = _spd(n, seed)
    if skew:
        R = sp.random(K.shape[0], K.shape[0], density=4.0 / n, random_state=seed + 1)
        K = (K + skew * R).tocsr()
    rng = np.random.default_rng(seed)
    B = sp.random(m, K.shape[0], density=0.05, random_state=seed + 2) + sp.eye(
        m, K.shape[0], k=3 * int(rng.integers(1, 5)))  # fmt: skip
    Z = sp.csr_matrix((m, m))
    M = sp.bmat([[K, B.T], [B, Z]], format="csr")
    M.setdiag(M.diagonal())  # the zero diagonal stored explicitly (PARDISO needs it, type -2)
    M.sort_indices()
    return M


@needs_mkl
@pytest.mark.parametrize("symmetric", [True, False])
def test_lu_matches_superlu_and_refactors_on_the_pattern(symmetric):
    """PardisoLU (types -2 and 11) against SuperLU on a saddle-point matrix with a zero
    block; a second matrix with other values on the same pattern is factored without a new
    analysis (the nonsymmetric one: one more, with matching, see below). Tolerance 1e-10: the
    condition number is about 1e4, round-off 1e-12."""
    M = _saddle(skew=0.0 if symmetric else 0.3)
    M2 = M.copy()  # other values on the pattern, symmetric where M is: (1 + f_i + f_j) M_ij
    f = 0.5 * np.random.default_rng(5).random(M.shape[0])
    rows = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
    M2.data = M.data * (1.0 + f[rows] + f[M.indices])
    b = np.random.default_rng(4).standard_normal(M.shape[0])
    P = sp.triu(M, format="csr") if symmetric else M
    lu = pardiso.PardisoLU(P.indptr, P.indices, P.data, symmetric=symmetric)
    for A in (M, M2):
        P = sp.triu(A, format="csr") if symmetric else A
        lu.factor(P.data)
        x, ref = lu.solve(b), spsolve(A.tocsc(), b)
        np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
        assert lu.backward_error(b, x) < 1e-14  # round-off (observed 2e-17)
    # this nonsymmetric matrix perturbs pivots beyond repair by refinement (backward error
    # 1e-6): the solve analyzed it again with weighted matching
    assert lu.matching == (not symmetric)
    assert lu.factorizations == (2 if symmetric else 3)
    lu.release()
    with pytest.raises(pardiso.PardisoError, match="released"):
        lu.factor()


@needs_mkl
def test_lu_rejects_inconsistent_input():
    M = sp.triu(_saddle(), format="csr")
    with pytest.raises(ValueError, match="inconsistent CSR"):
        pardiso.PardisoLU(M.indptr, M.indices, M.data[:-1], symmetric=True)
    lu = pardiso.PardisoLU(M.indptr, M.indices, M.data, symmetric=True)
    with pytest.raises(ValueError, match="values for a pattern"):
        lu.factor(M.data[:-1])
    with pytest.raises(pardiso.PardisoError, match="no factorization"):
        lu.solve(np.zeros(M.shape[0]))


def _squeeze_solver(bc: str, **kw):
    from fiberflow.fem.mesh import cylinder_mesh
    from fiberflow.fem.squeeze import plate_conditions
    from fiberflow.fem.stokes import StokesSolver

    cm = cylinder_mesh(maxh=15.0, layers=2)
    kappa = 1e-6 * 1e5 / cm.height if bc == "slip" else 0.0
    return cm, StokesSolver(cm.mesh, plate_conditions(cm, bc, kappa), eta_ref=1e5,
                            solver="direct", **kw)  # fmt: skip


@needs_mkl
@pytest.mark.parametrize("bc", ["slip", "noslip"])
@pytest.mark.parametrize("law", ["isotropic", "anisotropic", "nonsymmetric"])
def test_direct_pardiso_matches_umfpack(bc, law):
    """The whole Taylor-Hood system solved with PARDISO (type -2 for a symmetric viscosity,
    11 otherwise) equals NGSolve's UMFPACK ``Inverse(freedofs)``, the Dirichlet data included,
    on a deformed (curved) mesh. Tolerance 1e-9 of the largest value: the system's condition
    number at beta ~ 10 and gamma = 100 eta is about 1e8 (observed differences 1e-14 .. 1e-12)."""
    ngs = pytest.importorskip("ngsolve")
    from fiberflow.tensors import I4_DEV, to_mandel4

    rng = np.random.default_rng(2)
    out = {}
    for direct in ("umfpack", "pardiso"):
        cm, S = _squeeze_solver(bc, direct=direct)
        ne = cm.mesh.ne
        eta = 1e5 * (1.0 + rng.random(ne)) if direct == "umfpack" else out["eta"]
        Vm = eta[:, None, None] * to_mandel4(2.0 * I4_DEV)
        if law != "isotropic":
            Vm = Vm + 1e6 * np.diag(np.arange(1.0, 7.0))
        if law == "nonsymmetric":
            Vm[:, 0, 1] += 2e5
        disp = ngs.GridFunction(S.V)
        disp.vec.FV().NumPy()[:] = 0.05 * np.random.default_rng(0).standard_normal(S.V.ndof)
        cm.mesh.SetDeformation(disp)
        try:
            S.set_viscosity(Vm)
            assert S.isotropic == (law == "isotropic")
            assert S.symmetric_viscosity == (law != "nonsymmetric")
            S.solve(2.0)
        finally:
            cm.mesh.UnsetDeformation()
        out[direct] = S.up.vec.FV().NumPy().copy()
        out["eta"] = eta
        if direct == "pardiso":
            assert S._lu.analyses == 1
            mask = S.dirichlet_mask()
    ref, x = out["umfpack"], out["pardiso"]
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    nv = len(mask)
    assert np.array_equal(x[:nv][mask], ref[:nv][mask])  # the Dirichlet data, untouched


@needs_mkl
def test_direct_pardiso_analyses_once_per_pattern():
    """Factorizations of new values (a new viscosity) on the same mesh reuse the analysis;
    a symmetric and a nonsymmetric matrix have one analysis each."""
    from fiberflow.tensors import I4_DEV, to_mandel4

    cm, S = _squeeze_solver("noslip", direct="pardiso")
    V0 = to_mandel4(2e5 * I4_DEV) + 1e6 * np.eye(6)
    for c in (1.0, 2.0, 3.0):
        S.set_viscosity(np.broadcast_to(c * V0, (cm.mesh.ne, 6, 6)).copy())
        S.solve(1.0)
    assert S._lu.analyses == 1
    V1 = V0.copy()
    V1[0, 1] += 1e5
    S.set_viscosity(np.broadcast_to(V1, (cm.mesh.ne, 6, 6)).copy())
    S.solve(1.0)
    S.set_viscosity(np.broadcast_to(V0, (cm.mesh.ne, 6, 6)).copy())
    S.solve(1.0)
    assert S._lu.analyses == 2


def test_direct_choice_is_validated(monkeypatch):
    pytest.importorskip("ngsolve")
    with pytest.raises(ValueError, match="direct must be"):
        _squeeze_solver("slip", direct="mumps")
    monkeypatch.setattr(pardiso, "available", lambda: False)
    with pytest.raises(ValueError, match="needs MKL"):
        _squeeze_solver("slip", direct="pardiso")
    _, S = _squeeze_solver("slip")
    assert S.direct == "umfpack"  # without MKL: NGSolve's UMFPACK


def test_isotropic_form_is_the_mandel_form():
    """``a_iso`` (one scalar per element) assembles the matrix of the Mandel form for
    ``V_e = 2 eta_e Idev`` on a deformed (curved) mesh, to round-off (1e-13: the two sum the
    same products in another order); a viscosity that is not ``2 eta Idev`` takes ``a``."""
    ngs = pytest.importorskip("ngsolve")
    from fiberflow.tensors import I4_DEV, to_mandel4

    cm, S = _squeeze_solver("noslip")
    eta = 1e5 * (1.0 + np.random.default_rng(1).random(cm.mesh.ne))
    S.set_viscosity(eta[:, None, None] * to_mandel4(2.0 * I4_DEV))
    assert S.isotropic and S.form is S.a_iso
    disp = ngs.GridFunction(S.V)
    disp.vec.FV().NumPy()[:] = 0.05 * np.random.default_rng(0).standard_normal(S.V.ndof)
    cm.mesh.SetDeformation(disp)
    try:
        S.a.Assemble()
        S.a_iso.Assemble()
    finally:
        cm.mesh.UnsetDeformation()
    v, w = (np.asarray(f.mat.AsVector().FV().NumPy()) for f in (S.a, S.a_iso))
    np.testing.assert_allclose(w, v, rtol=0, atol=1e-13 * np.abs(v).max())
    Vm = eta[:, None, None] * to_mandel4(2.0 * I4_DEV)
    Vm[3, 5, 5] *= 1.0 + 1e-10  # one element off by more than round-off
    S.set_viscosity(Vm)
    assert not S.isotropic and S.form is S.a


@needs_mkl
def test_coarse_noslip_iiso_run_pardiso_equals_umfpack():
    """A whole coarse no-slip IISO run (exact Newton: nonsymmetric tangents, symmetric Picard
    solves) with PARDISO and with UMFPACK: the same solves per step and the same forces and
    orientations to 1e-8 relative (the nonlinear tolerance is 1e-4; the solvers differ by
    round-off: observed 1e-15 in the force, 2e-16 in A)."""
    pytest.importorskip("ngsolve")
    from fiberflow.fem import paper_A0, simulate

    kw = dict(model="iiso", eta=1e5, beta=99.0, bc="noslip", compression=0.04, maxh=15.0,
              n_steps=3, layers=2, progress=False)  # fmt: skip
    a = simulate(paper_A0(), direct="pardiso", **kw)
    b = simulate(paper_A0(), direct="umfpack", **kw)
    assert np.array_equal(a.iterations, b.iterations)
    np.testing.assert_allclose(a.force, b.force, rtol=1e-8, atol=0.0)
    np.testing.assert_allclose(a.A, b.A, rtol=0, atol=1e-8)
