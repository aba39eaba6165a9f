"""Cylinder meshes for the squeeze-flow case (paper Section 4.2, Fig. 3).

The sample is a cylinder of height ``h0`` and radius ``r0`` (mm). Two mesh kinds:

* ``"layered"`` (default): a netgen triangulation of the disk (``maxh`` in-plane) extruded into
  ``layers`` prism layers, each prism split into three tetrahedra with the vertex-ordering rule
  (diagonal of every quadrilateral face from the higher-numbered bottom vertex to the lower-numbered
  top vertex), which makes the split conforming for any triangulation (Dompierre et al. 1999,
  "How to subdivide pyramids, prisms and hexahedra into tetrahedra", IMR 8). This resolves the
  no-slip shear layers through the thin direction (docs/theory.md section 5: at least three elements
  through the thickness) without refining in-plane. Over the full height the layers below
  mid-height use the reflected rule, so the mesh is the mirror image of itself about ``x3 = h0/2``
  and a full-height run equals the symmetric half-height run (docs/numerics.md §9).
* ``"occ"``: netgen's unstructured tetrahedral mesh of the OCC cylinder, isotropic (``maxh``) or,
  with ``layers``, anisotropic: netgen meshes the cylinder stretched along its axis by
  ``s = maxh layers / height`` and the mesh is scaled back by ``1 / s``, so its tetrahedra are
  about ``maxh`` wide and ``height / layers`` thick (``rim_maxh`` and ``rim_maxh / s`` at the rim)
  with no layer structure. Flattening a shape-regular mesh opens its dihedral angles (at
  ``s = 6`` a median largest angle of 144 degrees, against 90 for the split prisms), and such
  meshes are less accurate at the same sizes (docs/numerics.md §9: 0.6 % in the no-slip force at
  14 % compression): they are for mesh studies; the layered kind is the accurate way through a
  thin charge.

With ``symmetric=True`` only the upper half ``0 <= x3 <= h0/2`` is meshed and ``x3 = 0`` is the
midplane symmetry plane (boundary ``"mid"``). The reflection ``x3 -> -x3`` is an exact symmetry when
``A`` is homogeneous and orthotropic with ``e3`` principal (``A13 = A23 = 0``), which Folgar-Tucker
preserves under the symmetric flow. Otherwise the full height is meshed with ``"bottom"`` at
``x3 = 0``. Boundary names: ``"top"``, ``"bottom"`` or ``"mid"``, ``"side"``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .meshing import interruptible, large

__all__ = ["CylinderMesh", "cylinder_mesh"]


@dataclass
class CylinderMesh:
    """An NGSolve mesh of the sample plus the bookkeeping the squeeze driver needs.

    ``rings`` maps a label (``"mid"``, ``"top"``, ``"bottom"``) to the vertex numbers (0-based) of
    the lateral surface at that height, ordered by angle in the reference configuration (only for
    the layered kind; for ``"occ"`` they are found by height with a tolerance).

    Distributed (MPI) meshes: ``comm`` is the mpi4py communicator, ``mesh`` this rank's piece and
    ``rings`` is empty (serial vertex numbers mean nothing on a piece); the driver finds the rim
    vertices from ``ring_heights`` (label -> height of the ring, mm) and ``r0`` instead.
    """

    mesh: object
    h0: float
    r0: float
    symmetric: bool
    maxh: float
    layers: int
    kind: str
    rings: dict[str, NDArray[np.int64]]
    ring_heights: dict[str, float] = field(default_factory=dict)
    comm: Any | None = None
    outline: Any | None = None  # a fiberflow.fem.charge.Outline; None: the circle of radius r0

    @property
    def height(self) -> float:
        """Height of the meshed region (``h0/2`` when symmetric)."""
        return self.h0 / 2.0 if self.symmetric else self.h0

    def top_plate(self, compression: float) -> float:
        """Height (mm) of the top plate above the bottom plate (or the midplane) at
        ``compression`` (travel over ``h0``): ``height (1 - compression)``."""
        return self.height * (1.0 - compression)

    @property
    def bottom_name(self) -> str:
        """Name of the lower boundary: ``"mid"`` (symmetry plane) or ``"bottom"`` (plate)."""
        return "mid" if self.symmetric else "bottom"


#: Netgen's mesh-size grading away from a refined rim (0: uniform, 1: fastest growth): 0.5 gave
#: the smallest force error per element of 0.3 and 0.5 on the paper's no-slip cylinder.
RIM_GRADING = 0.5


def _disk_triangulation(r0: float, maxh: float, rim_maxh: float | None = None
                        ) -> tuple[NDArray, NDArray, NDArray]:  # fmt: skip
    """Netgen triangulation of the disk: points (n, 2), triangles (m, 3), boundary ring (k,);
    ``rim_maxh``: the element size on the rim, growing to ``maxh`` inside (:data:`RIM_GRADING`)."""
    from netgen.geom2d import SplineGeometry

    geo = SplineGeometry()
    if rim_maxh is None:
        geo.AddCircle((0.0, 0.0), r0, bc="side")
        m2 = geo.GenerateMesh(maxh=maxh)
    else:
        geo.AddCircle((0.0, 0.0), r0, bc="side", maxh=rim_maxh)
        m2 = geo.GenerateMesh(maxh=maxh, grading=RIM_GRADING)
    pts = np.array([[p[0], p[1]] for p in m2.Points()], dtype=float)
    tris = np.array([[v.nr - 1 for v in el.vertices] for el in m2.Elements2D()], dtype=np.int64)
    ring = np.unique(np.array([[v.nr - 1 for v in el.vertices] for el in m2.Elements1D()]))
    # project the boundary points exactly onto the circle (netgen already does; be safe)
    rr = np.hypot(pts[ring, 0], pts[ring, 1])
    pts[ring] *= (r0 / rr)[:, None]
    ang = np.arctan2(pts[ring, 1], pts[ring, 0])
    return pts, tris, ring[np.argsort(ang)]


def _levels(k: int, npl: int, mirrored: int) -> tuple[int, int]:
    """Vertex offsets (``lo``, ``hi``) of layer ``k``'s two levels as the split rule sees them:
    swapped for the ``mirrored`` lowest layers, whose split is the reflection of the rule."""
    lo, hi = k * npl, (k + 1) * npl
    return (hi, lo) if k < mirrored else (lo, hi)


def split_prisms(tris: NDArray, layers: int, npl: int, mirrored: int = 0) -> NDArray:
    """Split the prisms of an extruded triangulation into tetrahedra, conformingly.

    With the triangle's vertices sorted ``a < b < c`` the prism ``(a, b, c, a', b', c')`` becomes
    ``(a, b, c, a')``, ``(b, c, a', b')``, ``(c, a', b', c')``: every side quad ``(i, j, j', i')``
    with ``i < j`` is cut along ``j - i'``, a rule that depends only on the two vertex numbers.
    The lowest ``mirrored`` layers swap the roles of their two levels (cut along ``j' - i``), the
    mirror image of the rule; horizontal faces are whole triangles, so layers still conform.
    """
    t = np.sort(tris, axis=1)
    a, b, c = t[:, 0], t[:, 1], t[:, 2]
    tets = []
    for k in range(layers):
        lo, hi = _levels(k, npl, mirrored)
        tets.append(np.stack([a + lo, b + lo, c + lo, a + hi], axis=1))
        tets.append(np.stack([b + lo, c + lo, a + hi, b + hi], axis=1))
        tets.append(np.stack([c + lo, a + hi, b + hi, c + hi], axis=1))
    return np.concatenate(tets)


def orient_tets(tets: NDArray, xyz: NDArray) -> NDArray:
    """Order each tetrahedron's vertices so its signed volume is negative (netgen's convention)."""
    p = xyz[tets]
    vol = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
    out = tets.copy()
    flip = vol > 0
    out[flip, 0], out[flip, 1] = tets[flip, 1], tets[flip, 0]
    return out


def orient_faces(faces: NDArray, xyz: NDArray, outward: NDArray) -> NDArray:
    """Order triangles so that their right-hand-rule normal points along ``outward``.

    With ``domin = 1`` NGSolve's ``specialcf.normal`` is then the outer normal (checked in the
    tests).
    """
    p = xyz[faces]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = faces.copy()
    flip = np.einsum("ij,ij->i", nrm, outward) < 0
    out[flip, 1], out[flip, 2] = faces[flip, 2], faces[flip, 1]
    return out


def side_faces(ring: NDArray, layers: int, npl: int, mirrored: int = 0) -> NDArray:
    """Lateral quads of a ring split with the prism rule of :func:`split_prisms` (diagonal
    ``j - i'`` for ``i < j``, ``j' - i`` in the ``mirrored`` lowest layers)."""
    i0, i1 = ring, np.roll(ring, -1)
    i, j = np.minimum(i0, i1), np.maximum(i0, i1)
    out = []
    for k in range(layers):
        lo, hi = _levels(k, npl, mirrored)
        out.append(np.stack([i + lo, j + lo, i + hi], axis=1))
        out.append(np.stack([j + lo, i + hi, j + hi], axis=1))
    return np.concatenate(out)


def _edge_normals(pts: NDArray, ring: NDArray) -> NDArray:
    """Outward unit normals (k, 3) of the boundary edges ``(ring[i], ring[i+1])``."""
    p = pts[ring]
    d = np.roll(p, -1, axis=0) - p
    x, y = p[:, 0], p[:, 1]
    ccw = np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) > 0
    n = np.column_stack([d[:, 1], -d[:, 0]]) * (1.0 if ccw else -1.0)
    return np.column_stack([n, np.zeros(len(n))])


def layered_prisms(pts: NDArray, tris: NDArray, sides: dict[str, tuple[NDArray, float]],
                   h: float, layers: int, bottom: str, material: str = "sample",
                   mirror: bool = True):  # fmt: skip
    """Extrude a plane triangulation (points (n, 2), triangles) to height ``h`` in ``layers``
    layers of prisms split into tetrahedra (vertex ``i`` of level ``k`` is ``i + k n``).

    Boundaries: ``bottom`` (``z = 0``), ``top`` (``z = h``) and one lateral region per entry of
    ``sides``: name -> (boundary ring in order, ``+1`` for an outer boundary, ``-1`` for a hole).
    With ``mirror``, unless ``bottom`` is the symmetry plane ``"mid"``, the lower half of the
    layers is split with the reflected rule, so the mesh is symmetric about ``z = h/2``. Returns
    the netgen mesh.
    """
    import netgen.meshing as ngm

    npl = len(pts)
    z = np.linspace(0.0, h, layers + 1)
    xyz = np.concatenate([np.column_stack([pts, np.full(npl, zk)]) for zk in z])
    mirrored = layers // 2 if mirror and bottom != "mid" else 0
    tets = orient_tets(split_prisms(tris, layers, npl, mirrored), xyz)
    m = ngm.Mesh(dim=3)
    m.AddPoints(np.ascontiguousarray(xyz))
    names = [bottom, "top", *sides]
    for nr, name in enumerate(names, start=1):
        m.Add(ngm.FaceDescriptor(surfnr=nr, domin=1, domout=0, bc=nr))
        m.SetBCName(nr - 1, name)
    m.SetMaterial(1, material)
    m.AddElements(dim=3, index=1, data=np.ascontiguousarray(tets, dtype=np.int32), base=0)
    ez = np.array([0.0, 0.0, 1.0])
    faces = [orient_faces(tris, xyz, np.tile(-ez, (len(tris), 1))),
             orient_faces(tris + layers * npl, xyz, np.tile(ez, (len(tris), 1)))]  # fmt: skip
    for ring, sign in sides.values():  # lateral quads split with the same rule as the prisms
        n = sign * _edge_normals(pts, ring)
        faces.append(orient_faces(side_faces(ring, layers, npl, mirrored), xyz,
                                  np.tile(np.concatenate([n, n]), (layers, 1))))  # fmt: skip
    for nr, f in enumerate(faces, start=1):
        m.AddElements(dim=2, index=nr, data=np.ascontiguousarray(f, dtype=np.int32), base=0)
    return m


def prism_rings(ring: NDArray, npl: int, h: float, layers: int,
                bottom: str) -> tuple[dict[str, NDArray[np.int64]], dict[str, float]]:  # fmt: skip
    """The lateral rings (label -> vertex numbers) of :func:`layered_prisms` and their heights:
    ``bottom``, ``top`` and, for an even number of layers over the full height, ``mid``."""
    rings = {bottom: ring.astype(np.int64), "top": (ring + layers * npl).astype(np.int64)}
    if bottom == "bottom" and layers % 2 == 0:
        rings["mid"] = (ring + (layers // 2) * npl).astype(np.int64)
    return rings, _ring_heights(h, layers, bottom, "layered")


def _layered(h: float, r0: float, maxh: float, layers: int, bottom: str, child: bool = False,
             rim_maxh: float | None = None):  # fmt: skip
    """The layered mesh; ``child``: triangulate a large disk in a child process
    (:func:`fiberflow.fem.meshing.interruptible`, so that Ctrl-C and SIGTERM stop it)."""
    big = child and large(math.pi * r0 * r0, rim_maxh or maxh)
    pts, tris, ring = interruptible(lambda: _disk_triangulation(r0, maxh, rim_maxh), child=big)
    m = layered_prisms(pts, tris, {"side": (ring, 1.0)}, h, layers, bottom)
    return m, prism_rings(ring, len(pts), h, layers, bottom)[0]


def _stretch(h: float, maxh: float, layers: int | None) -> float:
    """Axial stretch ``s`` of the OCC cylinder of height ``h`` for tetrahedra ``h / layers``
    thick at in-plane size ``maxh`` (module docstring); 1 without ``layers`` (isotropic)."""
    return 1.0 if layers is None else maxh * layers / h


def _occ(h: float, r0: float, maxh: float, bottom: str, rim_maxh: float | None = None,
         s: float = 1.0):  # fmt: skip
    """The OCC mesh of the cylinder, meshed stretched by ``s`` along its axis and scaled back
    (:func:`_stretch`)."""
    from netgen.occ import Axes, Cylinder, OCCGeometry, X, Z

    def cylinder(height: float) -> OCCGeometry:
        cyl = Cylinder(Axes((0, 0, 0), n=Z, h=X), r=r0, h=height)
        if rim_maxh is not None:  # the rim circles (and the seam), netgen grading inward
            cyl.edges.maxh = rim_maxh
        cyl.faces.name = "side"
        cyl.faces.Min(Z).name = bottom
        cyl.faces.Max(Z).name = "top"
        return OCCGeometry(cyl)

    m = cylinder(h * s).GenerateMesh(maxh=maxh)
    if s != 1.0:  # scale back (a view of netgen's points); curving then uses the true cylinder
        m.Coordinates()[:, 2] /= s
        m.SetGeometry(cylinder(h))
    return m, {}


def _occ_rings(mesh, h: float, r0: float, bottom: str) -> dict[str, NDArray[np.int64]]:
    xyz = np.array([v.point for v in mesh.vertices])
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    on_side = np.abs(r - r0) < 1e-6 * r0
    out = {}
    for name, zc in ((bottom, 0.0), ("top", h)):
        idx = np.nonzero(on_side & (np.abs(xyz[:, 2] - zc) < 1e-8 * max(h, 1.0)))[0]
        out[name] = idx[np.argsort(np.arctan2(xyz[idx, 1], xyz[idx, 0]))].astype(np.int64)
    return out


def cylinder_mesh(
    h0: float = 6.0,
    r0: float = 30.0,
    maxh: float = 3.0,
    *,
    layers: int | None = None,
    symmetric: bool = True,
    kind: str = "layered",
    comm: Any | None = None,
    rim_maxh: float | None = None,
) -> CylinderMesh:
    """Mesh the sample cylinder (height ``h0``, radius ``r0``, mm).

    ``maxh`` is the in-plane element size; ``layers`` the number of element layers through the
    meshed height (default: ``max(3, ceil(height / (maxh / 2)))`` for the full height, half of it
    with ``symmetric``, at least 2), so that no-slip shear layers see at least three elements
    through the full thickness (docs/theory.md section 5). For ``kind="occ"``, ``layers`` makes
    the tetrahedra about ``height / layers`` thick (module docstring); without it they are
    isotropic.

    ``comm``: an mpi4py communicator with more than one rank: rank 0 builds the mesh and
    distributes it (:func:`fiberflow.fem.parallel.distribute_mesh`); every rank gets its piece.

    ``rim_maxh``: a smaller element size on the rim, graded to ``maxh`` inside. The corner where
    a no-slip plate meets the free surface is singular (docs/numerics.md, rim grading); refining
    toward it converges the force faster than refining everywhere.
    """
    if not (h0 > 0 and r0 > 0 and maxh > 0):
        raise ValueError(f"h0, r0 and maxh must be positive, got {h0!r}, {r0!r}, {maxh!r}")
    if rim_maxh is not None and not 0 < rim_maxh <= maxh:
        raise ValueError(f"rim_maxh must be in (0, maxh = {maxh!r}], got {rim_maxh!r}")
    from ngsolve import Mesh

    h = h0 / 2.0 if symmetric else h0
    bottom = "mid" if symmetric else "bottom"
    s = _stretch(h, maxh, layers)  # before the default: the OCC kind is isotropic without layers
    occ_layers = layers
    if layers is None:
        full = max(3, math.ceil(h0 / (maxh / 2.0)))
        layers = max(2, math.ceil(full / 2)) if symmetric else full
    if layers < 1:
        raise ValueError(f"layers must be >= 1, got {layers!r}")
    if kind not in ("layered", "occ"):
        raise ValueError(f"kind must be 'layered' or 'occ', got {kind!r}")
    heights = _ring_heights(h, layers, bottom, kind)

    def build(child: bool = comm is None):  # (netgen mesh, rings by serial vertex number)
        if kind == "layered":
            return _layered(h, r0, maxh, layers, bottom, child, rim_maxh)
        area = 2 * math.pi * r0 * (r0 + h * s)
        return interruptible(lambda: _occ(h, r0, maxh, bottom, rim_maxh, s), occ=True,
                             child=child and large(area, rim_maxh or maxh))

    if comm is not None:  # rank 0 builds, every rank gets its piece; rings by height only
        from .parallel import distribute_mesh

        ngmesh = distribute_mesh(lambda: build(child=False)[0], comm)
        rings = {}
    else:
        ngmesh, rings = build()
    mesh = Mesh(ngmesh)
    if kind == "occ":
        layers = occ_layers or 0
        rings = _occ_rings(mesh, h, r0, bottom) if comm is None else {}
    return CylinderMesh(mesh, h0, r0, symmetric, maxh, layers, kind, rings, heights, comm)


def _ring_heights(h: float, layers: int, bottom: str, kind: str) -> dict[str, float]:
    """Heights of the rings of :func:`_layered` / :func:`_occ_rings` (same labels)."""
    heights = {bottom: 0.0, "top": h}
    if kind == "layered" and bottom == "bottom" and layers % 2 == 0:
        heights["mid"] = (layers // 2) * (h / layers)
    return heights

