"""The parallel runner of ``fiberflow reproduce`` (studies/registry.py): worker processes give the
outcomes, claims and callbacks of the in-process run, in registry order; groups stay together;
thread counts are split between the workers; a failed worker makes its studies ERRORED."""

from __future__ import annotations

import os
from concurrent.futures import Future
from pathlib import Path

import pytest

from fiberflow.studies import registry
from fiberflow.studies.base import ERRORED

#: Closed-form studies at the tiny size: a few seconds each, no FE.
NAMES = ["fig2", "noslip", "fig8", "appendix"]


def _summary(outcomes: list) -> list[tuple]:
    return [(o.name, o.status, [(c.name, c.held, c.to_dict()["numbers"]) for c in o.claims])
            for o in outcomes]  # fmt: skip


def test_parallel_run_gives_the_outcomes_and_callbacks_of_the_serial_run(tmp_path: Path) -> None:
    calls: dict[int, list[str]] = {1: [], 2: []}
    runs = {}
    for jobs in (1, 2):
        runs[jobs] = registry.run_all(
            tmp_path / f"j{jobs}", True, names=NAMES, tiny=True, jobs=jobs,
            on_start=lambda s, j=jobs: calls[j].append(f"start {s.name}"),
            on_done=lambda o, j=jobs: calls[j].append(f"done {o.name}"),
        )  # fmt: skip
    # the claims are computed from closed forms by the same code: equal numbers, not just close
    assert _summary(runs[2]) == _summary(runs[1])
    assert [o.name for o in runs[2]] == NAMES
    assert calls[2] == calls[1] == [f"{w} {n}" for n in NAMES for w in ("start", "done")]
    for o in runs[2]:
        assert all(Path(f).exists() for f in o.result.data + o.result.figures), o.name


def test_groups_stay_together_in_registry_order() -> None:
    chains = registry._chains(registry.select(None, extras=True))
    names = [[s.name for s in c] for c in chains]
    assert ["fig4", "fig5", "fig6"] in names
    assert sum(len(c) for c in names) == len(registry.STUDIES)
    assert all(len(c) == 1 for c in names if c[0] not in ("fig4",))


def test_worker_threads_split_the_cores_and_keep_the_users_setting(monkeypatch) -> None:
    monkeypatch.setattr(registry, "cpu_count", lambda: 8)
    for k in registry.THREAD_VARIABLES:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    with registry._worker_threads(2):
        assert os.environ["OPENBLAS_NUM_THREADS"] == "4" and os.environ["NGS_NUM_THREADS"] == "4"
        assert os.environ["MKL_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["MKL_NUM_THREADS"] == "3"
    with registry._worker_threads(16):  # more workers than cores: one thread each, not zero
        assert os.environ["OMP_NUM_THREADS"] == "1"


def test_a_failed_worker_makes_its_studies_errored() -> None:
    chain = [registry.BY_NAME["fig4"], registry.BY_NAME["fig5"]]
    f: Future = Future()
    f.set_exception(RuntimeError("A process in the process pool was terminated abruptly"))
    done: dict = {}
    registry._collect(f, chain, done)
    assert [done[n].status for n in ("fig4", "fig5")] == [ERRORED, ERRORED]
    assert "worker process failed: RuntimeError: A process" in done["fig4"].error


def test_jobs_below_one_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="jobs = 0"):
        registry.run_all(tmp_path, True, names=["fig8"], tiny=True, jobs=0)


def test_cli_refuses_jobs_zero(capsys) -> None:
    from fiberflow.cli import main

    with pytest.raises(SystemExit) as info:
        main(["reproduce", "--jobs", "0"])
    assert info.value.code == 2
    assert "'0' is not a whole number >= 1" in capsys.readouterr().err
