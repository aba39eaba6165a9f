"""The four finite-element runs of the paper's Section 4.2 (Figs. 4-6) at the default meshes.

Two models (IISO, fully tensorial; ``R_s = 100``, ``eta = 1e5`` Pa s), two plate conditions
(lubricated to 50 % compression, non-lubricated to 14 %), the rotated ``A0`` of the paper,
Folgar-Tucker ``xi = 1``, ``C_I = 0.01``, IBOF. Usage::

    python benchmarks/paper_fem.py --out runs/paper          # all four, results in runs/paper/*
    python benchmarks/paper_fem.py --only iiso/noslip --maxh 2
    python benchmarks/paper_fem.py --only iiso/noslip --baseline anderson   # against Picard
    python benchmarks/paper_fem.py --baseline previous     # against the solver before PARDISO

``--baseline B`` runs each case a second time and prints both with the ratios of time and
solves and the difference of the final force: ``B`` a nonlinear method (``nonlinear=B``, e.g.
the Anderson-accelerated Picard iteration), ``umfpack`` (the direct solve with UMFPACK instead
of MKL PARDISO) or ``previous`` (UMFPACK, the Mandel form also for an isotropic viscosity and
the cold-step switch of before: the engine as it was before issue 15). Times are wall clock and
CPU (all threads of the process: MKL runs two) per run; on a shared machine compare the CPU.

Each run writes ``results.json``, ``checkpoint.npz`` and a VTU series (``vtk/squeeze.pvd``) into
its own folder; ``summary.json`` collects the final numbers and run times.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.fem import stokes
from fiberflow.fem.output import atomic_write_json
from fiberflow.fem.squeeze import FEResult, paper_A0, simulate

__all__ = ["PAPER_CASES", "paper_runs"]

#: (model, bc) -> keyword arguments of :func:`fiberflow.fem.squeeze.simulate`.
PAPER_CASES: dict[tuple[str, str], dict[str, Any]] = {
    ("tensorial", "slip"): {"compression": 0.5},
    ("iiso", "slip"): {"compression": 0.5},
    ("tensorial", "noslip"): {"compression": 0.14},
    ("iiso", "noslip"): {"compression": 0.14},
}


#: The engine's settings before issue 15 (``--baseline previous``): module constants.
PREVIOUS: dict[tuple[Any, str], Any] = {
    (stokes, "ISO_TOL"): -1.0,  # nothing counts as isotropic: the Mandel forms always
}


@contextlib.contextmanager
def _patched(values: dict[tuple[Any, str], Any]) -> Iterator[None]:
    saved = {key: getattr(*key) for key in values}
    try:
        for (mod, name), v in values.items():
            setattr(mod, name, v)
        yield
    finally:
        for (mod, name), v in saved.items():
            setattr(mod, name, v)


def _summary(r: FEResult, seconds: float, cpu: float) -> dict[str, Any]:
    return {
        "seconds": seconds,
        "cpu_seconds": cpu,
        "ndof": r.info.get("ndof"),
        "steps": len(r.compression) - 1,
        "solves": int(np.sum(r.iterations)),
        "solves_per_step": float(np.sum(r.iterations)) / max(len(r.compression) - 1, 1),
        "compression": float(r.compression[-1]),
        "semi_axes_mid": r.semi_axes[-1],
        "axis_ratio": float(r.axis_ratio[-1]),
        "angle_mid_deg": float(np.degrees(r.angle[-1])),
        "force_N_final": float(r.force[-1]),
        "force_N_at_1pct": float(np.interp(0.01, r.compression, r.force)),
        "volume_error": r.volume_error,
        "A_mean_final": r.A[-1],
    }


def paper_runs(
    out: str | Path | None = "runs/paper",
    *,
    only: list[str] | None = None,
    progress: bool = True,
    **overrides: Any,
) -> dict[str, Any]:
    """Run the cases of :data:`PAPER_CASES` (``only``: names like ``"iiso/noslip"``)."""
    summary: dict[str, Any] = {}
    for (model, bc), kw in PAPER_CASES.items():
        name = f"{model}/{bc}"
        if only and name not in only:
            continue
        folder = None if out is None else Path(out) / f"{model}_{bc}"
        t0, c0 = time.perf_counter(), time.process_time()
        r = simulate(paper_A0(), model, beta=99.0, bc=bc, out=folder, progress=progress,
                     **{**kw, **overrides})  # fmt: skip
        summary[name] = _summary(r, time.perf_counter() - t0, time.process_time() - c0)
        if out is not None:
            atomic_write_json(Path(out) / "summary.json", summary)
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/paper")
    p.add_argument("--only", nargs="*", default=None, help="e.g. iiso/noslip tensorial/slip")
    p.add_argument("--maxh", type=float, default=None)
    p.add_argument("--n-steps", type=int, default=None)
    p.add_argument("--solver", default="auto")
    p.add_argument("--nl-tol", type=float, default=None)
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--baseline", default=None,
                   help="also run with this nonlinear method (e.g. anderson), with umfpack, or "
                        "as before issue 15 (previous), and compare")
    a = p.parse_args(argv)
    over: dict[str, Any] = {"solver": a.solver}
    if a.maxh is not None:
        over["maxh"] = a.maxh
    if a.n_steps is not None:
        over["n_steps"] = a.n_steps
    if a.nl_tol is not None:
        over["nl_tol"] = a.nl_tol
    s = paper_runs(a.out, only=a.only, progress=not a.no_progress, **over)
    _print(s, "")
    if a.baseline is not None:
        out = None if a.out is None else f"{a.out}_{a.baseline}"
        if a.baseline in ("umfpack", "previous"):
            kw, patch = {"direct": "umfpack"}, PREVIOUS if a.baseline == "previous" else {}
        else:
            kw, patch = {"nonlinear": a.baseline}, {}
        with _patched(patch):
            b = paper_runs(out, only=a.only, progress=not a.no_progress, **{**over, **kw})
        _print(b, f" [{a.baseline}]")
        for name, v in s.items():
            w = b[name]
            print(f"{name:18s} time {w['seconds'] / v['seconds']:.2f}x  CPU "
                  f"{w['cpu_seconds'] / v['cpu_seconds']:.2f}x  solves "
                  f"{w['solves'] / v['solves']:.2f}x  fewer than {a.baseline}; F_end differs "
                  f"{abs(v['force_N_final'] / w['force_N_final'] - 1):.1e}, axis ratio "
                  f"{abs(v['axis_ratio'] / w['axis_ratio'] - 1):.1e}")  # fmt: skip
        print(f"total time {_total(b, 'seconds') / _total(s, 'seconds'):.2f}x  CPU "
              f"{_total(b, 'cpu_seconds') / _total(s, 'cpu_seconds'):.2f}x  fewer than "
              f"{a.baseline}")  # fmt: skip


def _total(s: dict[str, Any], key: str) -> float:
    return sum(v[key] for v in s.values())


def _print(s: dict[str, Any], tag: str) -> None:
    for name, v in s.items():
        print(f"{name + tag:18s} {v['seconds']:8.1f} s  CPU {v['cpu_seconds']:7.1f} s  ndof "
              f"{v['ndof']:7d}  solves {v['solves']:4d} ({v['solves_per_step']:.2f}/step)  "
              f"ratio {v['axis_ratio']:.4f}  F_end {v['force_N_final']:.4g} N  "
              f"vol.err {v['volume_error']:.1e}")  # fmt: skip
    print(f"total{tag} {_total(s, 'seconds'):.1f} s  CPU {_total(s, 'cpu_seconds'):.1f} s")


if __name__ == "__main__":
    main()
