"""The paper's four finite-element squeeze runs (Sec. 4.2), shared by the Fig. 4, 5 and 6 studies.

Lubricated (slip plates, 50 % compression) and non-lubricated (no-slip, about 14 %), each with the
IISO and the tensorial model: a 6 mm x 60 mm cylinder, ``A0 = diag(0.81, 0.19, 0)`` rotated by
``pi/4`` about ``e3``, Folgar-Tucker ``xi = 1``, ``C_I = 0.01``, IBOF, ``R_s = 100``. Each run lives
in ``<reproduce out>/fem/<case>/`` and is reused by the other studies of the same reproduction (and
by a later ``--resume``) when its settings match.

Error bars: in the default mode each run also runs on two coarser meshes
(:func:`case_levels`, ratio ``sqrt(2)`` in ``maxh`` and in the layers, about +50 % cost) in
``fem/<case>_L1/`` and ``fem/<case>_L2/``; :func:`run_levels` returns the results per level for
the claims of :mod:`fiberflow.studies._errorbars`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.case import Case
from fiberflow.fem.squeeze import DEFAULT_NL_TOL
from fiberflow.orientation import paper_A0
from fiberflow.studies.base import SETTINGS, StudyUnavailable, level, write_json

ETA = 1.0e5  # Pa s, as fiberflow.analytic.lubricated.DEFAULT_ETA (unreadable in the OCR)
BETA = 99.0  # R_s = 100
H0, D0 = 6.0, 60.0


@dataclass(frozen=True)
class FemCase:
    """One FE run's settings (what decides whether a stored result can be reused)."""

    model: str
    bc: str
    compression: float
    maxh: float
    n_steps: int
    layers: int | None = None
    mesh_level: int = 0
    """0: the paper's mesh; ``k > 0``: coarsened by ``LEVEL_RATIO^k`` (:func:`case_levels`)."""

    @property
    def name(self) -> str:
        """Folder name, e.g. ``slip_iiso`` (``slip_iiso_L1`` for a coarser level)."""
        return f"{self.bc}_{self.model}" + (f"_L{self.mesh_level}" if self.mesh_level else "")


#: (bc, level) -> (compression, maxh, n_steps, layers). Slip with homogeneous A has a homogeneous
#: exact solution, so a coarse mesh is exact there; no-slip needs the shear layers resolved
#: (docs/theory.md section 5), which the quick level does not attempt: its no-slip IISO run must
#: fit the 5-minute budget (at maxh 6 / 3 layers its first step alone took 41 solves, 4 min on a
#: loaded 2-core machine). Full slip keeps a coarse mesh (exact anyway) and refines the step to
#: 0.5 %; full no-slip resolves the plates with 3 layers on the half thickness at 1 % per step.
SIZES: dict[tuple[str, str], tuple[float, float, int, int | None]] = {
    ("slip", "tiny"): (0.1, 30.0, 3, 1),
    ("slip", "quick"): (0.5, 10.0, 25, 1),
    ("slip", "full"): (0.5, 8.0, 100, 1),
    ("noslip", "tiny"): (0.05, 30.0, 3, 2),
    ("noslip", "quick"): (0.14, 15.0, 7, 2),
    ("noslip", "full"): (0.14, 6.0, 14, 3),
}


#: Nonlinear tolerance of the runs (relative change of the element rates; the squeeze's default).
#: Differences between mesh levels below it count as round-off in the error bars.
NL_TOL: dict[str, float] = DEFAULT_NL_TOL
#: Mesh levels per paper run in the default mode (the paper's mesh and two coarser ones) and
#: their ratio in ``maxh`` and in the layer count.
ERROR_LEVELS, LEVEL_RATIO = 3, 2**0.5


def case_for(model: str, bc: str, quick: bool) -> FemCase:
    """The paper's case at the current size level."""
    compression, maxh, n_steps, layers = SIZES[(bc, level(quick))]
    return FemCase(model, bc, compression, maxh, n_steps, layers)


def simulate_function() -> Callable[..., Any]:
    """``fiberflow.fem.squeeze.simulate``, or :class:`StudyUnavailable` saying why not."""
    try:
        from fiberflow.fem.squeeze import simulate
    except ImportError as exc:
        raise StudyUnavailable(f"fem not available ({exc})") from exc
    return simulate


def fe_case(case: FemCase, out: Path) -> Case:
    """The :class:`fiberflow.case.Case` of one paper run, writing to ``out``."""
    return Case.from_kwargs(
        "squeeze", A0=paper_A0(), model=case.model, beta=BETA, eta=ETA,
        compression=case.compression, bc=case.bc, maxh=case.maxh, n_steps=case.n_steps,
        layers=case.layers, h0=H0, r0=D0 / 2.0, xi=1.0, Ci=0.01, closure="IBOF", out=out,
        nl_tol=NL_TOL[case.bc],
        resume=SETTINGS.resume, progress=SETTINGS.progress,
        overwrite=True,  # the study decides what to reuse (run_case); its folders are its own
    )  # fmt: skip


def _stored(folder: Path, case: FemCase) -> dict[str, Any] | None:
    res, meta = folder / "results.json", folder / "fiberflow_case.json"
    if not (res.exists() and meta.exists()):
        return None
    try:
        stored = {"mesh_level": 0} | json.loads(meta.read_text())["case"]  # runs before levels
        if stored != asdict(case):
            return None
        data = json.loads(res.read_text())
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return data if data.get("complete", True) else None


class FemRunError(RuntimeError):
    """An FE case ``name`` that already failed in this run (not re-run by the next study);
    ``reason`` is the first failure's message."""

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"{name} failed earlier in this run: {reason}")
        self.reason = reason


def _memo(kind: str) -> dict[Any, Any]:
    """Per-run record (reset for every ``reproduce``) of FE cases ``"done"`` or ``"failed"``."""
    return SETTINGS.memo.setdefault(f"fem-{kind}", {})


def run_case(root: Path, case: FemCase) -> dict[str, Any]:
    """Run (or reuse) one FE case in ``root/fem/<case.name>``; return its ``results.json``.

    A stored result with the same settings is reused when it was computed earlier in this run, or
    with ``--resume``; a case that failed earlier in this run is not run again
    (:class:`FemRunError`).
    """
    folder = Path(root) / "fem" / case.name
    key = (str(folder.resolve()), case)
    reusable = SETTINGS.resume or key in _memo("done")
    stored = _stored(folder, case) if reusable else None
    if stored is not None:
        return stored
    simulate = simulate_function()
    kwargs = fe_case(case, folder).simulate_kwargs()
    if key in _memo("failed"):
        raise FemRunError(case.name, _memo("failed")[key])
    try:
        simulate(**kwargs)
    except Exception as exc:
        _memo("failed")[key] = f"{type(exc).__name__}: {exc}"
        raise
    _memo("done")[key] = True
    write_json(folder / "fiberflow_case.json", {"case": asdict(case), "kwargs": sorted(kwargs)})
    return json.loads((folder / "results.json").read_text())


def series(results: dict[str, Any], key: str) -> np.ndarray:
    """A results.json entry as an array; ``KeyError`` naming what is there if it is missing."""
    if key not in results:
        raise KeyError(f"results.json has no {key!r}; it has {sorted(results)}")
    return np.asarray(results[key], dtype=float)


def aspect(results: dict[str, Any]) -> np.ndarray:
    """Midplane major/minor semi-axis ratio at every output step."""
    ax = series(results, "semi_axes_mid")
    return np.max(ax, axis=-1) / np.min(ax, axis=-1)


def contour(results: dict[str, Any], k: int, n: int = 181) -> np.ndarray:
    """Midplane contour ``(n, 2)`` at output step ``k``: the FE outline (``outline_mid``, the rim
    vertices ordered by angle) if stored, else the ellipse of ``semi_axes_mid``, ``angle_mid``."""
    if results.get("outline_mid"):
        c = np.asarray(results["outline_mid"][k], dtype=float)
        return np.vstack([c, c[:1]])
    a, b = series(results, "semi_axes_mid")[k]
    ang = float(np.nan_to_num(series(results, "angle_mid")[k])) if "angle_mid" in results else 0.0
    t = np.linspace(0.0, 2.0 * np.pi, n)
    x, y = a * np.cos(t), b * np.sin(t)
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([c * x - s * y, s * x + c * y], axis=-1)


def vtk_files(root: Path, case: FemCase) -> list[Path]:
    """The ParaView series files (``.pvd``) of a case; the ``.vtu`` files sit next to them."""
    return sorted((Path(root) / "fem" / case.name).glob("**/*.pvd"))


def run_cases(root: Path, cases: dict[Any, FemCase]) -> tuple[dict[Any, dict], list[str]]:
    """Run several cases; return the results of those that ran and a traceback per failure.

    :class:`StudyUnavailable` (no FE at all) propagates: nothing can run then.
    """
    import traceback

    results, errors = {}, []
    for key, case in cases.items():
        try:
            results[key] = run_case(root, case)
        except StudyUnavailable:
            raise
        except Exception as exc:  # noqa: BLE001 - reported by the study, the others still run
            errors.append(
                f"FE case {case.name}: {type(exc).__name__}: {exc}\n" + traceback.format_exc()
            )
    return results, errors


def case_levels(case: FemCase, levels: int = ERROR_LEVELS) -> list[tuple[FemCase, float]]:
    """``case`` on ``levels`` meshes with their mesh sizes ``h``, the paper's (finest) first.

    :func:`fiberflow.verify.mesh_levels` with ``finest=True``: ``maxh LEVEL_RATIO^k`` and
    ``layers / LEVEL_RATIO^k`` rounded up, ``h = (maxh^2 dz)^(1/3)``. One level: just ``case``.
    """
    from fiberflow.verify.converge import mesh_levels

    lv = mesh_levels(fe_case(case, Path(".")), max(levels, 3), LEVEL_RATIO, finest=True)[::-1]
    return [(replace(case, maxh=m["maxh"], layers=m["layers"], mesh_level=k), float(m["h"]))
            for k, m in enumerate(lv[:levels])]  # fmt: skip


def error_levels(quick: bool) -> int:
    """Mesh levels per run: :data:`ERROR_LEVELS` in the default mode, 1 with ``--quick``."""
    return 1 if quick else ERROR_LEVELS


@dataclass
class LevelRuns:
    """What :func:`run_levels` gives: per case key, the results and mesh sizes of its levels
    (finest first; the paper run alone when a coarser level failed), why a coarser level failed
    (``failed``, one line, and ``details``, the whole message: its claims are then unconverged,
    not errored) and a traceback per failed paper run (``errors``: the study is ERRORED)."""

    results: dict[Any, list[dict]]
    h: dict[Any, list[float]]
    failed: dict[Any, str]
    errors: list[str]
    details: dict[Any, str] = field(default_factory=dict)

    def failure(self, *keys: Any) -> str:
        """The coarser-level failures of ``keys``, joined (empty when none failed)."""
        return "; ".join(self.failed[k] for k in keys if k in self.failed)


#: What the no-slip FE claims leave out (docs/numerics.md section 9, the axisymmetric reference).
NO_PLATE_CONTACT = ("no-slip plates: the squeeze has no contact between the free surface and the "
                    "plates, and where the free surface next to the rim reaches a plate it passes "
                    "through it; in the axisymmetric reference, on its meshes that do not "
                    "tangle, sticking contact raises the force by about 1 % at 7 % and 7.5 % at "
                    "14 % compression for a Newtonian charge and by 0.1-0.3 % for a tensorial "
                    "one started planar isotropic (docs/numerics.md, section 9; the case key "
                    "plate_contact = true adds the contact)")  # fmt: skip


def crossing_notes(runs: LevelRuns, noslip: bool) -> list[str]:
    """:data:`NO_PLATE_CONTACT` for runs with ``noslip`` plates, then a note per case whose run
    on some mesh level passed through a plate plane (``info.plate_crossing`` of results.json)."""
    notes = [NO_PLATE_CONTACT] if noslip and runs.results else []
    for key, levels in runs.results.items():
        first = [c for r in levels if (c := r.get("info", {}).get("plate_crossing")) is not None]
        if first:
            name = "/".join(key) if isinstance(key, tuple) else str(key)
            notes.append(f"{name}: the free surface passed through a plate from compression "
                         f"{min(first):.3g} on (on {len(first)} of {len(levels)} mesh levels); "
                         "the squeeze has no plate contact, so the later states miss the material "
                         "that would stick to the plate")  # fmt: skip
    return notes


def run_levels(root: Path, cases: dict[Any, FemCase], levels: int) -> LevelRuns:
    """Run every case on its :func:`case_levels` (:class:`LevelRuns`).

    :class:`StudyUnavailable` (no FE at all) propagates.
    """
    import traceback

    out = LevelRuns({}, {}, {}, [], {})
    for key, case in cases.items():
        lv = case_levels(case, levels)
        got = []
        for c, _ in lv:
            try:
                got.append(run_case(root, c))
            except StudyUnavailable:
                raise
            except Exception as exc:  # noqa: BLE001 - reported, the other cases still run
                msg = f"FE case {c.name}: {type(exc).__name__}: {exc}"
                if c.mesh_level == 0:
                    out.errors.append(msg + "\n" + traceback.format_exc())
                    break
                why = (exc.reason if isinstance(exc, FemRunError)
                       else f"{type(exc).__name__}: {exc}")  # fmt: skip
                short = f"{c.name}: {why.split(' (')[0]}"
                out.failed[key] = short if len(short) <= 120 else short[:117] + "..."
                out.details[key] = msg
                break
        if not got:
            continue
        out.results[key] = got if len(got) == len(lv) else got[:1]
        out.h[key] = [h for _, h in lv][: len(out.results[key])]
    return out
