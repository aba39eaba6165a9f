"""``fiberflow demo``: a small, real orientation + viscosity computation that runs in seconds.

Fibers start isotropic and align in simple shear ``u1 = gdot x3`` (Folgar-Tucker, ``xi = 1``,
``C_I = 0.01``, IBOF closure). Along the way, the informed isotropic viscosity ``eta_iiso / eta``
(``R_s = 100``) is evaluated for two rates of deformation: the shear itself and a uniaxial extension
along ``e1``. The point of the demo: the same orientation gives a different scalar viscosity for
each ``D``, but IISO keeps the stress coaxial with ``D`` (the paper's central observation).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from fiberflow.studies.base import save_figure, write_csv

STRAINS = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)


class DemoUnavailable(RuntimeError):
    """A module the demo needs is not in this checkout yet."""


@dataclass(frozen=True)
class DemoResult:
    """Table rows (strain, A11, A33, A13, eta_iiso/eta in shear, in extension) and written files."""

    header: tuple[str, ...]
    rows: list[tuple[float, ...]]
    files: list[Path]


def _need(name: str) -> ModuleType:
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise DemoUnavailable(
            f"the demo needs {name}, which is not available in this checkout ({exc}); "
            "it is being written, try again after updating"
        ) from exc


def compute(
    beta: float = 99.0, Ci: float = 0.01, closure: str = "IBOF", n: int = 201
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return strain, A(strain), eta_iiso/eta in shear and in uniaxial extension along e1."""
    orientation = _need("fiberflow.orientation")
    closures = _need("fiberflow.closures")
    viscosity = _need("fiberflow.viscosity")
    strain = np.unique(np.concatenate([np.linspace(0.0, STRAINS[-1], n), STRAINS]))
    L = np.zeros((3, 3))
    L[0, 2] = 1.0
    A = orientation.integrate(
        np.eye(3) / 3.0, L, strain, model="folgar_tucker", closure=closure, xi=1.0, Ci=Ci
    )
    AA = closures.closure(A, closure)
    D_shear = np.broadcast_to(0.5 * (L + L.T), A.shape)
    D_ext = np.broadcast_to(np.diag([1.0, -0.5, -0.5]), A.shape)
    eta_s = viscosity.eta_iiso(D_shear, AA, 1.0, beta)
    eta_e = viscosity.eta_iiso(D_ext, AA, 1.0, beta)
    return strain, A, np.asarray(eta_s), np.asarray(eta_e)


def _plot(
    strain: np.ndarray, A: np.ndarray, eta_s: np.ndarray, eta_e: np.ndarray, out: Path
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for (i, j), ls in zip([(0, 0), (1, 1), (2, 2), (0, 2)], ["-", "--", ":", "-."], strict=True):
        ax1.plot(strain, A[:, i, j], ls, label=f"A{i + 1}{j + 1}")
    ax1.set(xlabel="shear strain", ylabel="orientation", title="Folgar-Tucker, simple shear")
    ax1.legend(fontsize=8)
    ax2.plot(strain, eta_s, label="shear (the flow)")
    ax2.plot(strain, eta_e, "--", label="uniaxial extension along e1")
    ax2.set(xlabel="shear strain", ylabel="eta_iiso / eta", title="IISO viscosity, R_s = 100")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out / "demo")


def run(out: Path, beta: float = 99.0) -> DemoResult:
    """Compute, write ``demo.csv``, ``demo.png`` and ``demo.pdf`` to ``out``, return the table."""
    strain, A, eta_s, eta_e = compute(beta=beta)
    header = ("strain", "A11", "A33", "A13", "eta_iiso/eta shear", "eta_iiso/eta extension e1")
    all_rows = [
        (float(g), A[k, 0, 0], A[k, 2, 2], A[k, 0, 2], float(eta_s[k]), float(eta_e[k]))
        for k, g in enumerate(strain)
    ]
    out = Path(out)
    files = [write_csv(out / "demo.csv", header, all_rows)]
    files += _plot(strain, A, eta_s, eta_e, out)
    rows = [r for r in all_rows if r[0] in STRAINS]
    return DemoResult(header, rows, files)
