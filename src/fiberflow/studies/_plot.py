"""Matplotlib set-up shared by the studies (headless backend, consistent style)."""

from __future__ import annotations

from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 100, "font.size": 9, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def analytic_figure(name: str, out: Any) -> list[Any] | None:
    """Call ``fiberflow.studies.analytic_figures.<name>(out)`` if that module provides it.

    Returns the files it wrote (figures and their data), or ``None`` when the function does not
    exist, so that a study can fall back to its own plot. Split them with :func:`split_files`.
    """
    from pathlib import Path

    try:
        from fiberflow.studies import analytic_figures
    except ImportError:
        return None
    fn = getattr(analytic_figures, name, None)
    if fn is None:
        return None
    before = set(Path(out).glob("*"))
    paths = set(_paths_in(fn(out))) | (set(Path(out).glob("*")) - before)
    return sorted(p for p in paths if p.suffix in (".png", ".pdf", ".csv", ".json"))


def split_files(files: list[Any] | None) -> tuple[list[Any], list[Any]]:
    """``(figures, data)``: PNG/PDF files and the rest."""
    files = files or []
    figs = [f for f in files if f.suffix in (".png", ".pdf")]
    return figs, [f for f in files if f not in figs]


def _paths_in(ret: Any) -> list[Any]:
    from pathlib import Path

    if ret is None:
        return []
    if isinstance(ret, str | Path):
        return [Path(ret)]
    if isinstance(ret, dict):
        ret = ret.get("figures", list(ret.values()))
    if hasattr(ret, "figures"):
        ret = ret.figures
    try:
        return [Path(p) for p in ret if isinstance(p, str | Path)]
    except TypeError:
        return []
