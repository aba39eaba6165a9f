"""Sec. 4.1, non-lubricated squeeze flow with Ericsson's model (eqs. 13-21).

``g1/g2``, the ratio of the midplane rates along the two orthotropy axes, decides whether a circle
becomes an ellipse. For IISO the paper finds ``g1/g2 = 1`` for ``chi > 3`` (eq. 20) and
``(h^2 + 2 r2^2) / (h^2 + 2 r1^2)`` for ``chi = 3`` (eq. 21): independent of the orientation. The
tensorial ratio depends on it. The study evaluates
:func:`fiberflow.analytic.ericsson.strain_rate_ratio` over a set of aligned orthotropic orientations
and several ``chi``, with unequal radii ``r1 != r2`` so that eq. 21 is not trivially 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberflow.studies._fem import BETA, H0, paper_A0
from fiberflow.studies._plot import analytic_figure, pyplot, split_files
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv

#: Aligned orthotropic orientations (principal values along e1, e2, e3).
PRINCIPAL = (
    (0.81, 0.19, 0.0),
    (0.6, 0.4, 0.0),
    (0.5, 0.5, 0.0),
    (0.3, 0.7, 0.0),
    (0.7, 0.2, 0.1),
    (1 / 3, 1 / 3, 1 / 3),
    (0.95, 0.05, 0.0),
)
R1, R2 = 30.0, 24.0
INDEPENDENT_TOL = 1e-8
DEPENDENT_MIN = 1e-2


def eq21(h: float, r1: float, r2: float) -> float:
    """The IISO ratio for the quadratic profile, eq. 21."""
    return (h**2 + 2.0 * r2**2) / (h**2 + 2.0 * r1**2)


def _ratio(A: np.ndarray, model: str, chi: float) -> float:
    from fiberflow.analytic.ericsson import strain_rate_ratio

    return float(
        np.asarray(
            strain_rate_ratio(
                A, model=model, beta=BETA, chi=chi, h=H0, r1=R1, r2=R2, closure="IBOF"
            )
        )
    )


def _plot(table: dict, chis: tuple[float, ...], out: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    x = [p[0] for p in PRINCIPAL]
    order = np.argsort(x)
    for chi in chis:
        for m, mk in (("iiso", "o-"), ("tensorial", "s--")):
            y = [table[(m, chi, i)] for i in range(len(PRINCIPAL))]
            ax.plot(np.array(x)[order], np.array(y)[order], mk, ms=3, label=f"{m}, chi = {chi:g}")
    ax.set(
        xlabel="A11 (aligned orthotropic A)",
        ylabel="g1 / g2",
        title=f"Ericsson's model, r1 = {R1:g}, r2 = {R2:g}, h = {H0:g} mm",
    )
    ax.legend(fontsize=6, ncol=2)
    return save_figure(fig, out / "noslip_ratio")


def run(out: Path, quick: bool) -> StudyResult:
    """Strain-rate ratios for both models over orientations and ``chi``; claims of eqs. 20-21."""
    chis = {
        "tiny": (3.0, 6.0),
        "quick": (3.0, 4.0, 6.0, 12.0),
        "full": (3.0, 4.0, 6.0, 12.0, 50.0),
    }[level(quick)]
    table = {
        (m, chi, i): _ratio(np.diag(p), m, chi)
        for m in ("iiso", "tensorial")
        for chi in chis
        for i, p in enumerate(PRINCIPAL)
    }
    rows = [[m, chi, *PRINCIPAL[i], v] for (m, chi, i), v in table.items()]
    data = [
        write_csv(out / "noslip_ratio.csv", ["model", "chi", "A11", "A22", "A33", "g1/g2"], rows)
    ]
    evo = _evolution(level(quick))
    rows = [
        [m, float(c), *map(float, r.semi_axes[k]), float(r.force[k])]
        for m, r in evo.items()
        for k, c in enumerate(r.compression)
    ]
    data.append(
        write_csv(
            out / "noslip_squeeze.csv",
            ["model", "compression", "a_major", "a_minor", "force"],
            rows,
        )
    )
    figures, extra = split_files(analytic_figure("noslip_figure", out))
    figures = figures or _plot(table, chis, out)
    data += extra
    return StudyResult(
        data=data, figures=figures, claims=_claims(table, chis) + _evolution_claims(evo)
    )


def _evolution(lv: str) -> dict:
    """The paper's case (14 %, chi = 3) integrated with fiber reorientation, both models."""
    from fiberflow.analytic.ericsson import squeeze_noslip

    n = {"tiny": 4, "quick": 15, "full": 57}[lv]
    return {
        m: squeeze_noslip(paper_A0(), m, beta=BETA, compression=0.14, chi=3.0, n=n)
        for m in ("iiso", "tensorial")
    }


def _evolution_claims(evo: dict) -> list[Claim]:
    asp = {m: np.asarray(r.semi_axes)[:, 0] / np.asarray(r.semi_axes)[:, 1] for m, r in evo.items()}
    dev = float(np.max(np.abs(asp["iiso"] - 1.0)))
    ell = float(asp["tensorial"][-1] - 1.0)
    fi, ft = np.asarray(evo["iiso"].force), np.asarray(evo["tensorial"].force)
    ok = ft > 0
    ratio = fi[ok] / ft[ok]
    return [
        Claim(
            "noslip-iiso-circular",
            "Sec. 4.1, eqs. 20-21",
            "IISO keeps the paper's cylinder circular in non-lubricated squeeze (Ericsson)",
            {"max |aspect - 1|, 14 %, chi = 3": dev},
            "<= 1e-8",
            dev <= 1e-8,
        ),
        Claim(
            "noslip-tensorial-elliptic",
            "Sec. 4.1",
            "The tensorial model deforms it elliptically in non-lubricated squeeze (Ericsson)",
            {"final aspect - 1, 14 %, chi = 3": ell},
            ">= 0.01",
            ell >= 0.01,
        ),
        Claim(
            "noslip-iiso-higher-force",
            "Sec. 4.1 (end)",
            "IISO predicts a higher force than the tensorial model (non-lubricated, Ericsson)",
            {"min force ratio": float(ratio.min()), "final force ratio": float(ratio[-1])},
            "ratio > 1 throughout",
            ratio.size > 0 and bool(np.all(ratio > 1.0)),
        ),
    ]


def _claims(table: dict, chis: tuple[float, ...]) -> list[Claim]:
    n = len(PRINCIPAL)
    iiso = {chi: np.array([table[("iiso", chi, i)] for i in range(n)]) for chi in chis}
    tens = {chi: np.array([table[("tensorial", chi, i)] for i in range(n)]) for chi in chis}
    expected = {chi: (eq21(H0, R1, R2) if chi == 3.0 else 1.0) for chi in chis}
    dev = max(float(np.max(np.abs(iiso[c] - expected[c]))) for c in chis)
    spread_t = min(float(np.ptp(tens[c])) for c in chis)
    numbers = {
        f"IISO g1/g2 at chi={c:g} (expected {expected[c]:.6g})": float(np.mean(iiso[c]))
        for c in chis
    }
    numbers["max |IISO - eq. 20/21| over all A and chi"] = dev
    return [
        Claim(
            "noslip-iiso-independent",
            "Sec. 4.1, eqs. 20-21",
            "With Ericsson's model the IISO ratio g1/g2 does not depend on the orientation "
            "(1 for chi > 3, eq. 21 at chi = 3)",
            numbers,
            f"<= {INDEPENDENT_TOL:g}",
            dev <= INDEPENDENT_TOL,
        ),
        Claim(
            "noslip-tensorial-depends",
            "Sec. 4.1",
            "The tensorial ratio g1/g2 depends on the orientation",
            {
                f"tensorial g1/g2 range at chi={c:g}": [float(tens[c].min()), float(tens[c].max())]
                for c in chis
            }
            | {"smallest spread over A": spread_t},
            f"spread >= {DEPENDENT_MIN:g} for every chi",
            spread_t >= DEPENDENT_MIN,
        ),
    ]
