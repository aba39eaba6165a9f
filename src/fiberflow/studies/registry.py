"""The registry of studies and the runner behind ``fiberflow reproduce``.

Each entry names a module ``fiberflow.studies.<name>`` with ``run(out, quick) -> StudyResult``. The
runner gives every study its own folder ``out/<name>``, times it, and never lets one study stop the
others: an exception becomes an ERRORED outcome with its traceback; a missing component
(:class:`~fiberflow.studies.base.StudyUnavailable`, or an ``ImportError``) becomes ERRORED with a
one-line reason. Ctrl-C is not swallowed: it propagates after the outcomes so far are recorded.

With ``jobs > 1`` the studies run in that many worker processes (:func:`run_all`): the studies of
one :attr:`Study.group` (they share the FE runs of this run) run in order in one worker; the
paper's studies start first, then the extra ones, costliest first (:attr:`Study.cost`). The
outcomes and the ``on_start`` / ``on_done`` calls come in registry order whatever order the
workers finish in, so the output is that of ``jobs = 1``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import signal
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from fiberflow.studies import base
from fiberflow.studies.base import ERRORED, StudyOutcome, StudyResult, StudyUnavailable


@dataclass(frozen=True)
class Study:
    """A registered study: short name, title, where it is in the paper, whether it needs the FE."""

    name: str
    title: str
    reference: str
    fem: bool = False
    extra: bool = False
    """Beyond the paper's figures (Sec. 6 follow-ups): in the default mode, or with ``--only`` /
    ``--extras``; not in ``--quick`` alone."""
    cost: float = 1.0
    """Rough CPU seconds in the default mode: the parallel runner starts costly extras first."""
    group: str = ""
    """Studies with the same non-empty group reuse each other's FE runs (``SETTINGS.memo``): in
    parallel they run in registry order in one worker process."""

    def load(self) -> Callable[..., StudyResult]:
        """Import ``fiberflow.studies.<name>`` and return its ``run``."""
        return importlib.import_module(f"fiberflow.studies.{self.name}").run


#: ``cost``: CPU seconds of each study in the default mode on this project's 2-core machine
#: (``fiberflow reproduce``; rounded, for scheduling only).
STUDIES: tuple[Study, ...] = (
    Study("fig2", "Through-thickness velocity profiles of Ericsson's ansatz", "Fig. 2, eqs. 13-15",
          cost=2),
    Study("lubricated", "Lubricated squeeze flow, closed form", "Sec. 4.1, eqs. 11-12", cost=9),
    Study("noslip", "Non-lubricated squeeze flow, Ericsson's model", "Sec. 4.1, eqs. 13-21"),
    Study("fig8", "Center-gated disk: stretching kernel vs perturbation", "Sec. 5, eq. 25, Fig. 8"),
    Study("appendix", "Center-gated disk: the perturbation implies a vortex",
          "Appendix, eqs. 26-31"),
    Study("fig4", "FE lubricated squeeze: contours seen from above", "Sec. 4.2, Fig. 4", fem=True,
          cost=24, group="paper-fe"),
    Study("fig5", "FE non-lubricated squeeze: contours seen from above", "Sec. 4.2, Fig. 5",
          fem=True, cost=41, group="paper-fe"),
    Study("fig6", "FE compression force, both models and both BCs", "Sec. 4.2, Fig. 6", fem=True,
          group="paper-fe"),
    Study("disk", "Constant-gap center-gated disk, isotropic inflow (issue #6)",
          "Sec. 6, verification cases", fem=True, extra=True, cost=90),
    Study("artifacts", "Numerical practices that make IISO squeeze elliptical (issue #7)",
          "Sec. 6, discussion", fem=True, extra=True, cost=130),
    Study("surrogates", "Scalar surrogates against the tensorial model (issue #18)",
          "Secs. 1.1 and 6", extra=True, cost=70),
    Study("cavity",
          "A rectangular charge filling a rectangular cavity: IISO vs tensorial (issue 12)",
          "Sec. 4.1, Fig. 6; mold side walls", fem=True, extra=True, cost=20),
    Study("closures",
          "How much the closure matters: closures against the closure-free ODF (issue #14)",
          "Secs. 4.1, 4.2, 6 and eq. 22", fem=True, extra=True, cost=60),
)  # fmt: skip

BY_NAME: dict[str, Study] = {s.name: s for s in STUDIES}


def select(names: Sequence[str] | None, extras: bool = False) -> list[Study]:
    """The studies to run, in registry order; raise ``ValueError`` naming an unknown one.

    Without ``names``: the paper's studies, plus the extra ones if ``extras``.
    """
    if not names:
        return [s for s in STUDIES if extras or not s.extra]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise ValueError(f"unknown study {unknown[0]!r}; known: {', '.join(BY_NAME)}")
    return [s for s in STUDIES if s.name in names]


def _status(result: StudyResult) -> str:
    """``errored``, else the worst of the claims' verdicts (``ok`` when all held)."""
    if result.errors:
        return ERRORED
    return base.worst(c.verdict for c in result.claims)


def run_study(study: Study, out: Path, quick: bool) -> StudyOutcome:
    """Run one study in ``out/<name>``; every exception but Ctrl-C becomes an ERRORED outcome."""
    t0 = time.perf_counter()
    folder = Path(out) / study.name

    def outcome(status: str, **kw: object) -> StudyOutcome:
        return StudyOutcome(
            study.name, study.title, study.reference, status, time.perf_counter() - t0, **kw
        )  # type: ignore[arg-type]

    try:
        folder.mkdir(parents=True, exist_ok=True)
        result = study.load()(folder, quick)
    except (StudyUnavailable, ImportError) as exc:
        return outcome(ERRORED, error=f"unavailable: {exc}", traceback=traceback.format_exc())
    except Exception as exc:  # noqa: BLE001 - a crashing study is reported, the others still run
        return outcome(
            ERRORED, error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
    errors = "; ".join(e.splitlines()[0] for e in result.errors) or None
    return outcome(
        _status(result), result=result, error=errors, traceback="\n\n".join(result.errors) or None
    )


def run_all(
    out: Path,
    quick: bool,
    *,
    names: Sequence[str] | None = None,
    extras: bool = False,
    tiny: bool = False,
    resume: bool = False,
    on_start: Callable[[Study], None] | None = None,
    on_done: Callable[[StudyOutcome], None] | None = None,
    progress: bool = False,
    outcomes: list[StudyOutcome] | None = None,
    jobs: int = 1,
) -> list[StudyOutcome]:
    """Run the selected studies and return their outcomes, in registry order.

    ``tiny`` (a test hook) runs the same code with the smallest sizes that still exercise it;
    ``resume`` lets the FE studies continue from their checkpoints and reuse finished runs.
    Outcomes are appended to ``outcomes`` as they finish, so that a caller catching Ctrl-C keeps
    the ones completed so far. ``jobs > 1``: that many worker processes (:func:`_run_parallel`;
    no progress bars there, two would overwrite each other).
    """
    if jobs < 1:
        raise ValueError(f"jobs = {jobs!r}: expected a whole number >= 1")
    outcomes = [] if outcomes is None else outcomes
    studies = select(names, extras)
    chains = _chains(studies)
    if jobs > 1 and len(chains) > 1:
        _run_parallel(studies, chains, out, quick, (tiny, resume), min(jobs, len(chains)),
                      (on_start, on_done), outcomes)  # fmt: skip
        return outcomes
    with base.settings(tiny=tiny, resume=resume, progress=progress):
        for study in studies:
            if on_start:
                on_start(study)
            outcome = run_study(study, out, quick)
            outcomes.append(outcome)
            if on_done:
                on_done(outcome)
    return outcomes


def _chains(studies: Sequence[Study]) -> list[list[Study]]:
    """The studies as units of work: one per study, the members of a group together in order."""
    chains: dict[str, list[Study]] = {}
    for s in studies:
        chains.setdefault(s.group or f"study:{s.name}", []).append(s)
    return list(chains.values())


def _run_chain(chain: list[Study], out: Path, quick: bool, tiny: bool,
               resume: bool) -> list[StudyOutcome]:  # fmt: skip
    """A worker's unit: the studies of one chain in order, sharing one run's settings."""
    with base.settings(tiny=tiny, resume=resume, progress=False):
        return [run_study(s, out, quick) for s in chain]


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which ends them (their FE runs checkpoint per step)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


#: Thread pools a worker must size to its share of the cores (BLAS, MKL/PARDISO, OpenMP, NGSolve).
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS",
                    "NGS_NUM_THREADS")  # fmt: skip


def cpu_count() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _worker_threads(jobs: int) -> Iterator[None]:
    """Give each of ``jobs`` workers ``cores // jobs`` threads (at least 1) through the
    environment the workers inherit; a variable the user set is kept."""
    n = str(max(1, cpu_count() // jobs))
    old = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    for k in THREAD_VARIABLES:
        os.environ.setdefault(k, n)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_parallel(
    order: list[Study],
    chains: list[list[Study]],
    out: Path,
    quick: bool,
    flags: tuple[bool, bool],
    jobs: int,
    callbacks: tuple[Callable[[Study], None] | None, Callable[[StudyOutcome], None] | None],
    outcomes: list[StudyOutcome],
) -> None:
    """Run ``chains`` in ``jobs`` spawned worker processes (the paper's first, then the extra
    ones costliest first: their cost dominates, a balanced end matters); report in the order
    of ``order`` (the registry's). A worker that dies makes its studies ERRORED; Ctrl-C ends the
    workers, appends the outcomes finished so far (in that order) and propagates."""
    import multiprocessing
    from concurrent.futures import Future, ProcessPoolExecutor, wait

    on_start, on_done = callbacks
    # the paper's studies first (their lines print early), then the extra ones costliest first
    by_cost = sorted(chains, key=lambda c: (any(s.extra for s in c), -sum(s.cost for s in c)))
    ctx = multiprocessing.get_context("spawn")  # no fork of a process that has threads
    done: dict[str, StudyOutcome] = {}
    with _worker_threads(jobs):
        pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_ignore_sigint)
    futures: dict[str, Future] = {}
    try:
        for chain in by_cost:
            f = pool.submit(_run_chain, chain, out, quick, *flags)
            futures.update({s.name: f for s in chain})
        for study in order:
            f = futures[study.name]
            while not f.done():  # a short wait keeps Ctrl-C responsive
                wait([f], timeout=0.5)
            _collect(f, [s for s in order if futures[s.name] is f], done)
            if on_start:
                on_start(study)
            outcomes.append(done[study.name])
            if on_done:
                on_done(done[study.name])
    except KeyboardInterrupt:
        for f in set(futures.values()):
            if f.done():
                _collect(f, [s for s in order if futures[s.name] is f], done)
        released = {o.name for o in outcomes}
        outcomes += [done[s.name] for s in order if s.name in done and s.name not in released]
        for p in list(getattr(pool, "_processes", {}).values()):
            p.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _collect(f: object, chain: list[Study], done: dict[str, StudyOutcome]) -> None:
    """The outcomes of a finished chain into ``done``; ERRORED ones if its worker failed."""
    if chain[0].name in done:
        return
    try:
        results = f.result()  # type: ignore[attr-defined]
    except Exception as exc:  # noqa: BLE001 - a worker that died (e.g. a crash in a solver)
        tb = traceback.format_exc()
        results = [StudyOutcome(s.name, s.title, s.reference, ERRORED, 0.0,
                                error=f"worker process failed: {type(exc).__name__}: {exc}",
                                traceback=tb) for s in chain]  # fmt: skip
    done.update({o.name: o for o in results})
