"""One study per figure or result of the paper, and the registry that ``fiberflow reproduce`` runs.

Each study module exposes ``run(out: Path, quick: bool) -> StudyResult``; see
:mod:`fiberflow.studies.base`.
"""
