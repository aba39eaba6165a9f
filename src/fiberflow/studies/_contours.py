"""Figs. 4 and 5: FE contour evolution seen from above (IISO over compression, tensorial final)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.studies import _fem
from fiberflow.studies._errorbars import NO_ERROR_BAR, Check, fe_claim
from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv

#: Tolerances on the midplane aspect ratio (major/minor semi-axis): IISO "stays circular",
#: the tensorial model "does not". No-slip IISO is mesh sensitive (docs/theory.md section 5),
#: hence looser.
CIRCULAR_TOL = {"slip": 1e-3, "noslip": 1e-2}
ELLIPTIC_MIN = {"slip": 0.05, "noslip": 0.02}
#: Verification tolerances (volume drift, FE vs closed form) by resolution level.
VERIFY_TOL = {"tiny": 5e-2, "quick": 1e-2, "full": 2e-3}


def _plot(res: dict[str, dict], title: str, stem: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    if "iiso" in res:
        iiso = res["iiso"]
        comp = _fem.series(iiso, "compression")
        picks = np.unique(np.linspace(0, len(comp) - 1, min(6, len(comp))).astype(int))
        for k in picks:
            c = _fem.contour(iiso, int(k))
            ax.plot(
                c[:, 0],
                c[:, 1],
                color=plt.cm.viridis(k / max(1, len(comp) - 1)),
                lw=1,
                label=f"IISO, {100 * comp[k]:.0f} %",
            )
    if "tensorial" in res:
        tens = res["tensorial"]
        c_t = _fem.series(tens, "compression")
        c = _fem.contour(tens, len(c_t) - 1)
        ax.plot(c[:, 0], c[:, 1], "r--", lw=1.5, label=f"tensorial, {100 * c_t[-1]:.0f} %")
    ax.set_aspect("equal")
    ax.set(xlabel="x1 (mm)", ylabel="x2 (mm)", title=title)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    return save_figure(fig, stem)


def _csv(res: dict[str, dict], path: Path) -> Path:
    rows = []
    for model, r in res.items():
        ax = _fem.series(r, "semi_axes_mid")
        ang = _fem.series(r, "angle_mid") if "angle_mid" in r else np.zeros(len(ax))
        for k, c in enumerate(_fem.series(r, "compression")):
            rows.append([model, float(c), float(ax[k, 0]), float(ax[k, 1]), float(ang[k])])
    return write_csv(path, ["model", "compression", "semi_axis_1", "semi_axis_2", "angle"], rows)


def contour_study(out: Path, quick: bool, bc: str, fig: str) -> StudyResult:
    """Run (or reuse) the IISO and tensorial FE cases with ``bc`` on their mesh levels
    (:func:`fiberflow.studies._fem.run_levels`); plot and check the contours with error bars."""
    root = Path(out).parent
    cases = {m: _fem.case_for(m, bc, quick) for m in ("iiso", "tensorial")}
    runs = _fem.run_levels(root, cases, _fem.error_levels(quick))
    res, errors = {m: lv[0] for m, lv in runs.results.items()}, runs.errors
    label = {"slip": "lubricated", "noslip": "non-lubricated"}[bc]
    notes = [
        f"{m}: maxh {c.maxh} mm, {c.layers} layers, {c.n_steps} steps, "
        f"{100 * c.compression:.0f} % compression"
        for m, c in cases.items()
    ] + [level_note(cases, quick)] + [f"Not converged: {f}" for f in runs.details.values()]
    notes += _fem.crossing_notes(runs, bc == "noslip")
    if not res:
        return StudyResult(notes=notes, errors=errors)
    data = [_csv(res, Path(out) / f"{fig}_semi_axes.csv")]
    figures = _plot(res, f"Fig. {fig[3:]}: {label} squeeze, midplane contour", Path(out) / fig)
    for m in res:
        data += _fem.vtk_files(root, cases[m])
    claims = _claims(runs, bc, fig, quick)
    return StudyResult(data=data, figures=figures, claims=claims, notes=notes, errors=errors)


def level_note(cases: dict, quick: bool) -> str:
    """The report's note on the mesh levels behind the error bars (or their absence)."""
    if _fem.error_levels(quick) < 3:
        return f"FE numbers carry no error bar: {NO_ERROR_BAR}."
    case = next(iter(cases.values()))
    lv = ", ".join(f"maxh {c.maxh:.3g} mm / {c.layers} layers (h = {h:.3g} mm)"
                   for c, h in _fem.case_levels(case))  # fmt: skip
    return (f"Error bars: each run also on two coarser meshes (ratio sqrt 2); levels {lv}; "
            "GCI with Fs = 1.25 (Roache 1998), Richardson estimate, non-monotone or order "
            "outside (0.5, 6) flagged unconverged.")


def _iiso_numbers(r: dict) -> dict[str, float]:
    return {"max |aspect - 1| (IISO)": float(np.max(np.abs(_fem.aspect(r) - 1.0)))}


def _tensorial_numbers(r: dict) -> dict[str, float]:
    return {"final aspect - 1 (tensorial)": float(_fem.aspect(r)[-1] - 1.0)}


def _volume_numbers(runs: dict[str, dict]) -> dict[str, float]:
    vols = [_fem.series(r, "volume") for r in runs.values() if "volume" in r]
    return {"max |V/V0 - 1|": max(float(np.max(np.abs(v / v[0] - 1.0))) for v in vols)}


def common_levels(runs: _fem.LevelRuns, keys: list[Any]) -> tuple[list[dict], list[float]]:
    """Per level, the runs of ``keys`` (``{key: results}``), over the levels all of them have;
    their mesh sizes."""
    n = min(len(runs.results[k]) for k in keys)
    h = next(runs.h[k] for k in keys if len(runs.results[k]) >= n)[:n]
    return [{k: runs.results[k][i] for k in keys} for i in range(n)], h


def _claims(runs: _fem.LevelRuns, bc: str, fig: str, quick: bool) -> list[Claim]:
    label = {"slip": "lubricated", "noslip": "non-lubricated"}[bc]
    ref = f"Sec. 4.2, Fig. {fig[3:]}"
    floor = _fem.NL_TOL[bc]
    levels, hs = runs.results, runs.h
    shape = {  # model: (claim, statement, its numbers per run, the tested number and bound)
        "iiso": ("circular", f"IISO keeps the sample circular in {label} squeeze (FE)",
                 _iiso_numbers, Check("max |aspect - 1| (IISO)", "<=", CIRCULAR_TOL[bc])),
        "tensorial": ("elliptic", "The tensorial model deforms the sample elliptically in "
                      f"{label} squeeze (FE)", _tensorial_numbers,
                      Check("final aspect - 1 (tensorial)", ">=", ELLIPTIC_MIN[bc])),
    }  # fmt: skip
    claims = []
    for model, (what, statement, numbers, check) in shape.items():
        if model not in levels:
            continue
        lv = levels[model]
        final = float(_fem.series(lv[0], "compression")[-1])
        claims.append(fe_claim(
            f"fe-{bc}-{model}-{what}", ref, statement, [numbers(r) for r in lv], hs[model],
            f"{check.op} {check.threshold:g}", [check], floor=floor,
            fixed={"final compression": final}, failed=runs.failure(model),
        ))  # fmt: skip
    tol = VERIFY_TOL[level(quick)]
    per_level, h = common_levels(runs, list(levels))
    failed = runs.failure(*levels)
    if any("volume" in r for r in per_level[0].values()):
        claims.append(fe_claim(
            f"fe-{bc}-volume", "Sec. 4.2 (incompressible flow; verification)",
            "The FE runs conserve the sample volume", [_volume_numbers(r) for r in per_level],
            h, f"<= {tol:g} at this resolution", [Check("max |V/V0 - 1|", "<=", tol)],
            floor=floor, fixed={"runs": sorted(levels)}, failed=failed,
        ))  # fmt: skip
    if bc == "slip":
        claims.append(_verify_against_analytic(per_level, h, tol, floor, failed))
    return claims


def _analytic_numbers(res: dict[str, dict]) -> tuple[dict[str, Any], dict[str, Any]]:
    """FE numbers (estimated) and closed-form numbers (fixed) of the slip verification."""
    from fiberflow.analytic.lubricated import squeeze

    numbers, fixed = {}, {}
    for m, r in res.items():
        c = _fem.series(r, "compression")
        ref = squeeze(_fem.paper_A0(), m, beta=_fem.BETA, eta=_fem.ETA, compression=c[1:])
        fe = np.sort(_fem.series(r, "semi_axes_mid")[1:], axis=-1)
        ex = np.sort(np.asarray(ref.semi_axes, dtype=float), axis=-1)
        dev = float(np.max(np.abs(fe - ex) / ex.max(axis=-1, keepdims=True)))
        numbers[f"{m}: max rel. semi-axis deviation FE vs closed form"] = dev
        numbers[f"{m}: final semi-axes FE"] = [float(x) for x in fe[-1]]
        fixed[f"{m}: final semi-axes closed form"] = [float(x) for x in ex[-1]]
    return numbers, fixed


def _verify_against_analytic(
    per_level: list[dict[str, dict]], h: list[float], tol: float, floor: float, failed: str
) -> Claim:
    """Lubricated squeeze, homogeneous A: the FE must reproduce the closed form (docs/theory.md
    section 5)."""
    got = [_analytic_numbers(res) for res in per_level]
    checks = [Check(f"{m}: max rel. semi-axis deviation FE vs closed form", "<=", tol)
             for m in per_level[0]]  # fmt: skip
    return fe_claim(
        "fe-slip-matches-analytic",
        "Sec. 4.2 / 4.1 (verification, docs/theory.md section 5)",
        "Lubricated FE reproduces the closed-form homogeneous solution, both models",
        [n for n, _ in got], h, f"<= {tol:g} at this resolution", checks, floor=floor,
        fixed=got[0][1], failed=failed,
    )
