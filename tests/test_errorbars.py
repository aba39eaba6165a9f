"""FE claims decided within error bars (fiberflow.studies._errorbars) on manufactured sequences.

The sequences are ``f(h) = f0 + c h^p`` with ``h = 1, sqrt 2, 2`` (finest first), whose observed
order, Richardson estimate and GCI follow by hand: with ``p = 2`` and ratio ``r = sqrt 2``,
``r^p - 1 = 1``, so the estimate is ``f1 + (f1 - f2) = f0`` and the error bar
``Fs |f2 - f1| = 1.25 |c|`` (Roache 1998, ch. 5).
"""

from __future__ import annotations

import math

import pytest

from fiberflow.studies import _errorbars as eb
from fiberflow.studies._errorbars import Check, decide, error_bar, fe_claim
from fiberflow.studies.base import Claim

H = [1.0, 2**0.5, 2.0]  # finest first
F0, C = 1.0, 0.01


def _seq(f0: float, c: float, p: float) -> list[float]:
    return [f0 + c * h**p for h in H]


def test_error_bar_of_a_second_order_sequence():
    bar = error_bar(H, _seq(F0, C, 2.0), floor=1e-12)
    # round-off of the closed forms in double precision: 1e-12
    assert bar["order"] == pytest.approx(2.0, abs=1e-9)
    assert bar["estimate"] == pytest.approx(F0, abs=1e-12)
    assert bar["error"] == pytest.approx(1.25 * C, abs=1e-12)
    assert bar["value"] == pytest.approx(F0 + C) and bar["converged"] is True
    assert bar["h"] == H and len(bar["values"]) == 3


@pytest.mark.parametrize(
    ("op", "threshold", "status"),
    [
        # the interval is F0 +- 1.25 C = [0.9875, 1.0125]; the finest value 1.01 lies inside
        (">", 0.98, eb.HELD),  # the whole interval above
        (">", 1.005, eb.UNDECIDED),  # the finest value passes, the interval straddles
        (">", 1.02, eb.FAILED),  # the whole interval below
        ("<=", 1.02, eb.HELD),
        ("<=", 0.98, eb.FAILED),
    ],
)
def test_claim_is_decided_within_the_error_bar(op, threshold, status):
    claim = fe_claim("c", "Sec. 0", "q passes", [{"q": v} for v in _seq(F0, C, 2.0)], H,
                     f"{op} {threshold}", [Check("q", op, threshold)], floor=1e-12)  # fmt: skip
    assert claim.status == status and claim.verdict == status
    assert claim.held == (status == eb.HELD)


def test_non_monotone_sequence_is_unconverged_even_when_every_level_passes():
    levels = [{"q": 1.0}, {"q": 1.1}, {"q": 0.95}]  # finest first, differences change sign
    claim = fe_claim("c", "Sec. 0", "q > 0.5", levels, H, "> 0.5", [Check("q", ">", 0.5)],
                     floor=1e-12)  # fmt: skip
    assert claim.status == eb.UNCONVERGED and not claim.held
    bar = claim.error_bars["q"]
    assert bar["converged"] is False and "non-monotone" in bar["reason"]
    assert bar["order"] is None  # NaN in the estimator, None in JSON


def test_implausible_order_is_unconverged():
    bar = error_bar(H, _seq(F0, C, 0.2), floor=1e-12)  # p = 0.2 < 0.5 (order_range)
    assert bar["order"] == pytest.approx(0.2, abs=1e-9) and bar["converged"] is False
    assert decide([Check("q", ">", 0.0)], {"q": bar}) == eb.UNCONVERGED


def test_only_the_tested_numbers_decide():
    levels = [{"q": v, "info": w} for v, w in zip(_seq(F0, C, 2.0), (1.0, 1.1, 0.95),
                                                   strict=True)]  # fmt: skip
    claim = fe_claim("c", "Sec. 0", "q > 0.9", levels, H, "> 0.9", [Check("q", ">", 0.9)],
                     floor=1e-12, fixed={"setting": 0.14})  # fmt: skip
    assert claim.status == eb.HELD
    assert claim.error_bars["info"]["converged"] is False  # shown, but not tested
    assert claim.numbers == {"q": F0 + C, "info": 1.0, "setting": 0.14}
    assert "setting" not in claim.error_bars


def test_differences_below_the_floor_are_round_off():
    levels = [{"q": 1e-11}, {"q": 3e-11}, {"q": 2e-11}]  # noise far below the solver tolerance
    claim = fe_claim("c", "Sec. 0", "q small", levels, H, "<= 1e-3", [Check("q", "<=", 1e-3)],
                     floor=1e-6)  # fmt: skip
    bar = claim.error_bars["q"]
    assert claim.status == eb.HELD and bar["converged"] is True and bar["error"] == 1e-6


def test_one_level_has_no_error_bar_and_the_value_decides():
    claim = fe_claim("c", "Sec. 0", "q > 1", [{"q": 1.5}], H[:1], "> 1", [Check("q", ">", 1.0)],
                     floor=1e-12)  # fmt: skip
    bar = claim.error_bars["q"]
    assert claim.status == eb.HELD
    assert bar["estimate"] is None and bar["error"] is None and bar["reason"] == eb.NO_ERROR_BAR
    failed = fe_claim("c", "Sec. 0", "q > 2", [{"q": 1.5}], H[:1], "> 2", [Check("q", ">", 2.0)],
                      floor=1e-12)  # fmt: skip
    assert failed.status == eb.FAILED


def test_nan_never_passes():
    claim = fe_claim("c", "Sec. 0", "q > 1", [{"q": math.nan}], H[:1], "> 1",
                     [Check("q", ">", 1.0)], floor=1e-12)  # fmt: skip
    assert claim.status == eb.FAILED and claim.error_bars["q"]["value"] is None


def test_bad_input():
    with pytest.raises(ValueError, match="op must be one of"):
        Check("q", "==", 1.0)
    with pytest.raises(ValueError, match="one mesh size per level"):
        fe_claim("c", "r", "s", [{"q": 1.0}], H, "t", [Check("q", ">", 0)], floor=0.0)
    with pytest.raises(ValueError, match="no error bar for the tested numbers"):
        decide([Check("x", ">", 0)], {"q": error_bar(H, _seq(F0, C, 2.0), 1e-12)})
    with pytest.raises(ValueError, match="at least one Check"):
        decide([], {})


def test_claim_without_status_follows_held():
    assert Claim("a", "r", "s", {}, "t", True).verdict == "held"
    d = Claim("a", "r", "s", {}, "t", False).to_dict()
    assert d["status"] == "failed" and d["error_bars"] is None


def test_paper_case_levels_keep_the_paper_run_first():
    from fiberflow.studies import _fem

    case = _fem.case_for("iiso", "noslip", quick=False)
    lv = _fem.case_levels(case)
    assert lv[0][0] == case and lv[0][0].name == "noslip_iiso"  # the paper's run, reused as is
    assert [c.name for c, _ in lv[1:]] == ["noslip_iiso_L1", "noslip_iiso_L2"]
    assert [c.maxh for c, _ in lv] == pytest.approx([6.0, 6.0 * 2**0.5, 12.0])
    assert [c.layers for c, _ in lv] == [3, 3, 2]  # 3 / sqrt 2 and 3 / 2 rounded up
    hs = [h for _, h in lv]
    assert hs[0] < hs[1] < hs[2]
    assert _fem.error_levels(quick=True) == 1 and _fem.error_levels(quick=False) == 3
    assert len(_fem.case_levels(case, 1)) == 1


def test_a_run_stored_before_the_levels_is_still_reused(tmp_path):
    import json
    from dataclasses import asdict

    from fiberflow.studies import _fem

    case = _fem.case_for("iiso", "noslip", quick=True)
    old = {k: v for k, v in asdict(case).items() if k != "mesh_level"}
    (tmp_path / "fiberflow_case.json").write_text(json.dumps({"case": old}))
    (tmp_path / "results.json").write_text(json.dumps({"force": [1.0]}))
    assert _fem._stored(tmp_path, case) == {"force": [1.0]}
    coarse = _fem.case_levels(case)[1][0]
    assert _fem._stored(tmp_path, coarse) is None  # another mesh: not reused


def test_a_failed_coarser_level_makes_the_claim_unconverged():
    claim = fe_claim("c", "Sec. 0", "q > 1", [{"q": 1.5}], H[:1], "> 1", [Check("q", ">", 1.0)],
                     floor=1e-12, failed="FE case x_L1: NonlinearSolveError: step 12")  # fmt: skip
    bar = claim.error_bars["q"]
    assert claim.status == eb.UNCONVERGED and bar["converged"] is False
    assert "x_L1: NonlinearSolveError" in bar["reason"] and bar["estimate"] is None


def test_run_levels_separates_coarse_failures_from_errors(tmp_path, monkeypatch):
    from fiberflow.studies import _fem

    ran = []

    def fake_run_case(root, case):
        ran.append(case.name)
        if case.name == "noslip_iiso_L1":
            raise RuntimeError("no convergence")
        if case.name == "slip_iiso":
            raise RuntimeError("paper run broke")
        return {"name": case.name}

    monkeypatch.setattr(_fem, "run_case", fake_run_case)
    cases = {bc: _fem.case_for("iiso", bc, quick=False) for bc in ("noslip", "slip")}
    cases["t"] = _fem.case_for("tensorial", "noslip", quick=False)
    runs = _fem.run_levels(tmp_path, cases, 3)
    assert "noslip_iiso_L2" not in ran and "slip_iiso_L1" not in ran  # not run after a failure
    assert [r["name"] for r in runs.results["noslip"]] == ["noslip_iiso"]  # the paper run only
    assert len(runs.h["noslip"]) == 1 and len(runs.results["t"]) == len(runs.h["t"]) == 3
    assert "noslip_iiso_L1: RuntimeError: no convergence" in runs.failure("noslip", "t")
    assert "slip" not in runs.results and "paper run broke" in runs.errors[0]
    fake = _fem.FemRunError("noslip_iiso_L1", "NonlinearSolveError: step 12 (more)")

    def again(root, case):
        if case.name == "noslip_iiso_L1":
            raise fake
        return {"name": case.name}

    monkeypatch.setattr(_fem, "run_case", again)
    runs = _fem.run_levels(tmp_path, {"noslip": cases["noslip"]}, 3)
    assert runs.failed["noslip"] == "noslip_iiso_L1: NonlinearSolveError: step 12"


@pytest.mark.slow
def test_tiny_default_reproduce_of_fig6_carries_error_bars(tmp_path, capsys):
    """``fiberflow reproduce --tiny --only fig6`` without --quick: 3 mesh levels per run (about
    20 s on 2 cores); claims.json has an error bar per number and the terminal table says it."""
    import json

    pytest.importorskip("ngsolve")
    from fiberflow.cli import main

    main(["reproduce", "--tiny", "--only", "fig6", "--out", str(tmp_path), "--no-progress"])
    data = json.loads((tmp_path / "claims.json").read_text())
    claims = data["studies"][0]["claims"]
    assert [c["name"] for c in claims] == ["fe-slip-iiso-higher-force",
                                           "fe-noslip-iiso-higher-force"]  # fmt: skip
    for c in claims:
        bar = c["error_bars"]["min F_iiso/F_tensorial"]
        assert len(bar["values"]) == 3 and bar["h"] == sorted(bar["h"])
        assert bar["value"] == c["numbers"]["min F_iiso/F_tensorial"]
        assert c["status"] in eb.STATUSES and c["held"] == (c["status"] == eb.HELD)
    assert sorted(p.name for p in (tmp_path / "fem").iterdir())[:3] == [
        "noslip_iiso", "noslip_iiso_L1", "noslip_iiso_L2"]  # fmt: skip
    assert "FE error bars" in capsys.readouterr().out


def test_crossing_notes_name_the_cases_that_passed_a_plate():
    # hand-made level results: one case crossed on its coarser level only, one never
    from fiberflow.studies._fem import LevelRuns, crossing_notes

    runs = LevelRuns(results={("iiso", "noslip"): [{"info": {"plate_crossing": None}},
                                                   {"info": {"plate_crossing": 0.13}}],
                              ("tensorial", "noslip"): [{"info": {}}]},
                     h={}, failed={}, errors=[])  # fmt: skip
    notes = crossing_notes(runs, noslip=True)
    assert len(notes) == 2 and "no contact" in notes[0]  # no-slip cases: the model's caveat
    assert notes[1].startswith("iiso/noslip:") and "0.13" in notes[1] and "1 of 2" in notes[1]
    slip = LevelRuns(results={("iiso", "slip"): [{"info": {}}]}, h={}, failed={}, errors=[])
    assert crossing_notes(slip, noslip=False) == []
