"""Fig. 6: FE compression force over compression, IISO and tensorial, slip and no-slip plates.

Claim (Sec. 4.1 end, Sec. 4.2): IISO predicts the higher force for both boundary conditions
(stress-strain-rate coaxiality). The force ratio is compared where both forces are non-zero.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberflow.studies import _fem
from fiberflow.studies._contours import common_levels, level_note
from fiberflow.studies._errorbars import Check, fe_claim
from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, save_figure, write_csv

MODELS = ("iiso", "tensorial")
BCS = ("slip", "noslip")


def _ratio(iiso: dict, tens: dict) -> np.ndarray:
    ci, fi = _fem.series(iiso, "compression"), np.abs(_fem.series(iiso, "force"))
    ct, ft = _fem.series(tens, "compression"), np.abs(_fem.series(tens, "force"))
    lo, hi = max(ci[0], ct[0]), min(ci[-1], ct[-1])
    grid = ci[(ci >= lo) & (ci <= hi)]
    fi_g, ft_g = np.interp(grid, ci, fi), np.interp(grid, ct, ft)
    ok = (ft_g > 1e-12 * max(1.0, float(np.max(ft)))) & (fi_g > 0)
    return fi_g[ok] / ft_g[ok]


def run(out: Path, quick: bool) -> StudyResult:
    """Run (or reuse) the four FE cases; plot force vs compression; check IISO > tensorial."""
    root = Path(out).parent
    cases = {(m, bc): _fem.case_for(m, bc, quick) for bc in BCS for m in MODELS}
    runs = _fem.run_levels(root, cases, _fem.error_levels(quick))
    res, errors = {key: lv[0] for key, lv in runs.results.items()}, runs.errors
    notes = [level_note({k: c for k, c in cases.items() if k[1] == bc}, quick) for bc in BCS]
    notes += [f"Not converged: {f}" for f in runs.details.values()]
    notes += _fem.crossing_notes(runs, noslip=any(bc == "noslip" for _, bc in runs.results))
    if not res:
        return StudyResult(errors=errors, notes=notes)
    rows = [
        [m, bc, float(c), float(f)]
        for (m, bc), r in res.items()
        for c, f in zip(_fem.series(r, "compression"), _fem.series(r, "force"), strict=True)
    ]
    data = [write_csv(Path(out) / "fig6_force.csv", ["model", "bc", "compression", "force"], rows)]
    figures = _plot(res, Path(out) / "fig6")
    claims = [_claim(runs, bc) for bc in BCS
              if ("iiso", bc) in res and ("tensorial", bc) in res]  # fmt: skip
    return StudyResult(data=data, figures=figures, claims=claims, errors=errors, notes=notes)


def _plot(res: dict, stem: Path) -> list[Path]:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, bc in zip(axes, BCS, strict=True):
        for m, ls in zip(MODELS, ("-", "--"), strict=True):
            if (m, bc) not in res:
                continue
            r = res[(m, bc)]
            ax.plot(
                100 * _fem.series(r, "compression"), np.abs(_fem.series(r, "force")), ls, label=m
            )
        ax.set(
            xlabel="compression (%)",
            ylabel="force (N)",
            title={"slip": "lubricated", "noslip": "non-lubricated"}[bc],
        )
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 6: compression force")
    fig.tight_layout()
    return save_figure(fig, stem)


def _numbers(iiso: dict, tens: dict) -> dict[str, float]:
    ratio = _ratio(iiso, tens)
    nan = float("nan")
    return {
        "min F_iiso/F_tensorial": float(ratio.min()) if ratio.size else nan,
        "first F_iiso/F_tensorial": float(ratio[0]) if ratio.size else nan,
        "last F_iiso/F_tensorial": float(ratio[-1]) if ratio.size else nan,
    }


def _claim(runs: _fem.LevelRuns, bc: str) -> Claim:
    """IISO/tensorial force ratio > 1, decided on the minimum ratio within its error bar."""
    keys = [("iiso", bc), ("tensorial", bc)]
    per_level, h = common_levels(runs, keys)
    return fe_claim(
        f"fe-{bc}-iiso-higher-force",
        "Sec. 4.1 (end), Sec. 4.2, Fig. 6",
        f"IISO predicts a higher compression force than the tensorial model ({bc} plates, FE)",
        [_numbers(lv[keys[0]], lv[keys[1]]) for lv in per_level], h,
        "ratio > 1 at every compared compression",
        [Check("min F_iiso/F_tensorial", ">", 1.0)], floor=_fem.NL_TOL[bc],
        failed=runs.failure(*keys),
    )  # fmt: skip
