"""Fig. 8 (Sec. 5, eq. 25): the stretching kernel of the center-gated disk under the perturbation.

With unidirectional fibers along ``e1`` (``A1111 = 1``) and the perturbed rate
``D/epsdot = diag(xi - 1, 1, -xi)`` in ``(e_r, e_phi, e_z)``, eq. 25 gives
``d:AA[d] = (1 + (xi - 2) cos^2 phi)^2 / (4 (xi^2 - xi + 1))``. The study checks eq. 25 against the
kernel computed from the tensors themselves (:func:`fiberflow.viscosity.stretching_kernel` with
``D`` rotated into Cartesian axes, eq. 24), and the paper's reading of Fig. 8: the kernel is
constant in ``phi`` at ``xi = 2`` and its ratio ``phi = 0`` over ``phi = pi/2``, ``(xi - 1)^2``,
inverts beyond (``< 1`` for ``0 < xi < 2``, ``> 1`` for ``xi > 2``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fiberflow.studies._plot import analytic_figure, pyplot, split_files
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv

PERTURBATIONS = (0.0, 0.3, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0)


def kernel_eq25(xi: float, phi: np.ndarray) -> np.ndarray:
    """Eq. 25, written out here as the paper prints it."""
    return (1.0 + (xi - 2.0) * np.cos(phi) ** 2) ** 2 / (4.0 * (xi**2 - xi + 1.0))


def kernel_from_tensors(xi: float, phi: np.ndarray) -> np.ndarray:
    """``d:AA[d]`` from ``D`` (eq. 23 rotated to Cartesian axes) and ``AA = e1 e1 e1 e1``."""
    from fiberflow.tensors import rotate2, rotation_matrix
    from fiberflow.viscosity import stretching_kernel

    D_cyl = np.diag([xi - 1.0, 1.0, -xi])
    D = rotate2(np.broadcast_to(D_cyl, phi.shape + (3, 3)), rotation_matrix(phi))
    AA = np.zeros((3, 3, 3, 3))
    AA[0, 0, 0, 0] = 1.0
    return stretching_kernel(D, np.broadcast_to(AA, phi.shape + (3, 3, 3, 3)))


def _library_kernel(xi: float, phi: np.ndarray) -> np.ndarray | None:
    try:
        from fiberflow.analytic import cgd
    except ImportError:
        return None
    return np.asarray(cgd.kernel(xi, phi), dtype=float)


def _plot(phi: np.ndarray, table: dict[float, np.ndarray], out: Path) -> list[Path]:
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.5))
    for xi, k in table.items():
        ax1.plot(np.rad2deg(phi), k, label=f"xi = {xi:g}")
    ax1.set(xlabel="phi (deg)", ylabel="d:AA[d]", title="(a) stretching kernel, A1111 = 1")
    ax1.legend(fontsize=7, ncol=2)
    xs = np.linspace(0.0, 4.0, 401)
    ax2.semilogy(xs, np.maximum((xs - 1.0) ** 2, 1e-6))
    ax2.axhline(1.0, color="k", lw=0.8)
    ax2.axvline(2.0, color="k", lw=0.8, ls=":")
    ax2.set(xlabel="perturbation xi", ylabel="kernel(0) / kernel(pi/2)", title="(b) ratio")
    fig.tight_layout()
    return save_figure(fig, out / "fig8")


def run(out: Path, quick: bool) -> StudyResult:
    """Compute the kernel over phi for several perturbations, plot Fig. 8, check the claims."""
    n = {"tiny": 37, "quick": 181, "full": 721}[level(quick)]
    phi = np.linspace(0.0, np.pi, n)
    own = {xi: kernel_from_tensors(xi, phi) for xi in PERTURBATIONS}
    eq25 = {xi: kernel_eq25(xi, phi) for xi in PERTURBATIONS}
    lib = {xi: _library_kernel(xi, phi) for xi in PERTURBATIONS}
    rows = [[float(p)] + [float(own[x][i]) for x in PERTURBATIONS] for i, p in enumerate(phi)]
    data = [
        write_csv(out / "fig8_kernel.csv", ["phi"] + [f"xi={x:g}" for x in PERTURBATIONS], rows)
    ]
    figures, extra = split_files(
        (analytic_figure("fig8a", out) or []) + (analytic_figure("fig8b", out) or [])
    )
    data += extra
    if not figures:
        figures = _plot(phi, own, out)
    return StudyResult(data=data, figures=figures, claims=_claims(own, eq25, lib))


def _claims(own: dict, eq25: dict, lib: dict) -> list[Claim]:
    dev25 = max(float(np.max(np.abs(own[x] - eq25[x]))) for x in own)
    dev_lib = [float(np.max(np.abs(lib[x] - own[x]))) for x in own if lib[x] is not None]
    k2 = own[2.0]
    mid = len(k2) // 2  # phi = pi/2 (odd number of points on [0, pi])
    ratios = {x: float(own[x][0] / own[x][mid]) for x in own}
    below = all(ratios[x] < 1.0 for x in own if 0.0 < x < 2.0)
    above = all(ratios[x] > 1.0 for x in own if x > 2.0)
    claims = [
        Claim(
            "cgd-eq25",
            "Sec. 5, eqs. 23-25",
            "Eq. 25 is the stretching kernel of the perturbed rate with A1111 = 1",
            {"max |eq25 - d:AA[d]|": dev25},
            "<= 1e-12",
            dev25 <= 1e-12,
        ),
        Claim(
            "cgd-constant-at-2",
            "Sec. 5, Fig. 8(a)",
            "At perturbation xi = 2 the kernel is constant in phi",
            {"max - min over phi at xi=2": float(np.ptp(k2)), "value": float(k2[0])},
            "spread <= 1e-12",
            float(np.ptp(k2)) <= 1e-12,
        ),
        Claim(
            "cgd-ratio-inverts",
            "Sec. 5, Fig. 8(b)",
            "The ratio kernel(0)/kernel(pi/2) = (xi-1)^2 is < 1 for 0 < xi < 2 and > 1 beyond 2",
            {f"ratio xi={x:g}": r for x, r in ratios.items()},
            "ratio == (xi-1)^2 to 1e-10; < 1 for 0 < xi < 2, > 1 for xi > 2",
            below and above and all(abs(r - (x - 1.0) ** 2) < 1e-10 for x, r in ratios.items()),
        ),
    ]
    if dev_lib:
        claims.append(
            Claim(
                "cgd-library",
                "Sec. 5, eq. 25",
                "fiberflow.analytic.cgd.kernel agrees with the tensor computation",
                {"max deviation": max(dev_lib)},
                "<= 1e-10",
                max(dev_lib) <= 1e-10,
            )
        )
    return claims
