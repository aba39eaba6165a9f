"""Mesh families for the paper's tensorial no-slip case (issue 13, item 2): the same case on
layered and unstructured (OCC) meshes, half and full height, with and without rim grading.

Each family is one ``fiberflow.verify.converge`` study of mesh levels only (``time_levels = 0``;
its folder is reused: finished runs are not redone), so a family can be extended by a level
later. For the force at 0 %, 7 % and 14 % compression and the axis ratio and angle at 14 % the
script prints the values per level and two estimates: the study's own (monotonicity checked over
all levels) and the GCI from the three finest levels only (Celik et al. 2008, J. Fluids Eng.
130:078001: the procedure on the three finest grids), then whether the families' three-finest
bands overlap.

    python benchmarks/mesh_families.py --out runs/families                     # all (hours)
    python benchmarks/mesh_families.py --out runs/families --only occ-rim-fine occ-full-rim
    python benchmarks/mesh_families.py --out runs/newt --only layered-rim occ-full-rim \
        --model newtonian   # against the axisymmetric reference: benchmarks/axisym_squeeze.py
    python benchmarks/mesh_families.py --out runs/newt-contact --only layered-rim \
        --model newtonian --plate-contact   # with sticking plate contact
    python benchmarks/mesh_families.py --out runs/iso --only layered-rim --planar-isotropic
        # an axisymmetric tensorial case: benchmarks/axisym_squeeze.py --tensorial

The coarse families refine by sqrt 2 from maxh 3-12 mm; the graded OCC ones with three
isotropic elements across the half height (``occ-rim-fine``, ``occ-full-rim``) start at maxh
1.06-1.34 mm and refine by 2^(1/3), up to about 1M DOFs. ``occ-layers-rim`` and
``occ-full-layers-rim`` are OCC meshes flattened to the graded layered family's sizes
(``kind = "occ"`` with ``layers``), refined like it. The finest levels take 5-40 min each on 2
cores. ``layer_sweep.py`` refines the layers alone.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: 1.06 mm / 0.35 mm: the first graded OCC level resolved through the thickness (3 elements
#: across the half height); the fine families refine from it by 2^(1/3) to stay within 1M DOFs.
FINE_MAXH = 3.0 / 2**1.5
FINE_RATIO = 2 ** (1 / 3)
#: family -> ([mesh] table of its coarsest level, default number of levels, refinement ratio).
FAMILIES: dict[str, tuple[str, int, float]] = {
    "layered-a4": ("maxh = 6.0\nlayers = 2", 6, 2**0.5),  # in-plane / through-thickness size 4
    "layered-a8": ("maxh = 12.0\nlayers = 2", 6, 2**0.5),  # aspect 8
    "occ-half": ('maxh = 3.0\nkind = "occ"', 5, 2**0.5),
    "occ-full": ('maxh = 3.0\nkind = "occ"\nsymmetric = false', 4, 2**0.5),
    "occ-rim": ('maxh = 3.0\nkind = "occ"\nrim_maxh = 1.0', 4, 2**0.5),  # rim a third of maxh
    "layered-rim": ("maxh = 3.0\nrim_maxh = 1.0\nlayers = 6", 3, 2**0.5),
    # unstructured (OCC) tetrahedra with layered-rim's sizes: maxh wide, height / layers thick
    "occ-layers-rim": ('maxh = 3.0\nkind = "occ"\nrim_maxh = 1.0\nlayers = 6', 3, 2**0.5),
    "occ-full-layers-rim": ('maxh = 3.0\nkind = "occ"\nrim_maxh = 1.0\nlayers = 12\n'
                            "symmetric = false", 3, 2**0.5),  # fmt: skip
    "occ-rim-fine": (f'maxh = {FINE_MAXH!r}\nkind = "occ"\nrim_maxh = {FINE_MAXH / 3!r}', 3,
                     FINE_RATIO),  # fmt: skip
    "occ-full-rim": (f'maxh = {FINE_MAXH * FINE_RATIO!r}\nkind = "occ"\n'
                     f"rim_maxh = {FINE_MAXH * FINE_RATIO / 3!r}\nsymmetric = false", 3,
                     FINE_RATIO),  # fmt: skip
}
#: Reported per family: the force at 0 %, half-way (7 %) and 14 %, the axis ratio and angle at 14 %.
REPORTED = ("force_initial", "force_half", "force_final", "axis_ratio_final", "angle_final")
QUANTITIES = ("force_initial", "force", "force_final", "axis_ratio_final", "angle_final")


def case_text(mesh: str, model: str = "tensorial", contact: bool = False,
              planar_isotropic: bool = False) -> str:  # fmt: skip
    """``examples/noslip_tensorial.toml`` with its ``[mesh]`` table replaced by ``mesh``; for
    ``model = "newtonian"`` its viscosity model replaced (the orientation is then only carried);
    with ``contact`` the plates' sticking contact on (``plate_contact = true``); with
    ``planar_isotropic`` the charge starts planar isotropic (``principal = [0.5, 0.5, 0]``), so
    that the case is axisymmetric (``fiberflow.verify.axisymmetric_squeeze`` with ``A0``)."""
    path = Path(__file__).resolve().parents[1] / "examples" / "noslip_tensorial.toml"
    text = path.read_text()
    if planar_isotropic:
        text = text.replace("principal = [0.81, 0.19, 0.0]", "principal = [0.5, 0.5, 0.0]", 1)
    if model != "tensorial":
        text = text.replace('model = "tensorial"', f"model = {model!r}", 1)
        text = text.replace("\nrs = ", "\n# rs = ", 1)
    if contact:
        text = text.replace('[process]\nbc = "noslip"', '[process]\nbc = "noslip"\n'
                            "plate_contact = true", 1)  # fmt: skip
    head, rest = text.split("[mesh]", 1)
    tail = rest[rest.index("\n[") :]  # the tables after [mesh]
    return f"{head}[mesh]\n{mesh}\n{tail}"


def study(name: str, out: Path, levels: int, model: str = "tensorial",
          contact: bool = False, planar_isotropic: bool = False) -> dict:  # fmt: skip
    from fiberflow.case import parse_case
    from fiberflow.verify import converge, estimate_convergence
    from fiberflow.verify.converge import ANGLE_ATOL

    mesh, _, ratio = FAMILIES[name]
    case = parse_case(case_text(mesh, model, contact, planar_isotropic))
    s = converge(case, out / name, levels=levels, ratio=ratio, time_levels=0,
                 quantities=QUANTITIES, progress=False)  # fmt: skip
    row = {}
    for q in REPORTED:
        if q == "force_half":  # the force series at the middle state
            e = s.mesh["force"]
            series = np.asarray(e.values, dtype=float)
            h, v = list(e.h), list(series[:, series.shape[1] // 2])
            e = estimate_convergence(h, v)
        else:
            e = s.mesh[q]
            h, v = list(e.h), list(e.values)  # finest first
        three = estimate_convergence(h[:3], v[:3], atol=ANGLE_ATOL if q == "angle_final" else 0.0)
        row[q] = {"h": h, "values": v, "estimate": e.estimate, "error": e.error,
                  "converged": e.converged, "three": [three.estimate, three.error,
                                                      three.order, three.converged]}  # fmt: skip
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/families")
    p.add_argument("--only", nargs="*", choices=list(FAMILIES), default=list(FAMILIES))
    p.add_argument("--levels", type=int, default=None, help="default: each family's own")
    p.add_argument("--model", choices=("tensorial", "newtonian"), default="tensorial",
                   help="newtonian: the same meshes and steps with a Newtonian charge (compare "
                   "with benchmarks/axisym_squeeze.py)")  # fmt: skip
    p.add_argument("--plate-contact", action="store_true",
                   help="the plates' sticking contact on (plate_contact = true)")
    p.add_argument("--planar-isotropic", action="store_true",
                   help="start planar isotropic: an axisymmetric tensorial case (compare with "
                   "benchmarks/axisym_squeeze.py --tensorial)")  # fmt: skip
    a = p.parse_args()
    out = Path(a.out)
    rows = {}
    for name in a.only:
        rows[name] = study(name, out, a.levels or FAMILIES[name][1], a.model, a.plate_contact,
                           a.planar_isotropic)
        for q, r in rows[name].items():
            vals = " / ".join(f"{v:.6g}" for v in r["values"][::-1])
            est, err, order, ok = r["three"]
            print(f"{name:12s} {q:17s} coarsest->finest {vals}\n{'':30s}study {r['estimate']:.6g}"
                  f" ± {r['error']:.3g} ({'converged' if r['converged'] else 'flagged'}); three "
                  f"finest {est:.6g} ± {err:.3g}, order {order:.2f}", flush=True)  # fmt: skip
    for q in REPORTED:
        bands = {n: (r[q]["three"][0] - r[q]["three"][1], r[q]["three"][0] + r[q]["three"][1])
                 for n, r in rows.items()}  # fmt: skip
        for i, m in enumerate(bands):
            for n in list(bands)[i + 1:]:
                (a0, a1), (b0, b1) = bands[m], bands[n]
                print(f"{q:17s} {m:12s} {n:12s} {'overlap' if a0 <= b1 and b0 <= a1 else 'apart'}")
    (out / "families.json").write_text(json.dumps(rows, indent=1, default=float))


if __name__ == "__main__":
    main()
