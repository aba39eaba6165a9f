"""Meshes of the constant-gap center-gated disk charge: an annulus ``r_gate <= r <= r_front``.

The charge fills the annulus between the gate (the inner cylinder ``r = r_gate``, pushed outward
by the isotropic inflow) and the free flow front ``r = r_front``, in a gap of height ``gap``
between two plates (paper Section 6, "Viscosity model verification cases": a center-gated disk
with constant gap height fed by an isotropic inflow). Units: mm.

Two in-plane triangulations:

* ``"polar"`` (default): a structured polar grid, ``n_phi`` sectors (a multiple of 8) times
  ``n_r`` rings with geometric radial grading ``r_i = r_gate q^i`` (square-ish cells,
  ``dr ~ r dphi``), each cell split into four triangles by its center ("union-jack" split). The
  triangulation is then invariant under the rotations by ``2 pi / n_phi`` and the reflections about
  the axes ``phi = k pi / 4``, so every symmetry of the continuous problem is a symmetry of the
  discrete one: the front of a Newtonian run is circular to solver precision, and any two-fold or
  four-fold anisotropy that comes out is the constitutive model's (or the discretization's, see
  ``fiberflow.fem.disk``), never the mesh's.
* ``"netgen"``: netgen's unstructured triangulation (``SplineGeometry``; Schoeberl 1997, Comput.
  Visual. Sci. 1:41), with no symmetry; used to measure how much anisotropy an unsymmetric mesh
  fakes.

``dim=2`` returns the plane-strain cross-section (boundaries ``"gate"``, ``"front"``); ``dim=3``
extrudes the triangulation into ``layers`` prism layers through the gap, each prism split into
three tetrahedra with the conforming vertex-ordering rule of :mod:`fiberflow.fem.mesh` (Dompierre
et al. 1999); boundaries ``"gate"``, ``"front"``, ``"bottom"`` (``x3 = 0``), ``"top"``
(``x3 = gap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .mesh import layered_prisms
from .meshing import interruptible, large

__all__ = ["DiskMesh", "disk_mesh", "polar_triangulation", "netgen_triangulation"]

IntArray = NDArray[np.int64]
Array = NDArray[np.float64]


@dataclass
class DiskMesh:
    """An NGSolve mesh of the annular charge plus the vertex bookkeeping of the disk driver.

    ``front`` maps a level label (``"mid"``, ``"bottom"``, ``"top"``; only ``"mid"`` in 2D) to the
    vertex numbers (0-based) of the flow front at that height, ordered by reference angle;
    ``gate`` holds every vertex on the gate surface. ``z`` is the reference height of each vertex
    (zeros in 2D).
    """

    mesh: object
    dim: int
    gap: float
    r_gate: float
    r_front: float
    kind: str
    n_phi: int
    n_r: int
    layers: int
    front: dict[str, IntArray] = field(default_factory=dict)
    gate: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def ne(self) -> int:
        return int(self.mesh.ne)


# --------------------------------------------------------------------------- triangulations
def _check_geometry(r_gate: float, r_front: float) -> None:
    if not (math.isfinite(r_gate) and r_gate > 0.0):
        raise ValueError(f"r_gate must be a positive length (mm), got {r_gate!r}")
    if not (math.isfinite(r_front) and r_front > r_gate):
        raise ValueError(f"r_front must exceed r_gate = {r_gate!r} mm, got {r_front!r}")


def polar_triangulation(
    r_gate: float, r_front: float, n_phi: int = 32, n_r: int | None = None
) -> tuple[Array, IntArray, IntArray, IntArray]:
    """Structured polar triangulation of the annulus (see the module docstring).

    Returns points ``(n, 2)``, counter-clockwise triangles ``(m, 3)``, the gate ring and the front
    ring (vertex numbers ordered by angle, starting at ``phi = 0``).
    """
    _check_geometry(r_gate, r_front)
    if n_phi < 8 or n_phi % 8:
        raise ValueError(f"n_phi must be a multiple of 8 (>= 8), got {n_phi!r}")
    if n_r is None:
        n_r = max(1, round(math.log(r_front / r_gate) / (2.0 * math.pi / n_phi)))
    if n_r < 1:
        raise ValueError(f"n_r must be >= 1, got {n_r!r}")
    radii = r_gate * (r_front / r_gate) ** (np.arange(n_r + 1) / n_r)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    rr, pp = np.meshgrid(radii, phi, indexing="ij")
    corners = np.column_stack([(rr * np.cos(pp)).ravel(), (rr * np.sin(pp)).ravel()])
    node = np.arange((n_r + 1) * n_phi).reshape(n_r + 1, n_phi)
    i, j = np.meshgrid(np.arange(n_r), np.arange(n_phi), indexing="ij")
    a, b = node[i, j], node[i, (j + 1) % n_phi]
    c, d = node[i + 1, (j + 1) % n_phi], node[i + 1, j]
    quads = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
    centers = corners[quads].mean(axis=1)
    cid = len(corners) + np.arange(len(quads))
    pts = np.concatenate([corners, centers])
    tris = np.concatenate([np.column_stack([quads[:, k], quads[:, (k + 1) % 4], cid])
                           for k in range(4)])  # fmt: skip
    return pts, _ccw(pts, tris), node[0].astype(np.int64), node[-1].astype(np.int64)


def netgen_triangulation(
    r_gate: float, r_front: float, maxh: float, gate_maxh: float | None = None
) -> tuple[Array, IntArray, IntArray, IntArray]:
    """Netgen's unstructured triangulation of the annulus (same returns as the polar one)."""
    from netgen.geom2d import SplineGeometry

    _check_geometry(r_gate, r_front)
    if not maxh > 0:
        raise ValueError(f"maxh must be positive, got {maxh!r}")

    def mesh() -> tuple[Array, IntArray, IntArray]:
        geo = SplineGeometry()
        geo.AddCircle((0.0, 0.0), r_front, bc="front", leftdomain=1, rightdomain=0)
        geo.AddCircle((0.0, 0.0), r_gate, bc="gate", leftdomain=0, rightdomain=1,
                      maxh=gate_maxh or maxh)  # fmt: skip
        m2 = geo.GenerateMesh(maxh=maxh)
        pts = np.array([[p[0], p[1]] for p in m2.Points()], dtype=float)
        tris = np.array([[v.nr - 1 for v in el.vertices] for el in m2.Elements2D()],
                        dtype=np.int64)  # fmt: skip
        seg = np.array([[v.nr - 1 for v in el.vertices] for el in m2.Elements1D()],
                       dtype=np.int64)  # fmt: skip
        return pts, tris, seg

    area = np.pi * (r_front**2 - r_gate**2)
    # a large one in a child process, so that Ctrl-C and SIGTERM stop netgen (fem/meshing.py)
    pts, tris, seg = interruptible(mesh, child=large(area, gate_maxh or maxh))
    r = np.hypot(pts[:, 0], pts[:, 1])
    rings = []
    for rad in (r_gate, r_front):
        idx = np.unique(seg[np.abs(r[seg] - rad).max(axis=1) < 1e-6 * rad])
        pts[idx] *= (rad / r[idx])[:, None]
        ang = np.mod(np.arctan2(pts[idx, 1], pts[idx, 0]), 2.0 * np.pi)
        rings.append(idx[np.argsort(ang)])
    return pts, _ccw(pts, tris), rings[0], rings[1]


def _ccw(pts: Array, tris: IntArray) -> IntArray:
    """Order triangles counter-clockwise (positive signed area)."""
    p = pts[tris]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    out = tris.astype(np.int64).copy()
    flip = area < 0
    out[flip, 1], out[flip, 2] = tris[flip, 2], tris[flip, 1]
    return out


def _ring_edges(ring: IntArray) -> IntArray:
    return np.column_stack([ring, np.roll(ring, -1)])


# ------------------------------------------------------------------------------ NGSolve meshes
def _mesh2d(pts: Array, tris: IntArray, gate: IntArray, front: IntArray):
    import netgen.meshing as ngm

    m = ngm.Mesh(dim=2)
    m.AddPoints(np.ascontiguousarray(np.column_stack([pts, np.zeros(len(pts))])))
    dom = m.AddRegion("charge", dim=2)
    m.AddElements(dim=2, index=dom, data=np.ascontiguousarray(tris, dtype=np.int32), base=0)
    for name, ring, sign in (("gate", gate, -1), ("front", front, 1)):
        idx = m.AddRegion(name, dim=1)
        e = _ring_edges(ring)
        if sign < 0:  # keep the domain on the left of every boundary segment
            e = e[:, ::-1]
        m.AddElements(dim=1, index=idx, data=np.ascontiguousarray(e, dtype=np.int32), base=0)
    return m


def disk_mesh(
    r_gate: float = 4.0,
    r_front: float = 12.0,
    gap: float = 2.0,
    *,
    dim: int = 2,
    kind: str = "polar",
    n_phi: int = 32,
    n_r: int | None = None,
    maxh: float | None = None,
    layers: int = 4,
) -> DiskMesh:
    """Mesh the annular charge (mm); see the module docstring.

    ``kind="polar"`` uses ``n_phi`` (multiple of 8) and ``n_r`` (default: square cells);
    ``kind="netgen"`` uses ``maxh`` (default ``2 pi r_gate / n_phi`` at the gate, 4x that
    elsewhere). ``layers`` (even, >= 2) prism layers through the gap for ``dim=3``.
    """
    from ngsolve import Mesh

    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 (plane strain) or 3, got {dim!r}")
    if not (math.isfinite(gap) and gap > 0):
        raise ValueError(f"gap must be a positive length (mm), got {gap!r}")
    if kind == "polar":
        pts, tris, gate, front = polar_triangulation(r_gate, r_front, n_phi, n_r)
        nr_ = n_r or round(math.log(r_front / r_gate) / (2.0 * math.pi / n_phi))
    elif kind == "netgen":
        hg = 2.0 * math.pi * r_gate / n_phi
        pts, tris, gate, front = netgen_triangulation(r_gate, r_front, maxh or 4.0 * hg, hg)
        nr_ = 0
    else:
        raise ValueError(f"mesh kind must be 'polar' or 'netgen', got {kind!r}")
    if dim == 2:
        ng = _mesh2d(pts, tris, gate, front)
        return DiskMesh(Mesh(ng), 2, gap, r_gate, r_front, kind, n_phi, max(nr_, 1), 0,
                        {"mid": front}, gate.astype(np.int64))  # fmt: skip
    if layers < 2 or layers % 2:
        raise ValueError(f"layers must be even and >= 2 (the midplane is a vertex level), "
                         f"got {layers!r}")  # fmt: skip
    sides = {"gate": (gate, -1.0), "front": (front, 1.0)}
    # one split handedness through the gap: the reflected lower half (fem/mesh.py) made the
    # Newtonian front's two-fold asymmetry 7e-4 instead of below 1e-4 (the disk study's bound)
    ng = layered_prisms(pts, tris, sides, gap, layers, "bottom", material="charge",
                        mirror=False)  # fmt: skip
    npl = len(pts)
    fronts = {"bottom": front, "mid": front + (layers // 2) * npl, "top": front + layers * npl}
    gates = np.concatenate([gate + k * npl for k in range(layers + 1)])
    return DiskMesh(Mesh(ng), 3, gap, r_gate, r_front, kind, n_phi, max(nr_, 1), layers,
                    {k: v.astype(np.int64) for k, v in fronts.items()},
                    gates.astype(np.int64))  # fmt: skip
