"""A two-level (P2 -> P1) preconditioner of the Taylor-Hood velocity block that factors only its
P1 part: for meshes whose whole velocity factor does not fit in memory.

NGSolve's order-2 ``H1`` basis is hierarchical: the vertex functions are the P1 hat functions and
the edge functions vanish at the vertices (Schoeberl 1997, NETGEN; Zaglmayr 2006, thesis, TU
Graz). The velocity block ``A`` restricted to the vertex dofs is therefore the P1 stiffness matrix
of the same problem on the same mesh: the coarse space of a two-level method in the polynomial
degree (p-multigrid; Foresti, Brussino, Hassanzadeh & Sonnad 1989, Appl. Numer. Math. 5:255;
Axelsson & Vassilevski 1989 for the hierarchical splitting). One application is the symmetric
two-grid cycle

    x = S^-1 b,   x += A_1^-1 R (b - A x),   x += S^-T (b - A x)

with ``A_1`` the P1 block factored exactly (a sparse Cholesky of about a seventh of the velocity
dofs on a tetrahedral mesh; PARDISO or NGSolve's ``sparsecholesky``), ``R`` the restriction to
the vertex dofs (an injection in the hierarchical basis) and ``S`` one block Gauss-Seidel sweep
over vertex stars: each block holds every velocity component of one vertex and of the edges
through it, so it couples the components that an anisotropic viscosity couples (patch smoothers:
Schoeberl 1999, Computing 62:249; Pavarino 1994 for p-versions; edge-only blocks took three
times the iterations). The cycle is symmetric positive definite for an SPD
``A`` (forward sweep before, backward sweep after the exact coarse solve), as MinRes needs.

Measured (``python benchmarks/bench_twolevel.py``; README): the MinRes iterations of the saddle
system grow slowly with refinement and are nearly independent of ``beta``; memory is the matrix,
the star blocks and the P1 factor, all linear in the DOFs up to the small P1 factor.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["TwoLevelPreconditioner", "star_blocks"]


def star_blocks(edge_vertices: NDArray[np.int64], nv: int, dim: int,
                free: NDArray[np.bool_]) -> list[NDArray[np.int64]]:  # fmt: skip
    """The vertex-star blocks of an order-2 vector ``H1`` space: for each vertex, the free dofs
    of its vertex and of every edge through it, all ``dim`` components (NGSolve numbering: one
    block of ``nv + nedge`` scalar dofs per component, vertices first). Vertices without a free
    dof give no block."""
    edge_vertices = np.asarray(edge_vertices, dtype=np.int64)
    ned = len(edge_vertices)
    n1 = nv + ned
    if len(free) != dim * n1:
        raise ValueError(f"free has {len(free)} entries; an order-2 space of {nv} vertices, "
                         f"{ned} edges and {dim} components has {dim * n1}")  # fmt: skip
    ends = edge_vertices.T.ravel()  # the edges' first vertices, then their second
    order = np.argsort(ends, kind="stable")
    edges = np.tile(np.arange(ned, dtype=np.int64), 2)[order]
    # each star as scalar dofs: the vertex, then its edges (grouped by vertex, in vertex order)
    sizes = np.bincount(ends, minlength=nv) + 1
    star = np.repeat(np.arange(nv, dtype=np.int64), sizes)
    scalar = np.empty(len(star), dtype=np.int64)
    first = np.zeros(len(star), dtype=bool)
    first[np.cumsum(sizes) - sizes] = True
    scalar[first] = np.arange(nv)
    scalar[~first] = nv + edges
    dofs = (scalar[None, :] + n1 * np.arange(dim, dtype=np.int64)[:, None]).ravel()
    star = np.tile(star, dim)
    keep = free[dofs]
    dofs, star = dofs[keep], star[keep]
    order = np.argsort(star, kind="stable")
    dofs, star = dofs[order], star[order]
    return np.split(dofs, np.flatnonzero(np.diff(star)) + 1) if len(dofs) else []


class TwoLevelPreconditioner:
    """The two-level cycle of the module docstring for the assembled velocity block ``mat`` (SPD,
    symmetric storage allowed) of an order-2 vector ``H1`` space on ``mesh`` (``dim``
    components), on the dofs where ``free`` is true. ``factor``: the P1 block's factorization,
    ``"pardiso"`` (MKL) or ``"sparsecholesky"`` (NGSolve)."""

    def __init__(self, mat: Any, mesh: Any, dim: int, free: NDArray[np.bool_], *,
                 factor: str = "sparsecholesky") -> None:  # fmt: skip
        from ngsolve import BitArray

        from . import pardiso

        if factor not in ("pardiso", "sparsecholesky"):
            raise ValueError(f"factor must be 'pardiso' or 'sparsecholesky', got {factor!r}")
        free = np.asarray(free, dtype=bool)
        nv = mesh.nv
        edge_vertices = _edge_vertices(mesh)
        blocks = star_blocks(edge_vertices, nv, dim, free)
        n1 = nv + len(edge_vertices)
        coarse = np.zeros(len(free), dtype=bool)
        for c in range(dim):
            coarse[c * n1:c * n1 + nv] = True
        coarse &= free
        self.mat, self.coarse_dofs, self.blocks = mat, int(coarse.sum()), len(blocks)
        if factor == "pardiso":
            self.coarse = pardiso.ngsolve_inverse(mat, coarse)
        else:
            self.coarse = mat.Inverse(BitArray(coarse), inverse="sparsecholesky")
        self.smoother = mat.CreateBlockSmoother([b.tolist() for b in blocks])

    def operator(self) -> Any:
        """The cycle as an ``ngsolve.BaseMatrix`` (its ``release()`` frees the P1 factor)."""
        return _cycle_class()(self)

    def release(self) -> None:
        """Free the P1 factor now (PARDISO memory is not Python's)."""
        if hasattr(self.coarse, "release"):
            self.coarse.release()


def _edge_vertices(mesh: Any) -> NDArray[np.int64]:
    """The two vertex numbers of each edge, in NGSolve's edge numbering (nedge, 2)."""
    flat = np.fromiter((v.nr for e in mesh.edges for v in e.vertices), dtype=np.int64,
                       count=2 * mesh.nedge)  # fmt: skip
    return flat.reshape(-1, 2)


def _cycle_class() -> type:
    """The ``BaseMatrix`` subclass (built on first use: importing NGSolve is slow)."""
    from ngsolve import BaseMatrix

    class _Cycle(BaseMatrix):
        def __init__(self, pre: TwoLevelPreconditioner) -> None:
            super().__init__()
            self.pre = pre
            self.res = pre.mat.CreateColVector()
            self.cor = pre.mat.CreateColVector()

        def Height(self) -> int:
            return self.pre.mat.height

        def Width(self) -> int:
            return self.pre.mat.width

        def CreateColVector(self):
            return self.pre.mat.CreateColVector()

        def CreateRowVector(self):
            return self.pre.mat.CreateRowVector()

        def IsComplex(self) -> bool:
            return False

        def release(self) -> None:
            self.pre.release()

        def Mult(self, b, x) -> None:
            p = self.pre
            x[:] = 0.0
            p.smoother.Smooth(x, b)
            self.res.data = b - p.mat * x
            self.cor.data = p.coarse * self.res
            x.data += self.cor
            p.smoother.SmoothBack(x, b)

    return _Cycle
