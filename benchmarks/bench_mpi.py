"""MPI scaling of the iterative Stokes solve: the Schwarz preconditioner against the gathered one.

One linear solve of the FE squeeze (paper A0, tensorial model, no-slip plates, symmetric half
mesh, MinRes to ``tol``) per configuration, each in its own ``mpirun`` (or serial) process:

* ``factor``: the default preconditioner; serially the velocity block factored whole (PARDISO),
  under MPI both blocks gathered to rank 0 (``masterinverse``): the baseline;
* ``schwarz``: ``[solver] preconditioner = "schwarz"``, the velocity block by two-level
  additive Schwarz (:class:`fiberflow.fem.parallel.SchwarzPreconditioner`), nothing of it
  gathered.

Rank 0 of a distributed mesh holds no elements, so ``-np N`` computes on ``N - 1`` pieces.
Printed per run: DOFs, MinRes iterations, wall time of the preconditioner setup and of the
solve, per piece the local factor's size (free dofs with the overlap, nonzeros), the values a
rank sends per preconditioner application (vector exchanges with its neighbours, the coarse
allreduce) and at setup (matrix entries), and the largest RSS over the ranks. Tables: MinRes
iterations against pieces and ``beta``; strong scaling (one mesh); weak scaling (about the same
DOFs per piece). Wall times on a 2-core machine say little beyond 2 ranks: the ranks share the
cores (oversubscribed), so the per-rank work and the communication counts are the numbers to
carry to a cluster.

    .venv/bin/python benchmarks/bench_mpi.py             # all three tables (~10 min on 2 cores)
    .venv/bin/python benchmarks/bench_mpi.py --table beta --ranks 3 5
    .venv/bin/python benchmarks/bench_mpi.py --table beta bddc --ranks   # + serial BDDC rows
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: Meshes (cylinder ``maxh``) of the tables: iterations against beta, strong scaling.
BETA_MAXH, STRONG_MAXH = 4.0, 3.0
#: Weak scaling: ``(-np, maxh)`` with about 3,300 DOFs per piece (6,786 / 12,654 / 23,754 DOFs).
WEAK = ((3, 5.0), (5, 4.0), (8, 3.0))
RANKS = (3, 4, 5, 7, 8)  # 2, 3, 4, 6, 7 pieces; at most 8 processes on the shared machine


def one(maxh: float, beta: float, pre: str, tol: float, bc: str = "noslip") -> dict | None:
    """Run one solve in this process (serial or one rank of an MPI run); rank 0 returns."""
    from fiberflow.fem import parallel as par
    from fiberflow.fem.material import ElementLaw, model_object
    from fiberflow.fem.mesh import cylinder_mesh
    from fiberflow.fem.nonlinear import NonlinearIteration
    from fiberflow.fem.squeeze import paper_A0, squeeze_flow

    comm = par.world()
    cm = cylinder_mesh(maxh=maxh, comm=comm)
    law = ElementLaw(model_object("tensorial", None, beta), "IBOF")
    fe = squeeze_flow(cm, law, bc=bc, update=lambda A, L, ds: A,
                      nonlinear=NonlinearIteration(), eta_ref=1e5, friction=1e-6, graddiv=100.0,
                      solver="iterative", tol=tol, preconditioner=pre)  # fmt: skip
    S = fe.S
    S.set_viscosity(law.secant(np.broadcast_to(paper_A0(), (fe.ne, 3, 3)).copy(), None))
    S.set_drive_velocity(1.0)
    t0 = time.perf_counter()
    info = S.correct(S.residual())
    wall = time.perf_counter() - t0
    sch = getattr(S, "schwarz", None)
    mine = {"rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "ne": fe.ne, "ndof_V": S.V.ndof}  # fmt: skip
    if sch is not None and sch.n:
        apps = max(sch.applications, 1)
        mine |= {"factor_dofs": sch.local_dofs, "factor_nnz": sch.local_nnz,
                 "overlap_dofs": sch.n_ext, "bytes_per_apply": sch.bytes_sent / apps,
                 "setup_bytes": sch.setup_bytes, "coarse": sch.coarse_size}  # fmt: skip
    ranks = [mine] if comm is None else comm.allgather(mine)
    if not par.is_root(comm):
        return None
    return {"maxh": maxh, "beta": beta, "bc": bc, "pre": pre,
            "np": 1 if comm is None else comm.size,
            "ndof": S.ndof, "iterations": info.iterations, "setup_s": S.factor_seconds,
            "solve_s": info.seconds, "wall_s": wall, "ranks": ranks}  # fmt: skip


def bddc(maxh: float, beta: float, tol: float, maxiter: int = 1000) -> dict:
    """NGSolve's element-level BDDC for the velocity block, serially, in MinRes on the same saddle
    system (pressure block factored): the option measured against Schwarz. With NGSolve's
    default wirebasket (vertex and edge dofs) every P2 dof is a coarse dof (BDDC is the exact
    inverse, a direct solve again); here the edge dofs are made interface dofs, so the coarse
    space is the vertex (P1) part."""
    from ngsolve import COUPLING_TYPE, BilinearForm, InnerProduct, IntRange, Preconditioner, div, dx
    from ngsolve.krylovspace import MinResSolver

    from fiberflow.fem.material import ElementLaw, model_object
    from fiberflow.fem.mesh import cylinder_mesh
    from fiberflow.fem.nonlinear import NonlinearIteration
    from fiberflow.fem.squeeze import paper_A0, squeeze_flow
    from fiberflow.fem.stokes import BLOCK_BONUS_ORDER

    cm = cylinder_mesh(maxh=maxh)
    law = ElementLaw(model_object("tensorial", None, beta), "IBOF")
    fe = squeeze_flow(cm, law, bc="noslip", update=lambda A, L, ds: A,
                      nonlinear=NonlinearIteration(), eta_ref=1e5, friction=1e-6, graddiv=100.0,
                      solver="iterative", tol=tol)  # fmt: skip
    S, V = fe.S, fe.S.V
    S.set_viscosity(law.secant(np.broadcast_to(paper_A0(), (fe.ne, 3, 3)).copy(), None))
    S.set_drive_velocity(1.0)
    r = S.residual()
    n1, nv = V.ndof // 3, S.mesh.nv
    for c in range(3):  # vertex dofs first in each component: the edge dofs become interface
        V.SetCouplingType(IntRange(c * n1 + nv, (c + 1) * n1), COUPLING_TYPE.INTERFACE_DOF)
    uu, vv = V.TnT()
    a_v = BilinearForm(V, symmetric=True)
    a_v += (InnerProduct(S._viscosity_cf() * S.strain(uu), S.strain(vv))
            + S.gamma * div(uu) * div(vv)).Compile() * dx(bonus_intorder=BLOCK_BONUS_ORDER)
    pre = Preconditioner(a_v, "bddc")
    t0 = time.perf_counter()
    a_v.Assemble()
    S.m_p.Assemble()
    S.a_v.Assemble()
    S.b.Assemble()
    E0, E1 = S.X.Embedding(0), S.X.Embedding(1)
    P = E0 @ pre.mat @ E0.T + E1 @ S.m_p.mat.Inverse(inverse="sparsecholesky") @ E1.T
    setup = time.perf_counter() - t0
    ksp = MinResSolver(S._operator(), P, tol=tol, maxiter=maxiter)
    t1 = time.perf_counter()
    ksp.Solve(r)
    return {"maxh": maxh, "beta": beta, "pre": "bddc (vertex)", "np": 1, "ndof": S.ndof,
            "iterations": int(ksp.iterations), "setup_s": setup,
            "solve_s": time.perf_counter() - t1, "wall_s": 0.0,
            "ranks": [{"rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
                       "ne": fe.ne}]}  # fmt: skip


#: Cost model of a cluster step (``--table model``), from this machine's measurements (README,
#: "Distributed preconditioner"): MinRes iterations ``ITS_A * pieces ** ITS_B`` (fit of the
#: strong-scaling table, 2-6 pieces, beta 99, tol 1e-10); local work ``WORK_S_PER_DOF`` seconds
#: per DOF and iteration (serial iterative solve, 12,654 DOFs: 25 iterations in 0.96 s); the
#: local PARDISO factor ``FACTOR_S`` seconds at ``FACTOR_DOFS`` (README: 11.6 s at 280k free
#: DOFs), growing as ``n ** 1.5`` (3D nested dissection); ``OVERLAP`` the factor's DOFs over the
#: piece's (1.3 to 1.5 measured); RSS ``BASE_MIB`` per rank plus ``KIB_PER_DOF`` per local DOF
#: (strong-scaling table: 9.6-9.8 KiB). Network: ``LATENCY_S`` per message, ``BANDWIDTH_B_S``.
ITS_A, ITS_B = 43.7, 0.58
WORK_S_PER_DOF = 3.0e-6
FACTOR_S, FACTOR_DOFS = 11.6, 280e3
OVERLAP = 1.4
BASE_MIB, KIB_PER_DOF = 200.0, 10.0
LATENCY_S, BANDWIDTH_B_S = 5e-6, 10e9
CORES_PER_NODE, GIB_PER_NODE = 32, 128


def model_step(ndof: float, pieces: int, solves: int = 1) -> tuple[float, float, float]:
    """Estimated (seconds per step, MiB per rank, KiB sent per rank and iteration) of ``solves``
    linear solves (1 per step for the tensorial law) of ``ndof`` DOFs on ``pieces`` ranks."""
    n = OVERLAP * ndof / pieces
    its = ITS_A * pieces**ITS_B
    kib = 0.071 * n ** (2.0 / 3.0)  # measured 32-43 KiB per application at 4.4k-9.6k DOFs
    comm = 4 * 6 * LATENCY_S + 1024 * kib / BANDWIDTH_B_S + 3 * LATENCY_S * np.log2(pieces + 1)
    t = solves * (FACTOR_S * (n / FACTOR_DOFS) ** 1.5 + its * (WORK_S_PER_DOF * n + comm))
    return t, BASE_MIB + KIB_PER_DOF * n / 1024.0, kib


def model_table(target_s: float = 60.0) -> None:
    """For each mesh size, the fewest ranks (and nodes) whose modelled step takes ``target_s``."""
    print(f"\nCost model: fewest ranks for a {target_s:.0f} s step (one solve per step)")
    print("| DOFs | ranks | nodes (32 cores, 128 GiB) | its | step s | MiB/rank | KiB/rank/it |")
    print("|---|---|---|---|---|---|---|")
    for ndof in (0.37e6, 1e6, 3e6, 10e6, 30e6):
        for p in (2 ** k for k in range(1, 16)):
            t, mib, kib = model_step(ndof, p)
            if t <= target_s and mib * min(p, CORES_PER_NODE) <= 1024 * GIB_PER_NODE:
                nodes = -(-(p + 1) // CORES_PER_NODE)
                print(f"| {ndof:.2g} | {p} | {nodes} | {ITS_A * p ** ITS_B:.0f} | {t:.0f} | "
                      f"{mib:.0f} | {kib:.0f} |")
                break


def launch(n: int, maxh: float, beta: float, pre: str, tol: float, bc: str = "noslip") -> dict:
    """One configuration in a fresh process (``n = 1``: serial, else ``mpirun -np n``)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")  # fmt: skip
    src = str(Path(__file__).resolve().parents[1] / "src")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
    for k in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE"):
        env.pop(k, None)
    args = [sys.executable, __file__, "--one", str(maxh), str(beta), pre, str(tol), bc]
    if pre == "bddc":
        args[2] = "--bddc"
    if n > 1:
        mpirun = Path(sys.executable).parent / "mpirun"
        args = [str(mpirun), "--oversubscribe", "-np", str(n), *args]
    proc = subprocess.run(args, env=env, capture_output=True, text=True, timeout=900)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"-np {n} maxh {maxh} beta {beta} {pre} failed: {tail}")
    return json.loads(lines[-1])


def _pieces(d: dict) -> list[dict]:
    return [r for r in d["ranks"] if r["ne"] > 0]


def row(d: dict, base: dict | None = None, label: str = "") -> str:
    """One table row: run, DOFs, iterations (ratio to the baseline), times, per-piece numbers."""
    p = _pieces(d)
    ratio = f" ({d['iterations'] / base['iterations']:.1f}x)" if base else ""
    its = f"{d['iterations']}{ratio}"
    fd = max((r.get("factor_dofs", 0) for r in p), default=0)
    nnz = max((r.get("factor_nnz", 0) for r in p), default=0)
    kb = max((r.get("bytes_per_apply", 0.0) for r in p), default=0.0) / 1024
    rss = max(r["rss_MiB"] for r in d["ranks"])
    rss0 = d["ranks"][0]["rss_MiB"]
    return (f"| {d['np']} ({len(p)}) | {d['pre']}{label} | {d['ndof']} | {its} | "
            f"{d['setup_s']:.2f} | {d['solve_s']:.2f} | {fd} | {nnz / 1e6:.2f} | {kb:.1f} | "
            f"{rss0:.0f} / {rss:.0f} |")


HEAD = ("| -np (pieces) | preconditioner | DOFs | MinRes its | setup s | solve s | factor dofs "
        "(max/piece) | factor nnz 1e6 | KiB sent/apply (max) | RSS MiB rank 0 / max |\n"
        "|---|---|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--table", nargs="*", default=["beta", "strong", "weak", "model"])
    ap.add_argument("--ranks", nargs="*", type=int, default=list(RANKS))
    ap.add_argument("--betas", nargs="*", type=float, default=[0.0, 9.0, 99.0])
    ap.add_argument("--tol", type=float, default=1e-10)
    ap.add_argument("--json", default=None)
    ap.add_argument("--bc", default="noslip", help="plates of the beta table (noslip, slip)")
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument("--bddc", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.bddc:
        print(json.dumps(bddc(float(a.bddc[0]), float(a.bddc[1]), float(a.bddc[3]))), flush=True)
        return
    if a.one:
        res = one(float(a.one[0]), float(a.one[1]), a.one[2], float(a.one[3]), a.one[4])
        if res is not None:
            print(json.dumps(res), flush=True)
        return
    out: list[dict] = []
    if "model" in a.table:
        model_table()
    if "beta" in a.table:
        print(f"\nMinRes iterations against pieces and beta (maxh {BETA_MAXH}, {a.bc}, tol "
              f"{a.tol}); baseline: serial, velocity block factored whole")  # fmt: skip
        print(HEAD)
        for beta in a.betas:
            base = launch(1, BETA_MAXH, beta, "factor", a.tol, a.bc)
            print(row(base, label=f", beta = {beta:g}"), flush=True)
            out.append(base)
            if "bddc" in a.table:
                d = launch(1, BETA_MAXH, beta, "bddc", a.tol)
                print(row(d, base), flush=True)
                out.append(d)
            for n in a.ranks:
                d = launch(n, BETA_MAXH, beta, "schwarz", a.tol, a.bc)
                print(row(d, base), flush=True)
                out.append(d)
    if "strong" in a.table:
        print(f"\nStrong scaling (maxh {STRONG_MAXH}, beta 99); baseline: serial and "
              "masterinverse on the same rank count")  # fmt: skip
        print(HEAD)
        base = launch(1, STRONG_MAXH, 99.0, "factor", a.tol)
        print(row(base), flush=True)
        out.append(base)
        for n in a.ranks:
            for pre in ("factor", "schwarz"):
                d = launch(n, STRONG_MAXH, 99.0, pre, a.tol)
                print(row(d, base), flush=True)
                out.append(d)
    if "weak" in a.table:
        print("\nWeak scaling (about 3,300 DOFs per piece, beta 99); baseline: serial")
        print(HEAD)
        for n, maxh in WEAK:
            base = launch(1, maxh, 99.0, "factor", a.tol)
            d = launch(n, maxh, 99.0, "schwarz", a.tol)
            print(row(base), flush=True)
            print(row(d, base), flush=True)
            out += [base, d]
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
