"""Fig. 4: lubricated squeeze (slip plates, 50 %), FE contours seen from above."""

from __future__ import annotations

from pathlib import Path

from fiberflow.studies._contours import contour_study
from fiberflow.studies.base import StudyResult


def run(out: Path, quick: bool) -> StudyResult:
    """IISO contours over the compression and the tensorial final contour, lubricated plates."""
    return contour_study(out, quick, "slip", "fig4")
