"""Run the coarse squeeze cases of ``tests/test_fem_parallel.py`` and write their histories as JSON.

Usage: ``[mpirun -np N] python tests/mpi_squeeze_case.py OUT.json [FOLDER]``. Serially and under
MPI the same code runs; rank 0 writes ``OUT.json``. With ``FOLDER`` the first case writes its
files there and is then resumed from its (complete) checkpoint.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from fiberflow.fem import paper_A0, simulate
from fiberflow.fem.parallel import is_root, world

#: Coarse cases: the direct solver on no-slip (Newton-free, linear) and the iterative solver on a
#: nonlinear law (Picard + Anderson: exercises the parallel reductions of the nonlinear loop).
CASES = {
    "noslip_tensorial_direct": {"model": "tensorial", "bc": "noslip", "maxh": 15.0, "layers": 2,
                                "n_steps": 3, "compression": 0.03, "solver": "direct"},
    "slip_iiso_iterative": {"model": "iiso", "bc": "slip", "maxh": 15.0, "n_steps": 2,
                            "compression": 0.04, "solver": "iterative"},
}  # fmt: skip
KEYS = ("force", "semi_axes", "semi_axes_top", "angle", "volume", "A", "A_min", "A_max",
        "iterations")  # fmt: skip


def run(name: str, out: str | None = None, resume: bool = False) -> dict:
    """The history of case ``name`` as JSON-ready lists, plus its wall time (s)."""
    kw = dict(CASES[name])
    t0 = time.perf_counter()
    r = simulate(paper_A0(), kw.pop("model"), beta=99.0, progress=False, out=out, resume=resume,
                 **kw)  # fmt: skip
    d = {k: np.nan_to_num(np.asarray(getattr(r, k), dtype=float), nan=-9.0).tolist() for k in KEYS}
    d["wall"] = time.perf_counter() - t0
    d["ne"], d["ndof"] = r.info["meta"]["ne"], r.info["meta"]["ndof"]
    d["resumed_at_step"] = r.info.get("resumed_at_step")
    return d


def main(argv: list[str]) -> None:
    folder = argv[2] if len(argv) > 2 else None
    res = {name: run(name, folder if i == 0 else None) for i, name in enumerate(CASES)}
    if folder is not None:
        res["resumed"] = run(next(iter(CASES)), folder, resume=True)
    comm = world()
    res["ranks"] = 1 if comm is None else comm.size
    if is_root(comm):
        with open(argv[1], "w") as f:
            json.dump(res, f)


if __name__ == "__main__":
    main(sys.argv)
