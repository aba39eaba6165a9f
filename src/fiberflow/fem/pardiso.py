"""Sparse Cholesky factorization with Intel MKL PARDISO, for the Stokes solver's velocity block.

Optional: it needs the ``mkl`` wheel (``pip install "fiberflow[fast]"``), whose ``libmkl_rt``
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

__all__ = ["PardisoCholesky", "PardisoError", "available", "ngsolve_inverse"]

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


class PardisoCholesky:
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
            raise PardisoError("MKL PARDISO is not available: pip install mkl (or fiberflow[fast])")
        if M.shape[0] != M.shape[1]:
            raise ValueError(f"PardisoCholesky needs a square matrix, got shape {M.shape}")
        self._lib, self.n, self.single = lib, int(M.shape[0]), bool(single)
        self._dtype = np.float32 if single else np.float64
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

    def _call(self, phase: int, b: NDArray, x: NDArray) -> None:
        err = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        one = ctypes.c_int32(1)
        nrhs = ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])
        self._lib.pardiso(
            self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
            ctypes.byref(one), ctypes.byref(one), ctypes.byref(ctypes.c_int32(_MTYPE_SPD)),
            ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
            self._a.ctypes.data_as(ctypes.c_void_p), self._ia.ctypes.data_as(i32),
            self._ja.ctypes.data_as(i32), None, ctypes.byref(nrhs),
            self._iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
            b.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p), ctypes.byref(err),
        )  # fmt: skip
        if err.value != 0:
            what = _ERRORS.get(err.value, "unknown error")
            raise PardisoError(f"PARDISO phase {phase} failed with error {err.value}: {what}")

    def solve(self, b: NDArray) -> NDArray[np.float64]:
        """``M^-1 b`` for ``b`` shaped ``(n,)`` or ``(n, k)``; returns float64."""
        if not self._alive:
            raise PardisoError("the factorization was released")
        b = np.asarray(b)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        rhs = np.asfortranarray(b, dtype=self._dtype)
        x = np.zeros_like(rhs)
        self._call(33, rhs, x)
        return np.ascontiguousarray(x, dtype=np.float64)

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
