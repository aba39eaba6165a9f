"""The size of a run before meshing: elements, DOFs and memory, checked against the machine."""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

from .charge import Outline

__all__ = ["SizeEstimate", "available_memory", "check_size", "estimate_size", "rim_cells"]


@dataclass(frozen=True)
class SizeEstimate:
    """Elements, DOFs and memory of a squeeze mesh, estimated before meshing.

    Layered meshes of split prisms have about ``7 V / (maxh^2 dz)`` tetrahedra and
    ``35 V / (maxh^2 dz)`` Taylor-Hood DOFs (``V`` the meshed volume, ``dz`` the layer thickness;
    fitted to meshes of 2k-80k DOFs to 10 %). A layered mesh with ``rim_maxh`` has, per layer,
    ``1.3 * 2 pi r0 int (1/h(d)^2 - 1/maxh^2) dd`` more cells, the size ``h = rim_maxh + g d``
    growing with the distance ``d`` from the rim at netgen's grading ``g`` (0.5) up to ``maxh``
    (the 1.3 fitted to rim sizes of 1/16 to 1/3 of ``maxh``, to 10 %). OCC meshes use the same
    count with ``dz = maxh`` (isotropic) or ``height / layers`` (anisotropic) and no rim band:
    0.8-1.7 times their real DOFs (measured at maxh 3-6, layers 3-8). Memory: the direct solver
    (UMFPACK) measured 1.22 GiB at 62.7k DOFs growing as ``n^1.4`` (15.7 GiB at 374k); the
    iterative solver 17 kB per DOF (sparse Cholesky factor; PARDISO less). Both as measured on
    this project's machines.
    """

    elements: int
    dofs: int
    bytes: float

    def __str__(self) -> str:
        return (f"about {self.elements:,} elements, {self.dofs:,} DOFs and "
                f"{self.bytes / 2**30:.1f} GiB")  # fmt: skip


def estimate_size(kw: dict, maxh: float, charge: Outline | None) -> SizeEstimate:
    """:class:`SizeEstimate` of the squeeze keywords ``kw`` at in-plane size ``maxh``."""
    height = kw["h0"] / 2.0 if kw["symmetric"] else kw["h0"]
    area = charge.area if charge is not None else math.pi * kw["r0"] ** 2
    layers = kw["layers"] or max(2, math.ceil(height / (maxh / 2.0)))
    isotropic = kw["mesh_kind"] == "occ" and not kw["layers"]
    dz = maxh if isotropic else height / layers
    cells = area * height / (maxh**2 * dz)
    rim = kw.get("rim_maxh")
    if rim is not None and charge is None and kw["mesh_kind"] != "occ":
        cells += rim_cells(kw["r0"], maxh, rim) * height / dz
    dofs = 35.0 * cells
    direct = kw["solver"] == "direct" or (kw["solver"] == "auto" and dofs <= 120_000)
    mem = 1.22 * 2**30 * (dofs / 62_700) ** 1.4 if direct else 17e3 * dofs
    return SizeEstimate(int(7 * cells), int(dofs), mem)


def rim_cells(r0: float, maxh: float, rim_maxh: float) -> float:
    """In-plane cells that grading the disk of radius ``r0`` from ``rim_maxh`` on its rim to
    ``maxh`` inside adds to the ``pi r0^2 / maxh^2`` of a uniform one (:class:`SizeEstimate`)."""
    from .mesh import RIM_GRADING as g

    band = (1.0 / rim_maxh - 1.0 / maxh) / g - (maxh - rim_maxh) / (g * maxh**2)
    return 1.3 * 2.0 * math.pi * r0 * band


def available_memory() -> float:
    """Bytes of memory available to a new allocation (``MemAvailable``; total RAM elsewhere)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def check_size(kw: dict, maxh: float, charge: Outline | None) -> None:
    """Refuse a mesh whose estimated memory exceeds what the machine has (unless ``force``)."""
    size = estimate_size(kw, maxh, charge)
    have = available_memory()
    if kw["progress"]:
        print(f"fiberflow: the mesh will have {size}", file=sys.stderr)
    if size.bytes > have and not kw["force"]:
        raise ValueError(f"the mesh would have {size}, but {have / 2**30:.1f} GiB are available; "
                         "coarsen maxh or layers, use the iterative solver, or force the run "
                         "(force=True, --force)")  # fmt: skip
