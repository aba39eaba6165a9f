"""Through-thickness convergence of the paper's tensorial no-slip case (issue 13, item 2): one
in-plane mesh, the element layers refined alone.

The families of ``mesh_families.py`` refine in plane and through the thickness together. This
script holds the in-plane mesh (``maxh``, ``rim_maxh``) and changes only ``layers``, so that
the through-thickness share of the discretization error of the force and the axis ratio shows
on its own. A level's mesh size is its layer thickness ``height / layers``; the estimate (GCI,
``fiberflow.verify.estimate_convergence``) uses the three finest levels. ``--kind occ`` sweeps
the anisotropic unstructured meshes (``kind = "occ"`` with ``layers``) instead.

    python benchmarks/layer_sweep.py --out runs/layers --layers 3 4 6 9 12 18

Each level is a run folder ``OUT/m<maxh>_r<rim>_l<layers>`` (``_occ`` appended for OCC),
reused when complete.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mesh_families import case_text

HALF_HEIGHT = 3.0  # mm: the symmetric half of the paper's 6 mm charge


def level(out: Path, maxh: float, rim: float, layers: int, kind: str) -> dict[str, float]:
    """One run (resumed or reused): force at 0 / 7 / 14 %, axis ratio and angle at 14 %."""
    from fiberflow.case import parse_case
    from fiberflow.fem import simulate

    mesh = f"maxh = {maxh}\nrim_maxh = {rim}\nlayers = {layers}"
    mesh += '\nkind = "occ"' if kind == "occ" else ""
    folder = out / f"m{maxh}_r{rim}_l{layers}{'_occ' if kind == 'occ' else ''}"
    case = parse_case(case_text(mesh)).replace(out=folder, resume=True, progress=False)
    r = simulate(**case.simulate_kwargs())
    a, b = r.semi_axes[-1]
    return {"layers": layers, "ndof": r.info["ndof"], "force_initial": float(r.force_full_speed[0]),
            "force_half": float(r.force[len(r.force) // 2]), "force_final": float(r.force[-1]),
            "axis_ratio_final": float(a / b), "angle_final": float(r.angle[-1])}


def main() -> None:
    from fiberflow.verify import estimate_convergence

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/layers")
    p.add_argument("--maxh", type=float, default=3.0)
    p.add_argument("--rim-maxh", type=float, default=1.0)
    p.add_argument("--layers", type=int, nargs="+", default=[3, 4, 6, 9, 12, 18])
    p.add_argument("--kind", choices=("layered", "occ"), default="layered")
    a = p.parse_args()
    rows = [level(Path(a.out), a.maxh, a.rim_maxh, n, a.kind) for n in sorted(a.layers)]
    print(f"{a.kind}, maxh {a.maxh} mm, rim_maxh {a.rim_maxh} mm (half height, 14 steps):")
    print(" ".join(f"{c:>9s}" for c in ("layers", "DOFs", "F 0 %", "F 7 %", "F 14 %", "a/b 14 %")))
    for r in rows:
        print(f"{r['layers']:9d} {r['ndof']:9,d} {r['force_initial']:9.1f} {r['force_half']:9.1f} "
              f"{r['force_final']:9.1f} {r['axis_ratio_final']:9.5f}")
    if len(rows) >= 3:
        h = [HALF_HEIGHT / r["layers"] for r in rows[-3:]]
        for q in ("force_initial", "force_half", "force_final", "axis_ratio_final"):
            e = estimate_convergence(h, [r[q] for r in rows[-3:]])
            print(f"three finest, {q:17s} {e.estimate:.6g} +- {e.error:.3g} (order {e.order:.2f}"
                  f"{'' if e.converged else ', flagged: ' + e.reason})")
    (Path(a.out) / f"layer_sweep_{a.kind}.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
