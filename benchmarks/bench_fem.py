"""Time and peak memory per FE squeeze step against the number of DOFs.

One "step" of the Lagrangian squeeze driver with the tensorial model (paper A0, beta = 99, no-slip
plates, symmetric half mesh): closure + Mandel viscosity, assembly, linear solve, orientation
update. Each size runs in its own subprocess so that the peak RSS is that of the size alone.
Two steps are timed: the first (with the factorization) and the second (the iterative solver
reuses the factor; the direct solver refactors). The iterative solver runs with both velocity
factorizations, MKL PARDISO and NGSolve's sparse Cholesky, in the same run (``--factor``), and
optionally with the two-level preconditioner that factors only the P1 part of the velocity block
(``--preconditioner factor twolevel``).

    .venv/bin/python benchmarks/bench_fem.py        # ~60k, 150k, 370k DOFs; direct at 60k only
    .venv/bin/python benchmarks/bench_fem.py --mesh 2.2 1.24:6 --solver iterative --factor pardiso
    .venv/bin/python benchmarks/bench_fem.py --mesh 0.75:6 --solver iterative \
        --factor sparsecholesky --preconditioner twolevel   # 1e6 DOFs without MKL

A mesh is ``maxh`` or ``maxh:layers`` (element layers through the half height).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def one(maxh: float, layers: int | None, solver: str, factor: str, bc: str,
        preconditioner: str = "factor") -> dict:
    import numpy as np

    from fiberflow import orientation
    from fiberflow.fem.material import ElementLaw, model_object
    from fiberflow.fem.nonlinear import NonlinearIteration
    from fiberflow.fem.squeeze import paper_A0, squeeze_flow

    t0 = time.perf_counter()
    from fiberflow.fem.mesh import cylinder_mesh

    cm = cylinder_mesh(maxh=maxh, layers=layers)
    law = ElementLaw(model_object("tensorial", None, None), "IBOF")
    fe = squeeze_flow(cm, law, bc=bc, update=lambda A, L, ds: A, nonlinear=NonlinearIteration(),
                      eta_ref=1e5, friction=1e-6, graddiv=100.0, solver=solver, tol=1e-8,
                      factor=factor, preconditioner=preconditioner)  # fmt: skip
    setup = time.perf_counter() - t0
    A = np.broadcast_to(paper_A0(), (fe.ne, 3, 3)).copy()
    rows = []
    for k in range(2):
        t1 = time.perf_counter()
        fe.S.set_viscosity(law.secant(A, None))
        tv = time.perf_counter() - t1
        fe.S.set_drive_velocity(1.0)  # the top of the half moves at 0.5 mm/s
        r = fe.S.residual()
        info = fe.S.correct(r)
        L = fe.element_L()
        t2 = time.perf_counter()
        A = orientation.step(A, L, 0.03, "folgar_tucker", "IBOF", xi=1.0, Ci=0.01)
        to = time.perf_counter() - t2
        rows.append({"step": k, "total_s": time.perf_counter() - t1, "viscosity_s": tv,
                     "assembly_s": info.assembly_seconds, "solve_s": info.seconds,
                     "iterations": info.iterations, "orientation_s": to,
                     "factor_s": fe.S.factor_seconds if info.refactored else 0.0})  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # GiB (ru_maxrss in KiB)
    kind = fe.S.solver if fe.S.solver == "direct" else f"{fe.S.solver}/{fe.S.factor}"
    if preconditioner != "factor":
        kind += f"/{preconditioner}"
    return {"maxh": maxh, "layers": cm.layers, "ndof": fe.S.ndof, "ne": fe.ne, "solver": kind,
            "bc": bc, "setup_s": setup, "steps": rows, "peak_GiB": peak}  # fmt: skip


def _mesh(text: str) -> tuple[float, int | None]:
    h, _, layers = text.partition(":")
    return float(h), int(layers) if layers else None


def _runs(a) -> list[tuple[str, str, str, str]]:
    """(solver, factor, preconditioner, mesh); the direct solver only on the smallest mesh by
    default."""
    runs = []
    for solver in a.solver:
        factors = a.factor if solver == "iterative" else ["auto"]
        pres = a.preconditioner if solver == "iterative" else ["factor"]
        meshes = a.mesh if (solver != "direct" or a.direct_all) else a.mesh[:1]
        runs += [(solver, f, pc, m) for f in factors for pc in pres for m in meshes]
    return runs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mesh", nargs="*", default=["2.2", "1.6", "1.24:6"])
    p.add_argument("--solver", nargs="*", default=["iterative", "direct"])
    p.add_argument("--factor", nargs="*", default=["pardiso", "sparsecholesky"])
    p.add_argument("--direct-all", action="store_true", help="direct solver on every mesh")
    p.add_argument("--preconditioner", nargs="*", default=["factor"],
                   help="factor (the velocity block factored) and/or twolevel (its P1 part only)")
    p.add_argument("--bc", default="noslip")
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--json", default=None)
    a = p.parse_args()
    if a.one:
        h, layers = _mesh(a.mesh[0])
        print(json.dumps(one(h, layers, a.solver[0], a.factor[0], a.bc, a.preconditioner[0])))
        return
    out = []
    print(f"{'solver':35s} {'mesh':>7s} {'ndof':>8s} {'step1 s':>8s} {'step2 s':>8s} "
          f"{'asm s':>6s} {'its':>4s} {'peak GiB':>8s}")  # fmt: skip
    for solver, factor, pc, mesh in _runs(a):
        cmd = [sys.executable, __file__, "--one", "--mesh", mesh, "--solver", solver,
               "--factor", factor, "--preconditioner", pc, "--bc", a.bc]  # fmt: skip
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            print(f"{solver}/{factor} {mesh} failed: {res.stderr.strip().splitlines()[-1:]}")
            continue
        d = json.loads(res.stdout.strip().splitlines()[-1])
        out.append(d)
        s1, s2 = d["steps"]
        print(f"{d['solver']:35s} {mesh:>7s} {d['ndof']:8d} {s1['total_s']:8.1f} "
              f"{s2['total_s']:8.1f} {s2['assembly_s']:6.2f} {s2['iterations']:4d} "
              f"{d['peak_GiB']:8.2f}", flush=True)  # fmt: skip
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
