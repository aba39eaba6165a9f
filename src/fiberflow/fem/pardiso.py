"""Sparse Cholesky factorization with Intel MKL PARDISO, for the Stokes solver's velocity block.

It needs the ``mkl`` wheel (a dependency of fiberflow on Linux x86_64), whose ``libmkl_rt``
this module loads with :mod:`ctypes`; nothing else of MKL is used. Without it
:func:`available` is ``False`` and the Stokes solver uses NGSolve's own sparse Cholesky.

Why: PARDISO orders with METIS nested dissection and factors in parallel supernodes (Schenk &
Gartner 2004, Future Gener. Comput. Syst. 20:475). On the velocity block of the paper's cylinder
(P2, ``beta = 99``, no slip, 280k free dofs) it measured 11.6 s and 1.9 GB of factor against
42.7 s and 3.0 GiB for NGSolve's minimum-degree ``sparsecholesky`` on the same two cores
(``benchmarks/bench_fem.py``). ``single=True`` stores the factor in single precision (PARDISO's
mixed-precision mode, ``iparm(28) = 1``): half the memory, good as a preconditioner, not as a
solver (about 1e-7 relative accuracy per application).

PARDISO interface and parameters: Intel oneMKL Developer Reference, "pardiso" and "pardiso iparm
Parameter". Matrix type 2 (real symmetric positive definite), upper triangle in zero-based CSR
(``iparm(35) = 1``), METIS ordering (``iparm(2) = 2``), no iterative refinement.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import time
from ctypes.util import find_library
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["FreeDofSolver", "PardisoCholesky", "PardisoError", "PardisoLU", "available",
           "ngsolve_inverse"]

_ERRORS = {
    -1: "input inconsistent",
    -2: "not enough memory",
    -3: "reordering problem",
    -4: "zero or negative pivot: the matrix is not positive definite",
    -5: "unclassified internal error",
    -6: "reordering failed",
    -7: "diagonal matrix is singular",
    -8: "32-bit integer overflow",
    -9: "not enough memory for the out-of-core solver",
    -10: "error opening out-of-core files",
    -11: "read/write error with out-of-core files",
}
_MTYPE_SPD = 2
_MTYPE_SYMMETRIC_INDEFINITE = -2
_MTYPE_NONSYMMETRIC = 11
#: Largest backward error of a :class:`PardisoLU` solve after perturbed pivots before the
#: analysis is repeated with weighted matching (round-off is ~1e-16; perturbation 1e-8 with
#: two refinement steps gave ~1e-6 on a random saddle-point matrix, tests/test_pardiso.py).
BACKWARD_TOL = 1e-12


class PardisoError(RuntimeError):
    """PARDISO is missing or returned an error code (named in the message)."""


def _candidates() -> list[str]:
    env = os.environ.get("FIBERFLOW_MKL_RT")
    if env:
        return [env]
    found = [p for p in (find_library("mkl_rt"),) if p]
    for root in {sys.prefix, sys.base_prefix}:
        found += sorted(glob.glob(os.path.join(root, "lib", "libmkl_rt.so*")), key=len)
    return found


@lru_cache(maxsize=1)
def _library() -> ctypes.CDLL | None:
    """``libmkl_rt`` (``FIBERFLOW_MKL_RT``, the linker path, then ``<prefix>/lib``), or None."""
    for path in _candidates():
        try:
            lib = ctypes.CDLL(path)
            lib.pardiso  # noqa: B018  (raises AttributeError if it is not MKL)
        except (OSError, AttributeError):
            continue
        lib.pardiso.restype = None
        return lib
    return None


def available() -> bool:
    """Whether MKL PARDISO can be loaded (the ``mkl`` wheel or ``FIBERFLOW_MKL_RT``)."""
    return _library() is not None


def _triangle(M: sp.csr_matrix) -> str | None:
    """``"upper"`` or ``"lower"`` if the CSR matrix ``M`` holds only that triangle, else None."""
    rows = np.repeat(np.arange(M.shape[0]), np.diff(M.indptr))
    if np.all(M.indices >= rows):
        return "upper"
    return "lower" if np.all(M.indices <= rows) else None


def _pardiso(lib: ctypes.CDLL, pt: NDArray, mtype: int, phase: int, a: NDArray, ia: NDArray,
             ja: NDArray, iparm: NDArray, b: NDArray, x: NDArray) -> None:
    """One ``pardiso`` call (one factor, ``maxfct = mnum = 1``); raises :class:`PardisoError`."""
    err = ctypes.c_int32(0)
    i32 = ctypes.POINTER(ctypes.c_int32)
    one = ctypes.c_int32(1)
    nrhs = ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])
    lib.pardiso(
        pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
        ctypes.byref(one), ctypes.byref(one), ctypes.byref(ctypes.c_int32(mtype)),
        ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(len(ia) - 1)),
        a.ctypes.data_as(ctypes.c_void_p), ia.ctypes.data_as(i32),
        ja.ctypes.data_as(i32), None, ctypes.byref(nrhs),
        iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
        b.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err),
    )  # fmt: skip
    if err.value != 0:
        what = _ERRORS.get(err.value, "unknown error")
        raise PardisoError(f"PARDISO phase {phase} failed with error {err.value}: {what}")


class _Handle:
    """A PARDISO handle on one CSR matrix (``_a``, ``_ia``, ``_ja``, type ``_mtype``): the call,
    the right-hand-side check and the release that both solvers share."""

    _dtype: type = np.float64

    def _call(self, phase: int, b: NDArray, x: NDArray) -> None:
        _pardiso(self._lib, self._pt, self._mtype, phase, self._a, self._ia, self._ja,
                 self._iparm, b, x)  # fmt: skip

    def _rhs(self, b: NDArray) -> NDArray:
        """``b`` shaped ``(n,)`` or ``(n, k)`` as PARDISO reads it (Fortran order, ``_dtype``)."""
        b = np.asarray(b)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        return np.asfortranarray(b, dtype=self._dtype)

    def release(self) -> None:
        """Free PARDISO's memory for this factor (also done when the object is collected)."""
        if self._alive:
            self._alive = False
            z = np.zeros(1, self._dtype)
            self._call(-1, z, z)

    def __del__(self) -> None:
        try:
            self.release()
        except Exception:  # noqa: BLE001  (interpreter shutdown: nothing left to free)
            pass


class PardisoCholesky(_Handle):
    """Cholesky factor of a sparse symmetric positive definite matrix; :meth:`solve` applies it.

    Parameters
    ----------
    M: the matrix, ``scipy.sparse`` (n, n). Only its upper triangle is read, so a full symmetric
        matrix and its upper triangle give the same factor; symmetry itself is not checked. An
        upper-triangular CSR matrix is used as it is, without a copy (its indices may be sorted
        in place).
    single: factor in single precision (half the memory; a preconditioner, not a solver).

    Attributes ``seconds`` (factorization wall time), ``factor_bytes`` (PARDISO's reported
    permanent plus factor memory) and ``nnz_factor``.
    """

    def __init__(self, M: sp.spmatrix, *, single: bool = False) -> None:
        lib = _library()
        if lib is None:
            raise PardisoError("MKL PARDISO is not available: pip install mkl (Linux x86_64)")
        if M.shape[0] != M.shape[1]:
            raise ValueError(f"PardisoCholesky needs a square matrix, got shape {M.shape}")
        self._lib, self.n, self.single = lib, int(M.shape[0]), bool(single)
        self._dtype = np.float32 if single else np.float64
        self._mtype = _MTYPE_SPD
        upper = M.format == "csr" and _triangle(M) == "upper"
        U = M if upper else sp.triu(M, format="csr")
        U.sum_duplicates()
        U.sort_indices()
        if np.any(np.diff(U.indptr) == 0):
            row = int(np.nonzero(np.diff(U.indptr) == 0)[0][0])
            raise ValueError(f"row {row} of the upper triangle is empty: the matrix is singular")
        self._a = np.ascontiguousarray(U.data, dtype=self._dtype)
        self._ia = np.ascontiguousarray(U.indptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(U.indices, dtype=np.int32)
        if U.nnz >= 2**31:
            raise ValueError(f"{U.nnz} nonzeros overflow PARDISO's 32-bit interface")
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        ip = self._iparm
        ip[0] = 1  # explicit parameters
        ip[1] = 2  # METIS nested dissection
        ip[7] = 0  # no iterative refinement
        ip[9] = 8  # pivot perturbation 1e-8 (unused for SPD)
        ip[17] = -1  # report nnz of the factor
        ip[27] = 1 if single else 0
        ip[34] = 1  # zero-based indexing
        self._alive = False
        t0 = time.perf_counter()
        self._call(12, np.zeros(self.n, self._dtype), np.zeros(self.n, self._dtype))
        self._alive = True
        self.seconds = time.perf_counter() - t0
        self.nnz_factor = int(ip[17])
        self.factor_bytes = 1024 * (int(ip[15]) + int(ip[16]))

    def solve(self, b: NDArray) -> NDArray[np.float64]:
        """``M^-1 b`` for ``b`` shaped ``(n,)`` or ``(n, k)``; returns float64."""
        if not self._alive:
            raise PardisoError("the factorization was released")
        rhs = self._rhs(b)
        x = np.zeros_like(rhs)
        self._call(33, rhs, x)
        return np.ascontiguousarray(x, dtype=np.float64)


class PardisoLU(_Handle):
    """Direct solver for a sequence of sparse matrices on one pattern: symmetric indefinite
    (``symmetric=True``: PARDISO matrix type -2, ``L D L^T`` with Bunch-Kaufman pivoting) or
    real nonsymmetric (type 11, ``L U``).

    The symbolic analysis (METIS ordering, phase 11) runs once, at construction; each
    :meth:`factor` (phase 22) factors new values on the same pattern and :meth:`solve` (phase
    33) applies the factor. The analysis reads the pattern only (no scaling, no weighted
    matching), so a factor does not depend on which matrix was analyzed first: a resumed run
    factors as the uninterrupted one. Pivots are perturbed where needed (``iparm(10)``) with
    two automatic steps of iterative refinement (``iparm(8) = 0``); where pivots were perturbed
    :meth:`solve` checks the backward error and, above :data:`BACKWARD_TOL`, analyzes again
    with scaling and weighted matching (``iparm(11) = iparm(13) = 1``, the oneMKL reference's
    settings for saddle-point problems; computed from the values) and solves again. On the
    Taylor-Hood systems of the squeeze no pivot was perturbed (measured).

    Parameters
    ----------
    indptr, indices: the pattern, zero-based CSR (n, n) with sorted column indices; for
        ``symmetric`` the upper triangle, every diagonal entry present.
    data: values for the analysis (the first matrix); call :meth:`factor` to factor them.
    """

    def __init__(self, indptr: NDArray, indices: NDArray, data: NDArray, *,
                 symmetric: bool) -> None:  # fmt: skip
        lib = _library()
        if lib is None:
            raise PardisoError("MKL PARDISO is not available: pip install mkl (Linux x86_64)")
        self._lib, self.symmetric = lib, bool(symmetric)
        self._mtype = _MTYPE_SYMMETRIC_INDEFINITE if symmetric else _MTYPE_NONSYMMETRIC
        self._ia = np.ascontiguousarray(indptr, dtype=np.int32)
        self._ja = np.ascontiguousarray(indices, dtype=np.int32)
        self.n = len(self._ia) - 1
        if len(self._ja) != self._ia[-1] or len(data) != len(self._ja):
            raise ValueError(f"inconsistent CSR: indptr ends at {self._ia[-1]}, "
                             f"{len(self._ja)} indices, {len(data)} values")  # fmt: skip
        self._a = np.ascontiguousarray(data, dtype=np.float64)
        self._alive = False
        self._analyze(matching=False)
        self.seconds = 0.0  # wall time of the last numeric factorization
        self.perturbed = 0
        self.factorizations = 0

    def _analyze(self, *, matching: bool) -> None:
        self.release()
        symmetric = self.symmetric
        self.matching = matching
        self._pt = np.zeros(64, dtype=np.int64)
        ip = self._iparm = np.zeros(64, dtype=np.int32)
        ip[0] = 1  # explicit parameters
        ip[1] = 2  # METIS nested dissection
        ip[7] = 0  # two steps of iterative refinement where pivots were perturbed
        ip[9] = 8 if symmetric else 13  # pivot perturbation 1e-8 / 1e-13 (the defaults)
        ip[10] = ip[12] = int(matching)  # scaling and weighted matching (from the values)
        ip[17] = -1  # report nnz of the factor
        ip[34] = 1  # zero-based indexing
        z = np.zeros(self.n)
        t0 = time.perf_counter()
        self._call(11, z, z)
        self._alive = True
        self.analysis_seconds = time.perf_counter() - t0

    def factor(self, data: NDArray | None = None) -> None:
        """Numeric factorization of ``data`` (the pattern's values; ``None``: those given
        last)."""
        if not self._alive:
            raise PardisoError("the factorization was released")
        if data is not None:
            if len(data) != len(self._a):
                raise ValueError(f"{len(data)} values for a pattern of {len(self._a)}")
            self._a[:] = data
        t0 = time.perf_counter()
        z = np.zeros(self.n)
        self._call(22, z, z)
        self.seconds = time.perf_counter() - t0
        self.perturbed = int(self._iparm[13])
        self.factorizations += 1

    def solve(self, b: NDArray) -> NDArray[np.float64]:
        """``M^-1 b`` for ``b`` shaped ``(n,)`` or ``(n, k)`` with the last factor."""
        if not self._alive or self.factorizations == 0:
            raise PardisoError("no factorization to solve with (released or not factored)")
        rhs = self._rhs(b)
        x = np.zeros_like(rhs)
        self._call(33, rhs, x)
        if self.perturbed and self.backward_error(rhs, x) > BACKWARD_TOL:
            if self.matching:
                raise PardisoError(f"PARDISO: backward error {self.backward_error(rhs, x):.1e} "
                                   f"after {self.perturbed} perturbed pivots")  # fmt: skip
            self._analyze(matching=True)
            self.factor()
            return self.solve(b)
        return np.ascontiguousarray(x)

    def matrix(self) -> sp.csr_matrix:
        """The matrix last factored (the upper triangle of a symmetric one), no copy."""
        return sp.csr_matrix((self._a, self._ja, self._ia), shape=(self.n, self.n))

    def backward_error(self, b: NDArray, x: NDArray) -> float:
        """Normwise backward error ``|b - M x| / (|M| |x| + |b|)`` (maximum norms) of ``x``."""
        U = self.matrix()
        Mx = U @ x
        if self.symmetric:
            Mx += U.T @ x - U.diagonal().reshape(-1, *([1] * (x.ndim - 1))) * x
            Mabs = abs(U) + abs(U).T
        else:
            Mabs = abs(U)
        scale = float(abs(Mabs).sum(axis=1).max()) * float(np.abs(x).max()) + float(
            np.abs(b).max())  # fmt: skip
        return float(np.abs(b - Mx).max()) / scale if scale > 0 else 0.0

class FreeDofSolver:
    """``mat.Inverse(free)`` of NGSolve matrices on one sparsity pattern, with PARDISO: the
    solve on the rows and columns where ``free`` is true, zero on the others (the contract of
    NGSolve's ``Inverse(freedofs)``). The analysis of each matrix type (symmetric or not) is
    kept while the pattern stays the same; :meth:`factor` factors new values."""

    def __init__(self, free: NDArray[np.bool_]) -> None:
        self.free = np.nonzero(np.asarray(free, dtype=bool))[0]
        self.n = len(free)
        self._pattern: tuple[NDArray, NDArray] | None = None
        self._solvers: dict[bool, tuple[PardisoLU, NDArray]] = {}
        self._last: PardisoLU | None = None
        self.analyses = 0

    def _extract(self, cols: NDArray, ind: NDArray, symmetric: bool
                 ) -> tuple[NDArray, NDArray, NDArray]:  # fmt: skip
        """Positions of the free (upper, if ``symmetric``) entries in the stored values and the
        submatrix's CSR pattern."""
        sub = np.full(self.n, -1, dtype=np.int64)
        sub[self.free] = np.arange(len(self.free))
        rows = np.repeat(np.arange(self.n), np.diff(ind))
        r, c = sub[rows], sub[cols]
        keep = (r >= 0) & (c >= 0)
        if symmetric:
            keep &= c >= r
        pos = np.nonzero(keep)[0]
        r, c = r[pos], c[pos]
        order = np.lexsort((c, r))
        pos, r, c = pos[order], r[order], c[order]
        indptr = np.zeros(len(self.free) + 1, dtype=np.int64)
        np.cumsum(np.bincount(r, minlength=len(self.free)), out=indptr[1:])
        if symmetric and np.count_nonzero(r == c) != len(self.free):
            raise PardisoError("the matrix pattern lacks diagonal entries")
        return pos, indptr, c

    def factor(self, mat, *, symmetric: bool) -> PardisoLU:
        """Factor the assembled NGSolve matrix ``mat`` (``symmetric``: its values are)."""
        vals, cols, ind = (np.asarray(x) for x in mat.CSR())
        cols, ind = cols.astype(np.int64, copy=False), ind.astype(np.int64, copy=False)
        if mat.height != self.n:
            raise ValueError(f"matrix of height {mat.height} for {self.n} dofs")
        same = self._pattern is not None and np.array_equal(self._pattern[0], ind) and (
            np.array_equal(self._pattern[1], cols))
        if not same:
            self.release()
            self._pattern = (ind.copy(), cols.copy())
        if symmetric not in self._solvers:
            pos, indptr, sub_cols = self._extract(cols, ind, symmetric)
            lu = PardisoLU(indptr, sub_cols, vals[pos], symmetric=symmetric)
            self._solvers[symmetric] = (lu, pos)
            self.analyses += 1
        lu, pos = self._solvers[symmetric]
        lu.factor(vals[pos])
        self._last = lu
        return lu

    def solve(self, b: NDArray) -> NDArray[np.float64]:
        """The solution with the last factor: zero on the dofs that are not free."""
        if self._last is None:
            raise PardisoError("no factorization to solve with")
        x = np.zeros(self.n)
        x[self.free] = self._last.solve(np.asarray(b)[self.free])
        return x

    def release(self) -> None:
        """Free every factor and analysis."""
        for lu, _ in self._solvers.values():
            lu.release()
        self._solvers, self._last, self._pattern = {}, None, None


@lru_cache(maxsize=1)
def _inverse_class() -> type:
    """An ``ngsolve.BaseMatrix`` applying a :class:`PardisoCholesky` (NGSolve imported lazily)."""
    from ngsolve import BaseMatrix, BaseVector

    class PardisoInverse(BaseMatrix):
        def __init__(self, mat, free: NDArray[np.bool_], single: bool) -> None:
            super().__init__()
            vals, cols, ptr = mat.CSR()
            n = mat.height
            M = sp.csr_matrix((np.asarray(vals), np.asarray(cols), np.asarray(ptr)), shape=(n, n))
            self.free = np.nonzero(np.asarray(free, dtype=bool))[0]
            self.n = n
            # one copy at a time: memory is the limit. Symmetric storage keeps the lower triangle.
            U = M.T.tocsr() if _triangle(M) == "lower" else sp.triu(M, format="csr")
            del M
            U = U[self.free]
            U = U[:, self.free]
            self.factor = PardisoCholesky(U, single=single)

        def IsComplex(self) -> bool:  # noqa: N802  (NGSolve's names)
            return False

        def Height(self) -> int:  # noqa: N802
            return self.n

        def Width(self) -> int:  # noqa: N802
            return self.n

        def CreateColVector(self):  # noqa: N802
            return BaseVector(self.n)

        def CreateRowVector(self):  # noqa: N802
            return BaseVector(self.n)

        def Mult(self, x, y) -> None:  # noqa: N802
            xv, yv = x.FV().NumPy(), y.FV().NumPy()
            yv[:] = 0.0
            yv[self.free] = self.factor.solve(xv[self.free])

        def release(self) -> None:
            self.factor.release()

    return PardisoInverse


def ngsolve_inverse(mat, free: NDArray[np.bool_], *, single: bool = False):
    """PARDISO Cholesky inverse of an assembled symmetric positive definite NGSolve matrix on the
    dofs where ``free`` is true, as an ``ngsolve.BaseMatrix`` that returns zero on the others (the
    same contract as ``mat.Inverse(freedofs)``). Its ``release()`` frees the factor at once."""
    return _inverse_class()(mat, free, single)
