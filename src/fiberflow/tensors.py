"""Tensor algebra on batches: projectors, symmetrization, rotation, Mandel notation, validation.

Conventions (shared/DESIGN.md section 1): second-order tensors are arrays shaped ``(..., 3, 3)``,
fourth-order tensors ``(..., 3, 3, 3, 3)``; ``(AA[B])_ij = AA_ijkl B_kl``. Mandel notation orders
the components ``(11, 22, 33, 23, 13, 12)`` and scales the shear ones by ``sqrt(2)``, so that
``A:B == mandel(A) . mandel(B)`` and ``mandel4(AA) @ mandel(B) == mandel(AA[B])`` for tensors with
minor symmetries.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

I2: Array = np.eye(3)
"""Second-order identity."""

#: Fourth-order symmetric identity ``(d_ik d_jl + d_il d_jk) / 2``.
I4_SYM: Array = 0.5 * (np.einsum("ik,jl->ijkl", I2, I2) + np.einsum("il,jk->ijkl", I2, I2))
#: Volumetric projector ``I (x) I / 3``.
I4_VOL: Array = np.einsum("ij,kl->ijkl", I2, I2) / 3.0
#: Projector onto symmetric deviatoric tensors, ``Idev = I4_SYM - I4_VOL`` (the paper's I^dev).
I4_DEV: Array = I4_SYM - I4_VOL

MANDEL_INDEX: tuple[tuple[int, int], ...] = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
_MANDEL_W = np.array([1.0, 1.0, 1.0, np.sqrt(2.0), np.sqrt(2.0), np.sqrt(2.0)])
_MI = np.array([ij[0] for ij in MANDEL_INDEX])
_MJ = np.array([ij[1] for ij in MANDEL_INDEX])


def as_batch(x: ArrayLike, tail: tuple[int, ...], name: str) -> Array:
    """Return ``x`` as a float array whose trailing shape is ``tail``; raise a clear error if not.

    Also refuses non-finite entries, naming the first offending batch index.
    """
    arr = np.asarray(x, dtype=float)
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail) :] != tail:
        want = ", ".join(map(str, tail))
        raise ValueError(f"{name} must have shape (..., {want}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        idx = tuple(int(i) for i in bad[: arr.ndim - len(tail)])
        raise ValueError(f"{name} has a non-finite entry{_where(idx)}")
    return arr


def sym(T: ArrayLike) -> Array:
    """Symmetric part ``(T + T^T) / 2`` of a batch of second-order tensors."""
    T = np.asarray(T, dtype=float)
    return 0.5 * (T + np.swapaxes(T, -1, -2))


def skw(T: ArrayLike) -> Array:
    """Skew part ``(T - T^T) / 2`` of a batch of second-order tensors."""
    T = np.asarray(T, dtype=float)
    return 0.5 * (T - np.swapaxes(T, -1, -2))


def dev(T: ArrayLike) -> Array:
    """Deviatoric part ``T - tr(T) I / 3``."""
    T = np.asarray(T, dtype=float)
    return T - np.trace(T, axis1=-2, axis2=-1)[..., None, None] * I2 / 3.0


def ddot(X: ArrayLike, Y: ArrayLike) -> Array:
    """Double contraction ``X:Y = X_ij Y_ij`` of two batches of second-order tensors."""
    return np.einsum("...ij,...ij->...", X, Y)


def apply4(AA: ArrayLike, B: ArrayLike) -> Array:
    """Linear map of a fourth-order on a second-order tensor, ``(AA[B])_ij = AA_ijkl B_kl``."""
    return np.einsum("...ijkl,...kl->...ij", AA, B, optimize=True)


def compose4(AA: ArrayLike, BB: ArrayLike) -> Array:
    """Contraction of two fourth-order tensors, ``(AA BB)_ijkl = AA_ijmn BB_mnkl``."""
    return np.einsum("...ijmn,...mnkl->...ijkl", AA, BB, optimize=True)


def dyad(A: ArrayLike, B: ArrayLike) -> Array:
    """Dyadic product ``(A (x) B)_ijkl = A_ij B_kl``."""
    return np.einsum("...ij,...kl->...ijkl", A, B)


def symmetrize4(T: ArrayLike) -> Array:
    """Full symmetrization over all 24 index permutations of a fourth-order tensor."""
    T = np.asarray(T, dtype=float)
    nb = T.ndim - 4
    lead = tuple(range(nb))
    out = np.zeros_like(T)
    for p in itertools.permutations(range(4)):
        out += np.transpose(T, lead + tuple(nb + q for q in p))
    return out / 24.0


def deviatoric4(AA: ArrayLike) -> Array:
    """``Idev AA Idev``: the deviatoric part of a fourth-order tensor (the paper's AA')."""
    return compose4(compose4(I4_DEV, AA), I4_DEV)


def rotation_matrix(angle: ArrayLike, axis: ArrayLike = (0.0, 0.0, 1.0)) -> Array:
    """Rotation by ``angle`` (radians, right-handed) about ``axis`` (Rodrigues' formula).

    ``angle`` may be a batch; the result has shape ``angle.shape + (3, 3)``.
    """
    angle = np.asarray(angle, dtype=float)
    n = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(n)
    if n.shape != (3,) or norm == 0.0:
        raise ValueError(f"axis must be a non-zero 3-vector, got {axis!r}")
    n = n / norm
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    return c * I2 + s * K + (1.0 - c) * np.outer(n, n)


def rotate2(A: ArrayLike, R: ArrayLike) -> Array:
    """Rotate a batch of second-order tensors: ``R A R^T``."""
    return np.einsum("...ia,...jb,...ab->...ij", R, R, A, optimize=True)


def rotate4(AA: ArrayLike, R: ArrayLike) -> Array:
    """Rotate a batch of fourth-order tensors: ``R_ia R_jb R_kc R_ld AA_abcd``."""
    return np.einsum("...ia,...jb,...kc,...ld,...abcd->...ijkl", R, R, R, R, AA, optimize=True)


def to_mandel2(T: ArrayLike) -> Array:
    """Symmetric second-order tensors ``(..., 3, 3)`` to Mandel vectors ``(..., 6)``."""
    T = np.asarray(T, dtype=float)
    return T[..., _MI, _MJ] * _MANDEL_W


def from_mandel2(v: ArrayLike) -> Array:
    """Mandel vectors ``(..., 6)`` to symmetric second-order tensors ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float) / _MANDEL_W
    T = np.empty(v.shape[:-1] + (3, 3))
    T[..., _MI, _MJ] = v
    T[..., _MJ, _MI] = v
    return T


def to_mandel4(AA: ArrayLike) -> Array:
    """Fourth-order tensors with minor symmetries to Mandel matrices ``(..., 6, 6)``."""
    AA = np.asarray(AA, dtype=float)
    M = AA[..., _MI[:, None], _MJ[:, None], _MI[None, :], _MJ[None, :]]
    return M * np.outer(_MANDEL_W, _MANDEL_W)


def from_mandel4(M: ArrayLike) -> Array:
    """Mandel matrices ``(..., 6, 6)`` to fourth-order tensors with minor symmetries."""
    M = np.asarray(M, dtype=float) / np.outer(_MANDEL_W, _MANDEL_W)
    AA = np.empty(M.shape[:-2] + (3, 3, 3, 3))
    for a, (i, j) in enumerate(MANDEL_INDEX):
        for b, (k, l) in enumerate(MANDEL_INDEX):
            for p, q in {(i, j), (j, i)}:
                for r, s in {(k, l), (l, k)}:
                    AA[..., p, q, r, s] = M[..., a, b]
    return AA


def _first_bad(mask: Array) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _where(i: tuple[int, ...]) -> str:
    return f" at batch index {i}" if i else ""


def check_orientation(A: ArrayLike, tol: float = 1e-8, name: str = "A") -> Array:
    """Validate a batch of second-order orientation tensors and return it as a float array.

    A valid orientation tensor (Advani & Tucker 1987, J. Rheol. 31:751) is finite, symmetric, has
    unit trace and non-negative eigenvalues. Raises ``ValueError`` naming the first offending batch
    index and the defect; ``tol`` is the absolute tolerance on each condition.
    """
    A = as_batch(A, (3, 3), name)
    asym = np.max(np.abs(A - np.swapaxes(A, -1, -2)), axis=(-2, -1))
    if np.any(asym > tol):
        i = _first_bad(asym > tol)
        raise ValueError(
            f"{name} is not symmetric{_where(i)}: max |A - A^T| = {asym[i]:.3e} > {tol:g}"
        )
    tr = np.trace(A, axis1=-2, axis2=-1)
    if np.any(np.abs(tr - 1.0) > tol):
        i = _first_bad(np.abs(tr - 1.0) > tol)
        raise ValueError(f"{name} has trace {tr[i]!r} != 1{_where(i)} (tolerance {tol:g})")
    lam_min = np.linalg.eigvalsh(A)[..., 0]
    if np.any(lam_min < -tol):
        i = _first_bad(lam_min < -tol)
        raise ValueError(
            f"{name} has a negative eigenvalue {lam_min[i]:.3e}{_where(i)}"
            f" (expected >= -{tol:g}: an orientation tensor is positive semi-definite)"
        )
    return A


def check_velocity_gradient(L: ArrayLike, name: str = "L") -> Array:
    """Validate a batch of velocity gradients ``L_ij = du_i/dx_j``: shape (..., 3, 3), finite."""
    return as_batch(L, (3, 3), name)


def effective_rate(D: ArrayLike) -> Array:
    """Effective strain rate ``gdot = sqrt(2 D':D')`` (shared/DESIGN.md section 1)."""
    Dd = dev(D)
    return np.sqrt(2.0 * ddot(Dd, Dd))
