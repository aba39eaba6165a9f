"""Appendix (eqs. 26-31): the CGD perturbation forces a circumferential velocity linear in ``phi``.

From ``D_rr = xi - 1`` and ``u_r(r0) = 0``: ``u_r = (xi - 1)(r - r0)`` (eq. 27). Then
``D_phiphi = (1/r) du_phi/dphi + u_r / r = 1`` (eqs. 28-29) integrates to
``u_phi = [r - (xi - 1)(r - r0)] phi + g2(r)`` (eq. 31): linear in ``phi``, not ``2 pi``-periodic, a
vortex that no ``g2(r)`` can remove. The study redoes the derivation with sympy, checks that the
jump
``u_phi(2 pi) - u_phi(0)`` is not identically zero for any perturbation, and evaluates it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv, write_json


def derive() -> dict[str, object]:
    """Sympy derivation of eqs. 26-31; returns the expressions (as sympy objects)."""
    import sympy as sp

    r, phi, r0, xi = sp.symbols("r phi r0 xi", positive=True)
    g2 = sp.Function("g2")
    u_r = sp.integrate(xi - 1, (r, r0, r))  # eq. 27, u_r(r0) = 0
    # eq. 29: (1/r) du_phi/dphi + u_r/r = 1  ->  du_phi/dphi = r - u_r
    du_phi = sp.simplify(r - u_r)
    u_phi = sp.integrate(du_phi, phi) + g2(r)  # eq. 31
    jump = sp.simplify(u_phi.subs(phi, 2 * sp.pi) - u_phi.subs(phi, 0))
    d_phiphi = sp.simplify(sp.diff(u_phi, phi) / r + u_r / r)
    return {
        "u_r": sp.expand(u_r),
        "u_phi": u_phi,
        "du_phi_dphi": sp.expand(du_phi),
        "jump": sp.expand(jump),
        "D_phiphi": d_phiphi,
        "symbols": (r, phi, r0, xi),
    }


def _library_uphi(expr: object) -> bool | None:
    """Whether ``fiberflow.analytic.cgd.appendix_uphi()`` agrees (``None`` if not available)."""
    import sympy as sp

    try:
        from fiberflow.analytic import cgd
    except ImportError:
        return None
    fn = getattr(cgd, "appendix_uphi", None)
    if fn is None:
        return None
    lib = fn()
    lib = lib.get("u_phi", lib) if isinstance(lib, dict) else lib
    try:
        lib_phi = {s.name: s for s in lib.free_symbols}.get("phi")
        ours = {s.name: s for s in expr.free_symbols}.get("phi")
        if lib_phi is None or ours is None:
            return None
        d_lib = sp.diff(lib, lib_phi)
        d_own = sp.diff(expr, ours)
        subs = {s: 1.7 + i for i, s in enumerate(sorted(d_lib.free_symbols, key=str))}
        own_subs = {s: subs[t] for s in d_own.free_symbols for t in subs if t.name == s.name}
        return abs(float(d_lib.subs(subs)) - float(d_own.subs(own_subs))) < 1e-9
    except (TypeError, ValueError, AttributeError):
        return None


#: Onset of the transition region used for the second panel (mm); Fig. 7 has r0 = 0.
R0_TRANSITION = 5.0


def _plot(rr: np.ndarray, rows: list, r0s: tuple, perturbations: tuple, out: Path) -> list[Path]:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2), sharey=True)
    n = len(perturbations)
    for a, (ax, r0v) in enumerate(zip(axes, r0s, strict=True)):
        for j, p in enumerate(perturbations):
            ax.plot(rr, [row[1 + a * n + j] for row in rows], label=f"xi = {p:g}")
        ax.set(xlabel="r (mm)", title=f"r0 = {r0v:g} mm")
    axes[0].set_ylabel("u_phi(2 pi) - u_phi(0)")
    axes[0].legend(fontsize=7)
    fig.suptitle(
        "Appendix: u_phi is not periodic in phi (a vortex); r0 = 0, xi = 2 is pure radial flow",
        fontsize=9,
    )
    fig.tight_layout()
    return save_figure(fig, out / "appendix_uphi")


def run(out: Path, quick: bool) -> StudyResult:
    """Derive eq. 31, tabulate the jump of ``u_phi`` over one turn, plot it, check the claims."""
    import sympy as sp

    d = derive()
    r, phi, r0, xi = d["symbols"]
    n = {"tiny": 5, "quick": 41, "full": 201}[level(quick)]
    rr = np.linspace(0.0, 30.0, n)
    perturbations = (0.0, 0.3, 1.0, 2.0, 3.0)
    jump = sp.lambdify((r, r0, xi), d["jump"])
    r0s = (0.0, R0_TRANSITION)
    header = ["r"] + [f"r0={a:g},xi={p:g}" for a in r0s for p in perturbations]
    rows = [[float(x)] + [float(jump(x, a, p)) for a in r0s for p in perturbations] for x in rr]
    data = [
        write_csv(out / "appendix_uphi_jump.csv", header, rows),
        write_json(
            out / "appendix_derivation.json", {k: str(v) for k, v in d.items() if k != "symbols"}
        ),
    ]
    figures = _plot(rr, rows, r0s, perturbations, out)
    return StudyResult(data=data, figures=figures, claims=_claims(d, r, r0, xi))


def _claims(d: dict, r: Any, r0: Any, xi: Any) -> list[Claim]:
    import sympy as sp

    jump = d["jump"]
    # identically zero for some xi would need both coefficients of the polynomial in r to vanish
    coeffs = sp.Poly(jump, r).all_coeffs()
    sol = sp.solve(coeffs, xi, dict=True)
    consistent = sp.simplify(d["D_phiphi"] - 1) == 0
    lib = _library_uphi(d["u_phi"])
    numbers = {
        "u_phi (eq. 31)": str(d["u_phi"]),
        "jump over one turn": str(jump),
        "xi making the jump vanish for all r": str(sol) if sol else "none",
        "D_phiphi recovered": str(d["D_phiphi"]),
    }
    if lib is not None:
        numbers["fiberflow.analytic.cgd.appendix_uphi agrees"] = lib
    at_r0_zero = sp.solve(sp.Poly(jump.subs(r0, 0), r).all_coeffs(), xi, dict=True)
    numbers["with r0 = 0 (Fig. 7), xi removing the jump"] = (
        str(at_r0_zero) if at_r0_zero else "none"
    )
    held = consistent and not sol and (lib is not False)
    return [
        Claim(
            "appendix-vortex",
            "Appendix, eqs. 26-31",
            "The perturbation requires u_phi linear in phi (not periodic): a vortex",
            numbers,
            "jump not identically zero in r for any xi (r0 > 0); note the "
            "equibiaxial exception xi = 2 when r0 = 0",
            held,
        )
    ]
