"""Mesh-refinement study of the non-lubricated FE squeeze: force and axis ratio at 14 %.

    .venv/bin/python benchmarks/mesh_study_fem.py --maxh 6 4 3 2 --models tensorial iiso

Prints a table (maxh, layers through the half height, DOFs, force at 1 % and at the end, axis
ratio and angle of the midplane outline at the end, solves, seconds) and writes it as JSON.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from fiberflow.fem import paper_A0, simulate
from fiberflow.fem.mesh import cylinder_mesh


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maxh", type=float, nargs="*", default=[6.0, 4.0, 3.0, 2.0])
    p.add_argument("--models", nargs="*", default=["tensorial", "iiso"])
    p.add_argument("--compression", type=float, default=0.14)
    p.add_argument("--n-steps", type=int, default=14)
    p.add_argument("--nl-tol", type=float, default=1e-4)
    p.add_argument("--solver", default="auto")
    p.add_argument("--json", default="mesh_study_fem.json")
    a = p.parse_args()
    rows = []
    print(f"{'model':9s} {'maxh':>5s} {'lay':>3s} {'ndof':>7s} {'F(1%) N':>9s} {'F_end N':>9s} "
          f"{'ratio':>7s} {'angle':>6s} {'solves':>6s} {'s':>6s}")  # fmt: skip
    for model in a.models:
        for h in a.maxh:
            t0 = time.perf_counter()
            r = simulate(paper_A0(), model, beta=99.0, bc="noslip", maxh=h,
                         compression=a.compression, n_steps=a.n_steps, nl_tol=a.nl_tol,
                         solver=a.solver, progress=False)  # fmt: skip
            sec = time.perf_counter() - t0
            row = {"model": model, "maxh": h, "layers": cylinder_mesh(maxh=h).layers,
                   "ndof": r.info["ndof"], "force_1pct": float(np.interp(0.01, r.compression,
                                                                          r.force)),
                   "force_end": float(r.force[-1]), "axis_ratio": float(r.axis_ratio[-1]),
                   "angle_deg": float(np.degrees(r.angle[-1])), "solves": int(r.iterations.sum()),
                   "seconds": sec}  # fmt: skip
            rows.append(row)
            print(f"{model:9s} {h:5.2f} {row['layers']:3d} {row['ndof']:7d} "
                  f"{row['force_1pct']:9.1f} {row['force_end']:9.1f} {row['axis_ratio']:7.4f} "
                  f"{row['angle_deg']:6.1f} {row['solves']:6d} {sec:6.0f}", flush=True)
            with open(a.json, "w") as f:
                json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
