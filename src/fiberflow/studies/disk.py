"""The constant-gap center-gated disk with isotropic inflow (paper Section 6, "Viscosity model
verification cases"; project issue #6), its case files and the ``fiberflow disk`` command.

The paper proposes this benchmark because the compression-molding-style disk of Section 5 is
inconclusive: its kernel anisotropy is set by the size of an imposed perturbation ``xi``
(eq. 25, Fig. 8: ratio ``(xi - 1)^2``), not by the constitutive model. Here the gate is a
material cylinder pushed outward isotropically (:mod:`fiberflow.fem.disk`), so any anisotropy of
the front comes from the viscosity model.

The study runs, with unidirectional fibers ``A0 = e1 e1`` (paper Fig. 7) and ``R_s = 100``:

* slip walls (plane strain), frozen orientation: Newtonian, tensorial, IISO (implicit; expected to
  fail, see below) and IISO with the explicitly lagged viscosity of the finite-volume codes;
* slip walls at ``beta = 5`` (``R_s = 6``), where plane-strain IISO is strongly elliptic: tensorial
  against IISO, both solved implicitly;
* slip walls with Folgar-Tucker reorientation (tensorial);
* no-slip walls (3D, coarse: 16 sectors, 4 layers): Newtonian, tensorial, IISO (exact Newton).

What it found (the numbers are in ``disk_summary.csv``; the claims check them): in plane strain
no model gives an elliptical front (the 90-degree symmetry of the module docstring of
:mod:`fiberflow.fem.disk`); tensorial and IISO both give a four-fold front that leads along and
across the fibers; plane-strain IISO loses strong ellipticity beyond ``beta ~ 9``, so at the paper's
``R_s = 100`` the implicit IISO problem has no converged solution; a two-fold (elliptical) front
needs reorientation (tensorial: longer across the fibers) or the three-dimensional flow of no-slip
walls, where both the tensorial and (at ``R_s = 100``, converged) the IISO front grow longer
along the fibers, IISO by about half as much. The no-slip IISO solve is mesh sensitive: on 16
sectors Picard converges in 11 to 29 solves per step and the exact Newton iteration of
:mod:`fiberflow.fem.nonlinear`, started from the extrapolated state, in 1 to 3 (12 to 13 for the
first state, from rest), to the same front (ratio along/across equal to 6 digits); on
24 sectors both stall after 0.75 mm of gate travel (Picard at a relative change of 2e-4 after 40
solves; Newton, 3 solves per step until then, still on that step after 7 wall minutes; the states
before agree with the coarse mesh to about 20 %), the symptom docs/theory.md section 5 predicts
for a law without strong ellipticity. At ``R_s = 6`` no-slip IISO is isotropic to 3e-4
while the tensorial front is 2.6e-3 longer along the fibers.

Case files (TOML) for ``fiberflow disk CASE.toml`` (:mod:`fiberflow.cli`): the ``disk`` format
of :mod:`fiberflow.case` (:data:`DISK_SCHEMA`), see ``examples/disk_*.toml``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.case import Case, file_schema, load_case, parse_case
from fiberflow.case import initial_orientation as initial_orientation
from fiberflow.case import schema_text as _schema_text
from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv, write_json

__all__ = ["DISK_SCHEMA", "case_kwargs", "load_disk_case", "parse_disk_case", "plot_fronts", "run",
           "schema_text"]  # fmt: skip

ETA = 1.0e5
BETA = 99.0
BETA_WELL_POSED = 5.0


# ------------------------------------------------------------------------------ case files
#: The keys of a disk case file (generated from :mod:`fiberflow.case`'s declarations).
DISK_SCHEMA = file_schema("disk")


def parse_disk_case(text: str, source: Path | None = None) -> Case:
    """Validate a disk case (TOML text): :func:`fiberflow.case.parse_case` with ``kind="disk"``.

    Raises :class:`fiberflow.case.CaseError` naming the offending key and value.
    """
    return parse_case(text, source, kind="disk")


def load_disk_case(path: str | Path) -> Case:
    """Read and validate a disk case file."""
    return load_case(path, kind="disk")


def case_kwargs(case: Case) -> dict[str, Any]:
    """Keyword arguments of :func:`fiberflow.fem.disk.simulate_disk` (:meth:`Case.disk_kwargs`)."""
    return case.disk_kwargs()


def schema_text() -> str:
    """Every section and key of a disk case with its default and what is allowed."""
    return _schema_text("disk")


def main(argv: list[str] | None = None) -> int:
    """Deprecated: ``fiberflow disk`` lives in :mod:`fiberflow.cli` (this forwards to it)."""
    import sys

    from fiberflow.cli import main as cli_main

    return cli_main(["disk", *(sys.argv[1:] if argv is None else argv)])


# ----------------------------------------------------------------------------------- study
def _sizes(lvl: str) -> dict[str, Any]:
    return {
        "tiny": dict(n_phi=16, n_steps=4, gate_travel=2.0, n_phi3=8, steps3=2, travel3=0.5),
        "quick": dict(n_phi=32, n_steps=12, gate_travel=3.0, n_phi3=16, steps3=4, travel3=1.0),
        "full": dict(n_phi=64, n_steps=24, gate_travel=3.0, n_phi3=16, steps3=8, travel3=1.0),
    }[lvl]


def _runs(lvl: str) -> dict[str, dict[str, Any]]:
    """The cases of the study: label -> simulate_disk keyword arguments."""
    z = _sizes(lvl)
    s2 = dict(walls="slip", n_phi=z["n_phi"], n_steps=z["n_steps"], gate_travel=z["gate_travel"],
              orientation_model="none", eta=ETA, beta=BETA, vtk=False)  # fmt: skip
    s3 = dict(walls="noslip", n_phi=z["n_phi3"], n_steps=z["steps3"], gate_travel=z["travel3"],
              layers=4, orientation_model="none", eta=ETA, beta=BETA, vtk=False)  # fmt: skip
    runs = {
        "slip/newtonian": dict(s2, model="newtonian"),
        "slip/tensorial": dict(s2, model="tensorial"),
        "slip/iiso": dict(s2, model="iiso", max_nonlinear=15, picard_steps=15),
        "slip/iiso-explicit": dict(s2, model="iiso", coupling="explicit"),
        "slip-beta5/tensorial": dict(s2, model="tensorial", beta=BETA_WELL_POSED),
        "slip-beta5/iiso": dict(s2, model="iiso", beta=BETA_WELL_POSED, nl_tol=1e-5),
        "slip-FT/tensorial": dict(s2, model="tensorial", orientation_model="folgar_tucker"),
        "noslip/newtonian": dict(s3, model="newtonian"),
        "noslip/tensorial": dict(s3, model="tensorial"),
        "noslip/iiso": dict(s3, model="iiso", max_nonlinear=40, nl_tol=1e-5),  # exact Newton
        "noslip/iiso-explicit": dict(s3, model="iiso", coupling="explicit"),
    }
    runs["slip/newtonian"]["vtk"] = True
    return runs


def _run_one(label: str, kw: dict[str, Any], out: Path) -> tuple[Any, str | None, Any]:
    """``(result, None, None)`` or ``(None, error message, partial result or None)``."""
    from fiberflow.fem.disk import SimulationError, simulate_disk

    try:
        return simulate_disk(**kw, out=out / label.replace("/", "_"), overwrite=True), None, None
    except SimulationError as exc:
        return None, str(exc), getattr(exc, "partial", None)


def iiso_ellipticity(beta: float, n: int = 721) -> float:
    """Smallest eigenvalue / (2 eta) of the symmetric part of the IISO tangent on plane traceless
    rates, fibers along ``e1`` (negative: no strong ellipticity in plane strain, where every
    traceless rate is a rank-one isochoric one)."""
    from fiberflow.tensors import to_mandel4
    from fiberflow.viscosity import IISO

    th = np.linspace(0.0, np.pi, n)
    D = np.zeros((n, 3, 3))
    D[:, 0, 0], D[:, 1, 1] = np.cos(th), -np.cos(th)
    D[:, 0, 1] = D[:, 1, 0] = np.sin(th)
    AA = np.zeros((n, 3, 3, 3, 3))
    AA[:, 0, 0, 0, 0] = 1.0
    T = to_mandel4(IISO(1.0, beta).tangent(D, AA))[:, [0, 1, 5]][:, :, [0, 1, 5]]
    B = np.array([[1 / math.sqrt(2), 0.0], [-1 / math.sqrt(2), 0.0], [0.0, 1.0]])
    K = np.einsum("ai,nab,bj->nij", B, T, B)
    return float(np.linalg.eigvalsh(0.5 * (K + np.swapaxes(K, 1, 2)))[:, 0].min() / 2.0)


def run(out: Path, quick: bool) -> StudyResult:
    """Run the cases of :func:`_runs`, write the summary, figure and claims."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lvl = level(quick)
    results, errors, partial = {}, {}, {}
    for label, kw in _runs(lvl).items():
        res, err, part = _run_one(label, kw, out)
        if res is not None:
            results[label] = res
        else:
            errors[label] = err
            if part is not None and len(part.hist["travel"]):
                partial[label] = part
    data = [_summary(results, errors, partial, out),
            write_json(out / "disk_errors.json", errors)]  # fmt: skip
    figs = _figure(results, out)
    notes = [f"{k}: did not run to the end: {v}" for k, v in errors.items()]
    return StudyResult(data=data, figures=figs, claims=_claims(results, errors), notes=notes)


_COLS = ("ratio_along_across", "ellipse_axis_ratio", "ellipse_angle", "ratio_diagonal", "c2",
         "c4", "r_mean", "gate_pressure", "gate_force", "travel", "max_stretch")  # fmt: skip


def _summary(results: dict, errors: dict, partial: dict, out: Path) -> Path:
    """One row per case (a failed case: its last state before the failure, or NaN)."""
    rows = []
    for label, r in results.items():
        f = r.final
        rows.append([label] + [f[c] for c in _COLS] + [r.volume_error, ""])
    for label, e in errors.items():
        p = partial.get(label)
        vals = [p.final[c] for c in _COLS] + [p.volume_error] if p else [float("nan")] * (
            len(_COLS) + 1)  # fmt: skip
        rows.append([label] + vals + [e[:200]])
    return write_csv(out / "disk_summary.csv", ["case", *_COLS, "volume_error", "error"], rows)


# ---------------------------------------------------------------------------------- figure
_STYLE = {"newtonian": ("k", "-"), "tensorial": ("C3", "-"), "iiso": ("C0", "--"),
          "iiso-explicit": ("C0", ":")}  # fmt: skip


def plot_fronts(results: dict, stem: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    for label, r in results.items():
        xy = r.front[-1]
        ax.plot(np.r_[xy[:, 0], xy[:1, 0]], np.r_[xy[:, 1], xy[:1, 1]], label=label)
    xy0 = next(iter(results.values())).front[0]
    ax.plot(np.r_[xy0[:, 0], xy0[:1, 0]], np.r_[xy0[:, 1], xy0[:1, 1]], color="0.6", lw=0.8,
            label="initial front")  # fmt: skip
    ax.set(xlabel="x1 (mm)", ylabel="x2 (mm)", aspect="equal", title="flow front (mid-gap)")
    ax.legend(fontsize=7)
    return save_figure(fig, stem)


def _noslip_panel(ax: Any, results: dict) -> None:
    """Front radius over angle at mid-gap, no-slip walls (the only two-fold case)."""
    for label, r in results.items():
        group, model = label.split("/")
        if group != "noslip":
            continue
        col, ls = _STYLE[model]
        xy = r.front[-1]
        th = np.arctan2(xy[:, 1], xy[:, 0])
        o = np.argsort(th)
        rr = np.hypot(xy[:, 0], xy[:, 1]) / r.final["r_mean"]
        f = r.final
        ax.plot(np.degrees(th[o]), rr[o], color=col, ls=ls, marker=".",
                label=f"{model}: r(0)/r(90) = {f['ratio_along_across']:.4f}")  # fmt: skip
    ax.set(xlabel="angle from the fibers phi (deg)", ylabel="r_front / mean r_front (-)",
           title="(c) no-slip walls (3D), mid-gap front")  # fmt: skip
    ax.legend(fontsize=7)


def _figure(results: dict, out: Path) -> list[Path]:
    from fiberflow.analytic import cgd

    plt = pyplot()
    fig, axs = plt.subplots(1, 4, figsize=(18.5, 4.3))
    for label, r in results.items():
        group, model = label.split("/")
        if group != "slip" and label not in ("slip-beta5/iiso", "slip-beta5/tensorial"):
            continue
        col, ls = _STYLE[model]
        ls = "-." if group == "slip-beta5" else ls
        xy = r.front[-1]
        beta = r.info["meta"]["beta"]
        name = model if beta is None else f"{model} (beta={beta:g})"
        axs[0].plot(np.r_[xy[:, 0], xy[:1, 0]], np.r_[xy[:, 1], xy[:1, 1]], color=col, ls=ls,
                    label=name)  # fmt: skip
        th = np.arctan2(xy[:, 1], xy[:, 0])
        o = np.argsort(th)
        rr = np.hypot(xy[:, 0], xy[:, 1])
        axs[1].plot(np.degrees(th[o]), rr[o] / r.final["r_mean"], color=col, ls=ls, label=name)
    axs[0].set(xlabel="x1 (mm)", ylabel="x2 (mm)", aspect="equal",
               title="(a) fronts, slip walls, fibers along x1")  # fmt: skip
    axs[0].legend(fontsize=7)
    axs[1].set(xlabel="angle from the fibers phi (deg)", ylabel="r_front / mean r_front (-)",
               title="(b) front radius over angle")  # fmt: skip
    _noslip_panel(axs[2], results)
    d = cgd.fig8_data()
    axs[3].semilogy(d["xi"], np.maximum(d["ratio"], 1e-6), color="k")
    axs[3].axvline(0.0, color="C2", lw=2, label="isotropic inflow (xi = 0): ratio 1")
    axs[3].axvline(0.3, color="C1", ls=":", label="Favaloro et al.'s xi = 0.3")
    axs[3].axhline(1.0, color="0.5", lw=0.8)
    axs[3].set(xlabel="perturbation xi (-)", ylabel="kernel(phi=0) / kernel(phi=pi/2) (-)",
               title="(d) perturbed CGD (paper eq. 25, Fig. 8b)")  # fmt: skip
    axs[3].legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, out / "disk_fronts")


# ---------------------------------------------------------------------------------- claims
SYM_TOL = 5e-3  # two-fold measures that count as "none" (>= 10x the measured symmetry error)


def _claims(res: dict, errors: dict) -> list[Claim]:
    claims = []
    n = res.get("slip/newtonian")
    if n is not None:
        dev = max(abs(n.final["ratio_along_across"] - 1), abs(n.final["ellipse_axis_ratio"] - 1))
        claims.append(Claim(
            "disk-newtonian-circular", "Sec. 6 (verification cases)",
            "The Newtonian front stays circular (isotropic inflow, symmetric polar mesh)",
            {"ratio_along_across": n.final["ratio_along_across"],
             "ellipse_axis_ratio": n.final["ellipse_axis_ratio"], "c4": n.final["c4"]},
            "|ratio - 1| <= 1e-6", dev <= 1e-6))  # fmt: skip
    planar = [k for k in ("slip/tensorial", "slip/iiso-explicit", "slip-beta5/tensorial",
                          "slip-beta5/iiso") if k in res]  # fmt: skip
    if planar:
        nums = {f"{k} {q}": res[k].final[q] for k in planar
                for q in ("ratio_along_across", "ellipse_axis_ratio")}  # fmt: skip
        ok = all(abs(v - 1.0) <= SYM_TOL for v in nums.values())
        claims.append(Claim(
            "disk-planestrain-no-ellipse", "Sec. 6; fiberflow.fem.disk (90-degree symmetry)",
            "With slip walls and frozen fibers no model makes the front elliptical: ratio "
            "along/across the fibers and ellipse axis ratio stay 1", nums,
            f"|value - 1| <= {SYM_TOL}", ok))  # fmt: skip
    four = [k for k in ("slip/tensorial", "slip-beta5/tensorial", "slip-beta5/iiso",
                        "slip/iiso-explicit") if k in res]  # fmt: skip
    if four:
        nums = {f"{k} r(45)/r(0)": res[k].final["ratio_diagonal"] for k in four}
        claims.append(Claim(
            "disk-fourfold", "Sec. 6",
            "Tensorial and IISO fronts are four-fold: longer along and across the fibers than "
            "on the diagonals", nums, "r(45 deg)/r(0) < 0.97 for each",
            all(v < 0.97 for v in nums.values())))  # fmt: skip
    t5, i5 = res.get("slip-beta5/tensorial"), res.get("slip-beta5/iiso")
    if t5 is not None and i5 is not None:
        c4t, c4i = t5.final["c4"], i5.final["c4"]
        claims.append(Claim(
            "disk-iiso-weaker", "Sec. 6, Discussion ('less pronounced than in the fully "
            "tensorial case')", "At beta = 5, the IISO four-fold anisotropy is weaker than the "
            "tensorial one", {"c4 tensorial": c4t, "c4 iiso": c4i}, "0 < c4_iiso < c4_tensorial",
            0 < c4i < c4t))  # fmt: skip
    lam = iiso_ellipticity(BETA)
    claims.append(Claim(
        "disk-iiso-ill-posed", "docs/theory.md section 5 (Legendre-Hadamard); Sec. 6",
        "At R_s = 100 plane-strain IISO is not strongly elliptic, and the implicit IISO disk "
        "does not converge", {"min eig sym tangent / 2 eta (beta=99)": lam,
                              "min eig (beta=5)": iiso_ellipticity(BETA_WELL_POSED),
                              "slip/iiso failed": "slip/iiso" in errors},
        "eigenvalue < 0 at beta=99, > 0 at beta=5, and the run failed",
        lam < 0 < iiso_ellipticity(BETA_WELL_POSED) and "slip/iiso" in errors))  # fmt: skip
    ft = res.get("slip-FT/tensorial")
    if ft is not None:
        e = ft.final["ellipse_axis_ratio"]
        claims.append(Claim(
            "disk-reorientation-ellipse", "Sec. 6",
            "With Folgar-Tucker reorientation the tensorial front becomes two-fold (elliptical)",
            {"ellipse_axis_ratio": e, "ellipse_angle (rad)": ft.final["ellipse_angle"],
             "c2": ft.final["c2"]}, f"axis ratio - 1 > {SYM_TOL}", e - 1 > SYM_TOL))  # fmt: skip
    claims += _noslip_claims(res)
    return claims


def _noslip_claims(res: dict) -> list[Claim]:
    n = res.get("noslip/newtonian")
    if n is None:
        return []
    err = max(abs(n.final["ellipse_axis_ratio"] - 1.0), abs(n.final["ratio_along_across"] - 1.0))
    claims = []
    for label in ("noslip/tensorial", "noslip/iiso"):
        r = res.get(label)
        if r is None:
            continue
        f = r.final
        nums = {q: f[q] for q in ("ratio_along_across", "ellipse_axis_ratio", "ellipse_angle",
                                  "ratio_diagonal", "speed_ratio_along_across")}  # fmt: skip
        nums["newtonian symmetry error"] = err
        nums["initial speed_ratio_along_across"] = float(r.speed_ratio_along_across[0])
        claims.append(Claim(
            f"disk-{label.replace('/', '-')}-elliptical", "Sec. 6",
            f"With no-slip walls the {label.split('/')[1]} front becomes two-fold anisotropic, "
            "longer along the fibers, beyond the Newtonian discretization error", nums,
            "ratio_along_across - 1 > max(10 x Newtonian error, 1e-3)",
            f["ratio_along_across"] - 1.0 > max(10 * err, 1e-3)))  # fmt: skip
    return claims
