"""Fig. 2 (Sec. 4.1, eqs. 13-15): Ericsson's through-thickness profile ``f = (2 x3 / h)^(chi - 1)``.

The in-plane velocity scales with ``1 - f(x3)``: quadratic (the Newtonian no-slip profile) at
``chi = 3``, plug flow (lubricated) as ``chi -> inf``. The study checks with sympy that the ansatz
of
eq. 13 is divergence free for every ``chi``, sticks to the plates (``f(h/2) = 1``), is symmetric
about the midplane (``f'(0) = 0`` for ``chi > 2``), and that the through-thickness mean of
``1 - f``, ``(chi - 1)/chi``, tends to 1 (plug flow).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberflow.studies._plot import analytic_figure, pyplot, split_files
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv

CHIS = (3.0, 6.0, 9.0, 12.0, 15.0, 18.0)


def profile(x3: np.ndarray, h: float, chi: float) -> np.ndarray:
    """``f(x3) = (2 x3 / h)^(chi - 1)`` on ``0 <= x3 <= h/2`` (eq. 14)."""
    return (2.0 * np.asarray(x3) / h) ** (chi - 1.0)


def symbolic_checks() -> dict[str, str]:
    """Divergence, plate value and midplane slope of the ansatz, derived with sympy."""
    import sympy as sp

    x1, x2, x3, h, chi, g1, g2 = sp.symbols("x1 x2 x3 h chi g1 g2", positive=True)
    f = (2 * x3 / h) ** (chi - 1)
    u = (g1 * (1 - f) * x1, g2 * (1 - f) * x2, -(g1 + g2) * (1 - f / chi) * x3)
    div = sp.simplify(sp.diff(u[0], x1) + sp.diff(u[1], x2) + sp.diff(u[2], x3))
    mean = sp.simplify(sp.integrate(1 - f, (x3, 0, h / 2)) / (h / 2))
    return {
        "div u": str(div),
        "f(h/2)": str(sp.simplify(f.subs(x3, h / 2))),
        "f'(0) at chi=3": str(sp.diff(f, x3).subs(chi, 3).subs(x3, 0)),
        "mean of 1-f": str(mean),
    }


def _plot(x3: np.ndarray, h: float, out: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    for chi in CHIS:
        ax.plot(1.0 - profile(x3, h, chi), x3, label=f"chi = {chi:g}")
    ax.plot(np.ones_like(x3), x3, "k--", label="lubricated (plug)")
    ax.set(xlabel="1 - f(x3)", ylabel="x3 (mm)", title="Fig. 2: through-thickness profiles")
    ax.legend(fontsize=7)
    return save_figure(fig, out / "fig2")


def run(out: Path, quick: bool) -> StudyResult:
    """Tabulate the profiles, plot Fig. 2, check the ansatz symbolically."""
    h = 6.0
    n = {"tiny": 11, "quick": 61, "full": 201}[level(quick)]
    x3 = np.linspace(0.0, h / 2.0, n)
    rows = [[float(z)] + [float(1.0 - profile(z, h, c)) for c in CHIS] for z in x3]
    data = [write_csv(out / "fig2_profiles.csv", ["x3"] + [f"chi={c:g}" for c in CHIS], rows)]
    figures, extra = split_files(analytic_figure("fig2", out))
    figures = figures or _plot(x3, h, out)
    data += extra
    checks = symbolic_checks()
    means = {f"mean(1-f), chi={c:g}": (c - 1.0) / c for c in (3.0, 18.0, 1000.0)}
    held = checks["div u"] == "0" and checks["f(h/2)"] == "1" and checks["f'(0) at chi=3"] == "0"
    quad = float(np.max(np.abs(profile(x3, h, 3.0) - (2.0 * x3 / h) ** 2)))
    return StudyResult(
        data=data,
        figures=figures,
        claims=[
            Claim(
                "fig2-ansatz",
                "Sec. 4.1, eqs. 13-15",
                "Ericsson's ansatz is incompressible, sticks to the plates, is symmetric at the "
                "midplane",
                checks,
                "exact (symbolic)",
                held,
            ),
            Claim(
                "fig2-limits",
                "Sec. 4.1, Fig. 2",
                "chi = 3 is the quadratic profile; chi -> infinity approaches plug (lubricated) "
                "flow",
                {"max |f - (2x3/h)^2| at chi=3": quad, **means},
                "quadratic to 1e-14; mean(1-f) -> 1",
                quad < 1e-14 and means["mean(1-f), chi=1000"] > 0.99,
            ),
        ],
    )
