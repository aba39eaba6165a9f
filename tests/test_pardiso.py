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
