"""Building blocks shared by the studies: claims, study results, atomic output writers."""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Claim:
    """A checkable statement of the paper and the numbers that decide it.

    ``numbers`` maps a label to the value that was measured; ``tolerance`` says what counts as
    "holds" in words or as a number; ``held`` is the verdict. Finite-element claims also carry
    ``error_bars`` (per number label: value, estimate, error, order, converged, reason) and a
    ``status`` (``"held"``, ``"failed"``, ``"unconverged"`` or ``"undecided"``,
    :mod:`fiberflow.studies._errorbars`); without one the status follows ``held``.
    """

    name: str
    reference: str
    statement: str
    numbers: Mapping[str, Any]
    tolerance: str
    held: bool
    status: str = ""
    error_bars: Mapping[str, Any] | None = None

    @property
    def verdict(self) -> str:
        """``status``, or ``"held"`` / ``"failed"`` from ``held`` when there is none."""
        return self.status or ("held" if self.held else "failed")

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly view of the claim."""
        return {
            "name": self.name,
            "reference": self.reference,
            "statement": self.statement,
            "numbers": {k: _jsonable(v) for k, v in self.numbers.items()},
            "tolerance": self.tolerance,
            "held": bool(self.held),
            "status": self.verdict,
            "error_bars": None if self.error_bars is None else _jsonable(self.error_bars),
        }


@dataclass
class StudyResult:
    """What a study returns: its data files, figure files, claims and free-text notes."""

    data: list[Path] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    """Parts of the study that crashed (the study is then ERRORED, its other claims still shown)."""


class StudyUnavailable(RuntimeError):
    """Raised by a study whose prerequisites (e.g. the FE module) are not installed yet."""


#: Outcome statuses of a study run; ``unconverged`` and ``undecided`` come from FE claims decided
#: within their error bars (:mod:`fiberflow.studies._errorbars`).
OK, FAILED, ERRORED = "ok", "failed", "errored"
UNCONVERGED, UNDECIDED = "unconverged", "undecided"
#: Statuses from worst to best (``ok`` last).
RANK = (ERRORED, FAILED, UNCONVERGED, UNDECIDED, OK)


def worst(statuses: Iterable[str]) -> str:
    """The worst of ``statuses`` by :data:`RANK` (a claim's ``held`` counts as ``ok``)."""
    found = set(statuses)
    return next((s for s in RANK if s in found), OK)


@dataclass
class StudyOutcome:
    """One study's run: its result (``None`` if it errored), status, error text and wall time."""

    name: str
    title: str
    reference: str
    status: str
    wall_s: float
    result: StudyResult | None = None
    error: str | None = None
    traceback: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def claims(self) -> list[Claim]:
        """The study's claims (empty if it errored)."""
        return list(self.result.claims) if self.result else []


@dataclass
class Settings:
    """Run-wide switches the studies read.

    ``tiny``: test hook, smallest sizes; ``resume``: continue FE runs from their checkpoints;
    ``progress``: let long computations show a progress bar.
    """

    tiny: bool = False
    resume: bool = False
    progress: bool = False
    memo: dict = field(default_factory=dict)
    """Per-run scratch space (e.g. FE runs finished or failed in this run); reset by settings()."""


SETTINGS = Settings()


@contextlib.contextmanager
def settings(
    *, tiny: bool = False, resume: bool = False, progress: bool = False
) -> Iterator[Settings]:
    """Set :data:`SETTINGS` for the duration of a ``with`` block."""
    old = (SETTINGS.tiny, SETTINGS.resume, SETTINGS.progress, SETTINGS.memo)
    SETTINGS.tiny, SETTINGS.resume, SETTINGS.progress = tiny, resume, progress
    SETTINGS.memo = {}
    try:
        yield SETTINGS
    finally:
        SETTINGS.tiny, SETTINGS.resume, SETTINGS.progress, SETTINGS.memo = old


def level(quick: bool) -> str:
    """``"tiny"``, ``"quick"`` or ``"full"``: the size a study should run at."""
    if SETTINGS.tiny:
        return "tiny"
    return "quick" if quick else "full"


def close(a: float, b: float, rtol: float, atol: float = 0.0) -> bool:
    """``|a - b| <= atol + rtol |b|`` with NaN counted as not close."""
    return bool(abs(a - b) <= atol + rtol * abs(b))


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, Path):
        return str(v)
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    return v


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def _tmp_for(path: Path) -> Path:
    """A temporary file next to ``path`` with the permissions a plain ``open`` would give."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    os.chmod(tmp, _FILE_MODE)
    return Path(tmp)


def write_text(path: Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temporary file in the same folder, os.replace)."""
    path = Path(path)
    tmp = _tmp_for(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_json(path: Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically; numpy arrays and scalars are converted."""
    return write_text(Path(path), json.dumps(_jsonable(obj), indent=2) + "\n")


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV table atomically."""
    path = Path(path)
    tmp = _tmp_for(path)
    try:
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in rows:
                w.writerow([_fmt(x) for x in row])
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _fmt(x: Any) -> Any:
    if isinstance(x, float | np.floating):
        return f"{float(x):.10g}"
    return x


def save_figure(fig: Any, stem: Path, formats: Sequence[str] = ("png", "pdf")) -> list[Path]:
    """Save a matplotlib figure as ``stem.png`` and ``stem.pdf`` atomically; close it."""
    import matplotlib.pyplot as plt

    stem = Path(stem)
    paths = []
    for ext in formats:
        path = stem.with_suffix(f".{ext}")
        tmp = _tmp_for(path)
        try:
            fig.savefig(tmp, format=ext, dpi=130, bbox_inches="tight")
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        paths.append(path)
    plt.close(fig)
    return paths
