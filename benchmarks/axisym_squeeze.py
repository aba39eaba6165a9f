"""Axisymmetric Lagrangian squeeze: the reference for the 3D no-slip force history (issue 13).

The paper's cylinder (R = 30 mm, h0 = 6 mm) with a Newtonian charge (eta = 1e5 Pa s, plate speed
1 mm/s) squeezed between no-slip plates to 14 % in 14 intervals
(:func:`fiberflow.verify.axisym_squeeze.axisymmetric_squeeze`):

1. without plate contact (the 3D engine's model) on meshes graded toward the rim corner
   (``maxh = h0/16, h0/32, h0/64``, grading 3) with 4 and 8 midpoint steps per interval: the
   force at 0 / 7 / 10 / 12 / 14 %, the midplane radius at 14 %, the first compression at which
   the rolling free surface passed through the plate, and the GCI estimate of the force from the
   three meshes at 8 steps per interval (:func:`fiberflow.verify.estimate_convergence`);
2. with sticking contact (``contact=True``) on the same meshes: how much the missing plate
   contact changes the force;
3. with ``--families DIR`` (the output of ``benchmarks/mesh_families.py --model newtonian``): the
   3D force of every family level against the estimate of 1, or, for runs with
   ``--plate-contact``, against the finest run of 2.

``--grading 1`` (uniform) or 2: meshes that tangle later (``AxisymmetricSqueeze.valid``).
``--tensorial``: the same with the paper's tensorial charge (R_s = 100, Folgar-Tucker with
``Ci = 0.01``, IBOF) started planar isotropic (``A0 = diag(1/2, 1/2, 0)``), which keeps the
squeeze axisymmetric (:class:`fiberflow.verify.axisym_squeeze.AxisymmetricFibers`); its 3D
families come from ``benchmarks/mesh_families.py --planar-isotropic``.

``PYTHONPATH=src OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/axisym_squeeze.py
[--families runs/newt]`` (about 40 min on one core; ``--quick`` drops the finest mesh,
``--divisions 16 32 64 128`` adds one).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.verify import estimate_convergence
from fiberflow.verify.axisym_squeeze import AxisymmetricFibers, axisymmetric_squeeze

R, H0, ETA, V, C, N = 30.0, 6.0, 1.0e5, 1.0, 0.14, 14
REPORTED = (0, 7, 10, 12, 14)  # output states (= % compression)


def sweep(divisions: tuple[int, ...], contact: bool, fibers: AxisymmetricFibers | None = None,
          grading: float = 3.0) -> list:  # fmt: skip
    runs = []
    for n in divisions:
        for sub in (4, 8):
            t = time.perf_counter()
            r = axisymmetric_squeeze(R, H0, ETA, V, C, N, maxh=H0 / n, grading=grading,
                                     substeps=sub, contact=contact, fibers=fibers)  # fmt: skip
            crossed = np.nonzero(r.fold_gap < 0)[0]
            first = f"{r.compression[crossed[0]]:.2f}" if len(crossed) else "-"
            tangled = "-" if r.valid.all() else f"{r.compression[np.argmin(r.valid)]:.2f}"
            print(f"  h0/{n:<3d} {sub} steps  ndof {r.ndof:6d}  F "
                  + " ".join(f"{r.force[k]:8.2f}" for k in REPORTED)
                  + f"  r_mid {r.radius_mid[-1]:.4f}  contact r {r.contact_radius[-1]:.3f}"
                  f"  crossed at {first}  tangled at {tangled}"
                  f"  volume {r.volume[-1] / r.volume[0] - 1:+.1e}"
                  f"  ({time.perf_counter() - t:.0f} s)", flush=True)  # fmt: skip
            runs.append((n, sub, r))
    return runs


def estimate(runs: list) -> dict[int, tuple[float, float, float, bool]]:
    """GCI estimate (value, error, order, valid) of the force per reported state, finest steps;
    not valid where one of the meshes has tangled (``AxisymmetricSqueeze.valid``)."""
    fine = [(n, r) for n, sub, r in runs if sub == 8][::-1]  # finest first
    h = [H0 / n for n, _ in fine]
    out = {}
    for k in REPORTED:
        e = estimate_convergence(h, [r.force[k] for _, r in fine])
        valid = all(r.valid[k] for _, r in fine)
        out[k] = (float(e.estimate), float(e.error), float(e.order), valid)
        tangled = "" if valid else ", TANGLED (not valid)"
        print(f"  {k:2d} %: {e.estimate:.2f} +- {e.error:.2g} N (order {e.order:.2f}"
              f"{'' if e.converged else ', flagged'}{tangled}); steps 4 -> 8 on the finest mesh: "
              f"{fine[0][1].force[k] - [r for n, s, r in runs if s == 4][-1].force[k]:+.2f} N")
    return out


def families(folder: Path, ref: dict[int, tuple[float, float, float, bool]],
             finest: dict[str, Any]) -> None:  # fmt: skip
    """Each 3D run's force against the 2D estimate without contact, or, for a run with
    ``plate_contact``, against the finest 2D run with contact ``finest["stuck"]``; its mean
    semi-axis at the end against the finest 2D run's midplane radius (the 3D outline is the
    midplane section's). A ``*`` marks a state where the 2D reference has tangled."""
    for fam in sorted(p for p in folder.iterdir() if p.is_dir()):
        for run in sorted(fam.glob("mesh_*/results.json")):
            d = json.loads(run.read_text())
            F = d["force_full_speed"]
            if len(F) <= max(REPORTED):
                continue
            contact = "contact_force" in d
            stuck = finest["stuck"]
            base = [stuck.force[k] if contact else ref[k][0] for k in REPORTED]
            ok = [stuck.valid[k] if contact else ref[k][3] for k in REPORTED]
            dev = " ".join(f"{F[k] / b - 1:+.2%}{'' if v else '*'}"
                           for k, b, v in zip(REPORTED, base, ok, strict=True))  # fmt: skip
            a, b = d["semi_axes"][-1]
            r_mid = finest["stuck" if contact else "free"].radius_mid[-1]
            print(f"  {fam.name:14s} {run.parent.name}  DOFs {d['info'].get('ndof', 0):7d}  "
                  f"against 2D{' with contact' if contact else ''}: {dev}; mean semi-axis at "
                  f"{max(REPORTED)} % {(a + b) / 2 / r_mid - 1:+.2%}, a/b {a / b:.5f}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--families", type=Path, nargs="+", default=[],
                   help="folders of benchmarks/mesh_families.py runs")
    p.add_argument("--quick", action="store_true", help="meshes h0/16 and h0/32 only")
    p.add_argument("--divisions", type=int, nargs="+", default=None,
                   help="the meshes h0/n (default 16 32 64; 128 takes 30-60 min more)")
    p.add_argument("--tensorial", action="store_true",
                   help="the tensorial charge started planar isotropic (module docstring)")
    p.add_argument("--grading", type=float, default=3.0,
                   help="the meshes' grading toward the rim corner (1: uniform; milder grading "
                   "tangles later)")  # fmt: skip
    a = p.parse_args()
    divisions = tuple(a.divisions or ((16, 32) if a.quick else (16, 32, 64)))
    fibers = AxisymmetricFibers() if a.tensorial else None
    print(f"R = {R} mm, h0 = {H0} mm, eta = {ETA:g} Pa s, V = {V} mm/s, no-slip, to {C:.0%}, "
          f"grading {a.grading:g}, "
          f"{'tensorial ' + repr(fibers) if fibers else 'Newtonian'}; force (N) at "
          f"{', '.join(f'{k} %' for k in REPORTED)}")
    print("1. without plate contact (the 3D engine's model)")
    free = sweep(divisions, contact=False, fibers=fibers, grading=a.grading)
    ref = estimate(free) if len(divisions) >= 3 else None
    print("2. with sticking plate contact")
    stuck = sweep(divisions, contact=True, fibers=fibers, grading=a.grading)
    finest = {c: runs[-1][2] for c, runs in (("free", free), ("stuck", stuck))}
    print("  contact over no contact, finest mesh: " + " ".join(
        f"{finest['stuck'].force[k] / finest['free'].force[k] - 1:+.2%}" for k in REPORTED))
    for folder in a.families if ref is not None else ():
        print(f"3. the 3D families in {folder} (force_full_speed) against the estimate of 1. "
              "(with contact: the finest run of 2.)")
        families(folder, ref, finest)


if __name__ == "__main__":
    main()
