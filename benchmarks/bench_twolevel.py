"""MinRes iterations of the saddle system with the two-level velocity preconditioner against the
whole velocity factor (the baseline), over mesh refinement and the anisotropy ``beta``.

One linear solve of the first step of the no-slip tensorial squeeze (paper ``A0``, symmetric half,
MinRes to 1e-8 as in ``bench_fem.py``) per mesh, ``beta`` and preconditioner, in the same run:
``factor`` (the velocity block factored whole with ``--factor``) and ``twolevel``
(:mod:`fiberflow.fem.twolevel`: only its P1 part factored). Times are wall clock of the build and
of the MinRes solve; on a shared machine compare the iterations.

    .venv/bin/python benchmarks/bench_twolevel.py
    .venv/bin/python benchmarks/bench_twolevel.py --mesh 4:3 3:4 --beta 99 --factor pardiso

A mesh is ``maxh:layers`` (element layers through the half height); the default three keep the
in-plane to through-thickness aspect at about 4 and refine by sqrt(2).
"""

from __future__ import annotations

import argparse
import json
import time


def one(maxh: float, layers: int, beta: float, preconditioner: str, factor: str) -> dict:
    import numpy as np

    from fiberflow.fem.material import ElementLaw, model_object
    from fiberflow.fem.mesh import cylinder_mesh
    from fiberflow.fem.nonlinear import NonlinearIteration
    from fiberflow.fem.squeeze import paper_A0, squeeze_flow

    cm = cylinder_mesh(maxh=maxh, layers=layers)
    law = ElementLaw(model_object("tensorial", None, beta), "IBOF")
    fe = squeeze_flow(cm, law, bc="noslip", update=lambda A, L, ds: A,
                      nonlinear=NonlinearIteration(), eta_ref=1e5, friction=1e-6, graddiv=100.0,
                      solver="iterative", tol=1e-8, factor=factor,
                      preconditioner=preconditioner)  # fmt: skip
    A = np.broadcast_to(paper_A0(), (fe.ne, 3, 3))
    fe.S.set_viscosity(law.secant(A, None))
    fe.S.set_drive_velocity(1.0)
    t0 = time.perf_counter()
    info = fe.S.correct(fe.S.residual())
    total = time.perf_counter() - t0
    return {"maxh": maxh, "layers": layers, "beta": beta, "ndof": fe.S.ndof,
            "preconditioner": preconditioner, "iterations": info.iterations,
            "build_s": fe.S.factor_seconds, "solve_s": total - fe.S.factor_seconds}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--mesh", nargs="*", default=["4:3", "3:4", "2.12:6"])
    p.add_argument("--beta", nargs="*", type=float, default=[0.0, 9.0, 99.0])
    p.add_argument("--factor", default="sparsecholesky", help="pardiso or sparsecholesky")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    rows = []
    print(f"{'mesh':>7s} {'ndof':>7s} {'beta':>5s} | {'factor its':>10s} {'build s':>7s} "
          f"{'solve s':>7s} | {'twolevel its':>12s} {'build s':>7s} {'solve s':>7s}")  # fmt: skip
    for mesh in a.mesh:
        h, layers = mesh.split(":")
        for beta in a.beta:
            f, t = (one(float(h), int(layers), beta, pc, a.factor) for pc in ("factor", "twolevel"))
            rows += [f, t]
            print(f"{mesh:>7s} {f['ndof']:7d} {beta:5.0f} | {f['iterations']:10d} "
                  f"{f['build_s']:7.2f} {f['solve_s']:7.2f} | {t['iterations']:12d} "
                  f"{t['build_s']:7.2f} {t['solve_s']:7.2f}", flush=True)  # fmt: skip
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
