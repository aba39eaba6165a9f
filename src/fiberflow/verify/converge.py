"""Error bars on finite-element numbers: a squeeze case on refined meshes and time steps.

:func:`converge` runs a squeeze case (:class:`fiberflow.case.Case`) on ``levels`` meshes refined
uniformly, in plane (``maxh / ratio^k``) and through the thickness (``layers * ratio^k``, rounded
up), at the case's time step, and on ``time_levels`` step sizes (``n_steps * 2^j``) on the
coarsest mesh (none with ``time_levels = 0``: a study of fine meshes only). For each quantity it
gives the values per level, the observed order, the Richardson estimate and the
grid-convergence-index error bar (:func:`estimate_convergence`, Roache's safety factor 1.25),
and flags quantities that do not converge monotonically.

Mesh size of a level: ``h = (maxh^2 dz)^(1/3)`` with ``dz`` the layer thickness, the edge of a
cube of the elements' volume scale (rounding the layer count makes the through-thickness ratio
differ from the in-plane one; the estimator takes varying ratios); ``h = maxh`` for the
isotropic unstructured ``"occ"`` mesh (an OCC mesh with ``layers`` counts as layered). An
isotropic mesh refines the thickness only as it refines in plane: on a thin no-slip charge its
affordable levels can all be under-resolved through the thickness, and agree with each other
all the same (docs/numerics.md §9, mesh families). Step size: the compression per
step. Each run lives in its own folder and is resumed from its checkpoint, so a finished level is
reused.

Quantities (:data:`QUANTITIES`): ``force_initial`` (the force at the start at full plate speed),
``force_final``, ``axis_ratio_final``, ``angle_final``, ``volume_final`` and the series ``force``
(at every output compression).

Each level's settings (``levels`` of the result and of ``convergence.json``) also carry
``plate_crossing``: the compression at which that run's free surface passed through a plate plane
(``None`` if it did not; :func:`fiberflow.fem.squeeze.plate_overlap`). The squeeze has no plate
contact, so a level that crossed computed the later states without the material that would
stick to the plate.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .estimate import ConvergenceEstimate, estimate_convergence

__all__ = ["QUANTITIES", "ConvergenceStudy", "converge", "mesh_levels"]

QUANTITIES = ("force_initial", "force_final", "axis_ratio_final", "angle_final", "volume_final",
              "force")  # fmt: skip
#: Round-off floor per quantity (a converged value within it counts as exact): the angle of a
#: nearly circular outline is ill-conditioned (1e-9 rad); relative 1e-12 for the others.
ANGLE_ATOL = 1e-9


@dataclass(frozen=True)
class ConvergenceStudy:
    """Estimates per quantity for the mesh levels (``mesh``) and the step sizes (``time``)."""

    mesh: dict[str, ConvergenceEstimate]
    time: dict[str, ConvergenceEstimate]
    levels: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """``{quantity: {h, values, order, estimate, error, converged}}`` for the mesh levels,
        the time levels under ``"time"`` and the level settings under ``"levels"``."""
        out: dict[str, Any] = {q: e.to_dict() for q, e in self.mesh.items()}
        out["time"] = {q: e.to_dict() for q, e in self.time.items()}
        out["levels"] = self.levels
        return out


def _default_mesh(kw: dict[str, Any]) -> tuple[float, int]:
    """The case's ``maxh`` and layer count, with the squeeze's defaults."""
    maxh = kw["maxh"] if kw["maxh"] is not None else (6.0 if kw["bc"] == "slip" else 3.0)
    layers = kw["layers"]
    if layers is None:
        full = max(3, math.ceil(kw["h0"] / (maxh / 2.0)))
        layers = max(2, math.ceil(full / 2)) if kw["symmetric"] else full
    return maxh, layers


def mesh_levels(case: Any, levels: int = 4, ratio: float = 2**0.5, *,
                finest: bool = False) -> list[dict[str, Any]]:  # fmt: skip
    """``maxh``, ``layers``, ``rim_maxh`` and the mesh size ``h`` of each level, coarsest first.

    The case's mesh is the coarsest level (refined by ``ratio^k``), or with ``finest`` the finest
    one (coarsened: ``maxh ratio^k`` and ``layers / ratio^k``, rounded up, at least 1). A rim
    size (``rim_maxh``, a graded mesh) scales with ``maxh``, so that every level is the same
    graded mesh refined uniformly; ``h`` stays the size away from the rim. An isotropic OCC mesh
    (``mesh_kind = "occ"`` without ``layers``) has ``h = maxh``; a layered or an anisotropic OCC
    one ``h = (maxh^2 height / layers)^(1/3)``.
    """
    if levels < 3:
        raise ValueError(f"levels must be at least 3 (an observed order needs three), got {levels}")
    if not ratio > 1.0:
        raise ValueError(f"ratio must exceed 1, got {ratio!r}")
    kw = case.simulate_kwargs()
    maxh0, layers0 = _default_mesh(kw)
    height = kw["h0"] / 2.0 if kw["symmetric"] else kw["h0"]
    isotropic = kw.get("mesh_kind", "layered") == "occ" and kw["layers"] is None
    rim0 = kw.get("rim_maxh")
    out = []
    for k in range(levels):
        j = k - (levels - 1) if finest else k
        maxh = maxh0 / ratio**j
        rim = None if rim0 is None else rim0 / ratio**j
        if isotropic:  # an isotropic unstructured mesh has no layers: maxh is its size
            out.append({"maxh": maxh, "layers": None, "rim_maxh": rim, "h": maxh})
            continue
        layers = max(1, math.ceil(layers0 * ratio**j - 1e-9))
        out.append({"maxh": maxh, "layers": layers, "rim_maxh": rim,
                    "h": (maxh**2 * height / layers) ** (1 / 3)})  # fmt: skip
    return out


def _quantities(r: Any) -> dict[str, Any]:
    ab = np.asarray(r.semi_axes)
    return {"force_initial": float(r.force_full_speed[0]), "force_final": float(r.force[-1]),
            "axis_ratio_final": float(ab[-1, 0] / ab[-1, 1]),
            "angle_final": float(np.nan_to_num(r.angle[-1])),
            "volume_final": float(r.volume[-1]), "force": np.asarray(r.force, dtype=float),
            "plate_crossing": r.info.get("plate_crossing")}


def _mesh_changes(level: dict[str, Any]) -> dict[str, Any]:
    """The case changes that build a level of :func:`mesh_levels`."""
    return {key: level[key] for key in ("maxh", "layers", "rim_maxh")}


def _run(case: Any, folder: Path, progress: bool, **changes: Any) -> dict[str, Any]:
    from fiberflow.fem import simulate

    kw = case.replace(out=folder, resume=True, progress=progress, **changes).simulate_kwargs()
    return _quantities(simulate(**kw))


def _estimates(h: Sequence[float], runs: list[dict[str, Any]],
               quantities: Sequence[str]) -> dict[str, ConvergenceEstimate]:  # fmt: skip
    out = {}
    for q in quantities:
        vals = [run[q] for run in runs]
        scale = float(np.max(np.abs(vals))) if np.size(vals) else 1.0
        atol = ANGLE_ATOL if q == "angle_final" else 1e-12 * scale
        out[q] = estimate_convergence(h, vals, atol=atol)
    return out


def converge(case: Any, out: str | Path, *, levels: int = 4, ratio: float = 2**0.5,
             time_levels: int = 3, quantities: Sequence[str] | None = None,
             progress: bool = False) -> ConvergenceStudy:  # fmt: skip
    """Run ``case`` on the mesh and step levels (module docstring) and estimate each quantity.

    ``out``: folder for the runs (``mesh_<k>/``, ``steps_<j>/``), ``convergence.json``,
    ``convergence.csv`` and a figure per quantity. ``quantities``: a subset of
    :data:`QUANTITIES` (default all).
    """
    quantities = tuple(quantities or QUANTITIES)
    bad = [q for q in quantities if q not in QUANTITIES]
    if bad:
        raise ValueError(f"unknown quantities {bad}; expected some of {list(QUANTITIES)}")
    if time_levels < 3 and time_levels != 0:  # checked before any run, as levels is
        raise ValueError(f"time_levels must be at least 3 (an observed order needs three) or 0 "
                         f"(mesh levels only), got {time_levels}")  # fmt: skip
    out = Path(out)
    mesh = mesh_levels(case, levels, ratio)
    runs = [_run(case, out / f"mesh_{k}", progress, **_mesh_changes(m))
            for k, m in enumerate(mesh)]  # fmt: skip
    for level, run in zip(mesh, runs, strict=True):
        level["plate_crossing"] = run["plate_crossing"]
    time = _time_study(case, out, runs[0], mesh[0], time_levels, quantities, progress)
    study = ConvergenceStudy(_estimates([m["h"] for m in mesh][::-1], runs[::-1], quantities),
                             time, mesh)  # fmt: skip
    _write(study, out)
    return study


def _time_study(case: Any, out: Path, coarsest: dict[str, Any], level: dict[str, Any],
                time_levels: int, quantities: Sequence[str],
                progress: bool) -> dict[str, ConvergenceEstimate]:  # fmt: skip
    """The step-size levels on the coarsest mesh (``coarsest``: its run at the case's step);
    none for ``time_levels = 0``."""
    if time_levels == 0:
        return {}
    kw = case.simulate_kwargs()
    n0 = kw["n_steps"] or math.ceil(kw["compression"] / (0.005 if kw["bc"] == "slip" else 0.01))
    steps = [n0 * 2**j for j in range(time_levels)]
    coarse = _mesh_changes(level)
    truns = [coarsest] + [_run(case, out / f"steps_{j}", progress, n_steps=n, **coarse)
                          for j, n in enumerate(steps[1:], start=1)]  # fmt: skip
    for tr, n in zip(truns, steps, strict=True):  # the force at the coarsest grid's states
        tr["force"] = tr["force"][:: n // n0]
    series = [q for q in quantities if q != "force"]
    return _estimates([kw["compression"] / n for n in steps][::-1], truns[::-1],
                      series + (["force"] if "force" in quantities else []))  # fmt: skip


def _write(study: ConvergenceStudy, out: Path) -> None:
    from fiberflow.fem.output import atomic_write_json

    atomic_write_json(out / "convergence.json", study.to_dict())
    with open(out / "convergence.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(["family", "quantity", "h", "values", "order", "estimate", "error",
                    "converged"])  # fmt: skip
        for family, est in (("mesh", study.mesh), ("time", study.time)):
            for q, e in est.items():
                if np.ndim(e.estimate) == 0:
                    w.writerow([family, q, list(e.h), list(np.asarray(e.values, float)), e.order,
                                e.estimate, e.error, e.converged])  # fmt: skip
    _plot(study, out)


def _plot(study: ConvergenceStudy, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for q, e in study.mesh.items():
        if np.ndim(e.estimate) != 0:
            continue
        fig, ax = plt.subplots(figsize=(4.5, 3.2))
        h, v = np.asarray(e.h), np.asarray(e.values, float)
        ax.plot(h, v, "o-", label="levels")
        ax.axhline(e.estimate, color="C3", lw=1, label="Richardson estimate")
        ax.axhspan(e.estimate - e.error, e.estimate + e.error, color="C3", alpha=0.15,
                   label="error bar")  # fmt: skip
        ax.set_xscale("log")
        ax.set_xlabel("mesh size h (mm)")
        ax.set_ylabel(q)
        ax.set_title(f"{q}: order {e.order:.2f}" + ("" if e.converged else " (not converged)"))
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"convergence_{q}.png", dpi=120)
        plt.close(fig)
