"""The report: every claim listed with its numbers and verdict, failures and crashes never hidden,
the HTML self-contained."""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import pytest

from fiberflow.report import StudyOutcome, verdict, write_report
from fiberflow.studies import registry
from fiberflow.studies.base import Claim, StudyResult, save_figure

#: The claims the paper makes that the closed-form studies must name (issue #5).
ANALYTIC_CLAIMS = (
    "lub-iiso-circular", "lub-tensorial-elliptic", "lub-iiso-higher-force",
    "noslip-iiso-independent", "noslip-tensorial-depends", "noslip-iiso-circular",
    "noslip-tensorial-elliptic", "noslip-iiso-higher-force", "cgd-eq25", "cgd-constant-at-2",
    "cgd-ratio-inverts", "appendix-vortex", "fig2-ansatz", "fig2-limits",
)  # fmt: skip


def _png(tmp: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(1, 1))
    ax.plot([0, 1], [0, 1])
    return save_figure(fig, tmp / "tiny")


def _claim(name: str, held: bool) -> Claim:
    return Claim(
        name, "Sec. 9", f"statement of {name}", {"x | y": 1.5, "v": [1.0, 2.0]}, "<= 1", held
    )


def _outcomes(tmp: Path) -> list[StudyOutcome]:
    ok = StudyOutcome(
        "good",
        "Good",
        "Fig. 1",
        "ok",
        0.1,
        StudyResult(figures=_png(tmp), claims=[_claim("c-held", True)]),
    )
    bad = StudyOutcome(
        "bad", "Bad", "Fig. 2", "failed", 0.2, StudyResult(claims=[_claim("c-failed", False)])
    )
    err = StudyOutcome(
        "boom",
        "Boom",
        "Fig. 3",
        "errored",
        0.3,
        error="RuntimeError: kaput",
        traceback="Traceback (most recent call last):\n  RuntimeError: kaput",
    )
    return [ok, bad, err]


def test_report_lists_failed_and_errored(tmp_path: Path) -> None:
    outcomes = _outcomes(tmp_path)
    files = write_report(outcomes, tmp_path, {"mode": "test"})
    assert [f.name for f in files] == ["report.md", "report.html", "claims.json"]
    md = (tmp_path / "report.md").read_text()
    assert "c-held" in md and "c-failed" in md and "NO (failed)" in md
    assert "ERRORED" in md and "RuntimeError: kaput" in md and "Traceback" in md
    assert "x \\| y" in md  # pipes escaped inside the Markdown table
    data = json.loads((tmp_path / "claims.json").read_text())
    assert data["verdict"] == "errored" == verdict(outcomes)
    assert [s["status"] for s in data["studies"]] == ["ok", "failed", "errored"]


def test_html_is_self_contained(tmp_path: Path) -> None:
    write_report(_outcomes(tmp_path), tmp_path, {"mode": "test"})
    html = (tmp_path / "report.html").read_text()
    assert "data:image/png;base64," in html
    for external in ("<link", "<script src", 'src="http', "src='http", 'src="tiny'):
        assert external not in html
    assert "c-failed" in html and "NO (failed)" in html and "kaput" in html


def test_verdict() -> None:
    ok = StudyOutcome("a", "A", "r", "ok", 0.0)
    failed = StudyOutcome("b", "B", "r", "failed", 0.0)
    assert verdict([ok]) == "ok" and verdict([ok, failed]) == "failed"


def test_crashing_study_is_errored_and_others_still_run(tmp_path: Path, monkeypatch) -> None:
    mod = types.ModuleType("fiberflow.studies.boom")

    def run(out: Path, quick: bool) -> StudyResult:
        raise ZeroDivisionError("boom happened")

    mod.run = run
    monkeypatch.setitem(sys.modules, "fiberflow.studies.boom", mod)
    boom = registry.Study("boom", "Boom", "nowhere")
    monkeypatch.setattr(registry, "STUDIES", (boom, registry.BY_NAME["fig8"]))
    monkeypatch.setattr(registry, "BY_NAME", {"boom": boom, "fig8": registry.BY_NAME["fig8"]})
    outcomes = registry.run_all(tmp_path, True, tiny=True)
    assert [o.status for o in outcomes] == ["errored", "ok"]
    assert "ZeroDivisionError: boom happened" in outcomes[0].error
    assert "Traceback" in outcomes[0].traceback


def test_unknown_study_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown study 'fig99'"):
        registry.select(["fig99"])


def test_report_names_every_analytic_claim(tmp_path: Path) -> None:
    names = ["fig2", "lubricated", "noslip", "fig8", "appendix"]
    outcomes = registry.run_all(tmp_path, True, names=names, tiny=True)
    assert all(o.status == "ok" for o in outcomes), [(o.name, o.error) for o in outcomes]
    write_report(outcomes, tmp_path, {"mode": "tiny"})
    md, html = (tmp_path / "report.md").read_text(), (tmp_path / "report.html").read_text()
    for name in ANALYTIC_CLAIMS:
        assert name in md and name in html, name
    for o in outcomes:
        assert o.result and o.result.data and o.result.figures
        assert all(Path(f).exists() for f in o.result.data + o.result.figures)
        assert {Path(f).suffix for f in o.result.figures} >= {".png", ".pdf"}


def test_every_registered_study_has_a_module() -> None:
    for study in registry.STUDIES:
        assert callable(study.load())
    paper = [s.name for s in registry.select(None)]
    # the paper's figures; the extra studies (closures, cavity, ...) run in the default mode
    assert paper == ["fig2", "lubricated", "noslip", "fig8", "appendix", "fig4", "fig5", "fig6"]
    assert all(s.extra for s in registry.STUDIES if s.name not in paper)


def _fe_outcomes() -> list[StudyOutcome]:
    """A study with an FE claim that holds within its error bar, one unconverged, one with no
    error bar (quick mode); the sequences are f0 + c h^2 at h = 1, sqrt 2, 2 (estimate f0, error
    bar 1.25 |c|: tests/test_errorbars.py) and a non-monotone one."""
    from fiberflow.studies._errorbars import Check, fe_claim

    h = [1.0, 2**0.5, 2.0]
    held = fe_claim("fe-good", "Fig. 6", "ratio > 1", [{"ratio": 1.0 + 0.01 * x**2} for x in h],
                    h, "> 1", [Check("ratio", ">", 0.9)], floor=1e-12)  # fmt: skip
    wobbly = fe_claim("fe-wobbly", "Fig. 5", "ratio > 1", [{"ratio": v} for v in (1.4, 1.7, 1.5)],
                      h, "> 1", [Check("ratio", ">", 1.0)], floor=1e-12)  # fmt: skip
    single = fe_claim("fe-quick", "Fig. 4", "ratio > 1", [{"ratio": 1.3}], h[:1], "> 1",
                      [Check("ratio", ">", 1.0)], floor=1e-12)  # fmt: skip
    res = StudyResult(claims=[held, wobbly, single])
    return [StudyOutcome("fe", "FE", "Fig. 6", "unconverged", 0.1, res)]


def test_report_states_fe_error_bars_and_unconverged(tmp_path: Path) -> None:
    outcomes = _fe_outcomes()
    write_report(outcomes, tmp_path, {"mode": "test"})
    md, html = (tmp_path / "report.md").read_text(), (tmp_path / "report.html").read_text()
    for text in (md, html):
        assert "Finite-element error bars" in text
        assert "estimate 1 +- 0.0125, order 2.00" in text  # f0 = 1, 1.25 c = 0.0125
        assert "NOT CONVERGED: oscillatory or non-monotone sequence" in text
        assert "UNCONVERGED" in text and "1.3 (no error bar)" in text
    assert "| fe-good | ratio | 1.01 | 1 | 0.0125 | 2.00 | yes | yes | [1.01, 1.02, 1.04] |" in md
    data = json.loads((tmp_path / "claims.json").read_text())
    assert data["verdict"] == "unconverged" == verdict(outcomes)
    assert data["studies"][0]["status"] == "unconverged"
    claims = {c["name"]: c for c in data["studies"][0]["claims"]}
    assert [claims[n]["status"] for n in ("fe-good", "fe-wobbly", "fe-quick")] == [
        "held", "unconverged", "held"]  # fmt: skip
    bar = claims["fe-good"]["error_bars"]["ratio"]
    assert set(bar) == {"value", "estimate", "error", "order", "converged", "reason", "h",
                        "values"}  # fmt: skip
    assert bar["estimate"] == pytest.approx(1.0) and bar["error"] == pytest.approx(0.0125)
    assert claims["fe-quick"]["error_bars"]["ratio"]["estimate"] is None
    assert claims["fe-wobbly"]["held"] is False


def test_verdict_ranks_failed_before_unconverged() -> None:
    fe = _fe_outcomes()[0]
    failed = StudyOutcome("b", "B", "r", "failed", 0.0, StudyResult(claims=[_claim("x", False)]))
    assert verdict([fe, failed]) == "failed" and verdict([fe]) == "unconverged"


def test_terminal_fe_table_is_compact_and_says_why() -> None:
    from fiberflow.report import fe_table

    header, rows = fe_table(_fe_outcomes())
    assert header == ["claim", "number", "value", "estimate +- error bar", "order", "status"]
    by = {r[0]: r for r in rows}
    assert by["fe-good"][3:] == ["1 +- 0.0125", "2.00", "yes"]
    assert by["fe-wobbly"][5] == "UNCONVERGED (oscillatory or non-monotone sequence)"
    assert by["fe-quick"][3] == "no error bar"


def test_registry_status_is_the_worst_claim_verdict() -> None:
    """The registry's study status and the report's agree: an unconverged claim makes the study
    unconverged (not failed), a failed one failed."""
    res = _fe_outcomes()[0].result
    assert registry._status(res) == "unconverged"
    res.claims.append(_claim("x", False))
    assert registry._status(res) == "failed"
