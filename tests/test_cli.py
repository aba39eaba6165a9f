"""The command line end to end: help, demo, case validation, a tiny FE squeeze, analytic
studies, Ctrl-C handling and the reduced (``--tiny``) reproduction through the same registry."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fiberflow.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, main

EXAMPLES = Path(__file__).parent.parent / "examples"
TINY_FE = """
title = "tiny"
[material]
model = "tensorial"
[process]
bc = "slip"
compression = 0.04
[mesh]
maxh = 30.0
layers = 1
[solver]
n_steps = 2
"""


def has_ngsolve() -> bool:
    try:
        import ngsolve  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.parametrize(
    "cmd", [[], ["demo"], ["reproduce"], ["squeeze"], ["analytic"], ["disk"], ["artifacts"]]
)
def test_help(cmd: list[str], capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main([*cmd, "--help"])
    assert info.value.code == 0
    assert "usage: fiberflow" in capsys.readouterr().out


def test_no_command_prints_help_and_fails(capsys) -> None:
    assert main([]) == EXIT_USAGE
    assert "COMMAND" in capsys.readouterr().out


def test_console_entry_point_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "fiberflow.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.startswith("fiberflow ")


def test_demo(tmp_path: Path, capsys) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == EXIT_OK
    out = capsys.readouterr().out
    assert "A11" in out and "eta_iiso/eta" in out
    for name in ("demo.csv", "demo.png", "demo.pdf"):
        assert (tmp_path / name).stat().st_size > 0


def test_squeeze_check_on_every_fe_example(capsys) -> None:
    for path in sorted(EXAMPLES.glob("*.toml")):
        if path.read_text().startswith("# fiberflow squeeze"):
            assert main(["squeeze", str(path), "--check"]) == EXIT_OK, path
    assert "valid" in capsys.readouterr().out


def test_squeeze_bad_case_names_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[process]\nbc = 'glue'\n")
    assert main(["squeeze", str(bad)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "process.bc" in err and "'slip'" in err and "'noslip'" in err


def test_squeeze_missing_file(tmp_path: Path, capsys) -> None:
    assert main(["squeeze", str(tmp_path / "nope.toml")]) == EXIT_USAGE
    assert "cannot read case file" in capsys.readouterr().err


def test_squeeze_refuses_an_analytic_case(capsys) -> None:
    assert main(["squeeze", str(EXAMPLES / "analytic_noslip.toml")]) == EXIT_USAGE
    assert "fiberflow analytic" in capsys.readouterr().err


@pytest.mark.skipif(not has_ngsolve(), reason="ngsolve not installed")
def test_squeeze_tiny_fe_case_end_to_end(tmp_path: Path, capsys) -> None:
    case = tmp_path / "tiny.toml"
    case.write_text(TINY_FE)
    out = tmp_path / "out"
    assert main(["squeeze", str(case), "--out", str(out), "--no-progress"]) == EXIT_OK
    res = json.loads((out / "results.json").read_text())
    assert len(res["compression"]) == 3 and res["compression"][-1] == pytest.approx(0.04)
    assert (out / "case.json").exists() and list((out / "vtk").glob("*.pvd"))
    assert (out / "outline.png").stat().st_size > 0 and (out / "orientation.csv").exists()
    assert "aspect" in capsys.readouterr().out


def test_squeeze_ctrl_c_says_how_to_resume(tmp_path: Path, capsys, monkeypatch) -> None:
    pytest.importorskip("ngsolve")
    import fiberflow.fem.squeeze as fem

    def interrupted(*args, out, **kwargs):
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "checkpoint.npz").write_bytes(b"")  # the FE saves one after each step
        raise KeyboardInterrupt

    monkeypatch.setattr(fem, "simulate", interrupted)
    case = tmp_path / "tiny.toml"
    case.write_text(TINY_FE)
    assert main(["squeeze", str(case), "--out", str(tmp_path / "o")]) == EXIT_INTERRUPTED
    err = capsys.readouterr().err
    assert "checkpoint.npz" in err and "--resume" in err


def test_analytic_case_file(tmp_path: Path, capsys) -> None:
    case = tmp_path / "lub.toml"
    text = (EXAMPLES / "analytic_lubricated_cross.toml").read_text()
    case.write_text(text.replace("n_points = 26", "n_points = 4"))
    assert main(["analytic", str(case), "--out", str(tmp_path / "a")]) == EXIT_OK
    assert (tmp_path / "a" / "lubricated.csv").exists()
    assert (tmp_path / "a" / "lubricated.png").exists()
    assert "iiso" in capsys.readouterr().out


@pytest.mark.parametrize("study", ["cgd", "appendix"])
def test_analytic_named_study(study: str, tmp_path: Path, capsys) -> None:
    assert main(["analytic", study, "--out", str(tmp_path)]) == EXIT_OK
    assert "yes" in capsys.readouterr().out


def test_analytic_unknown_target(capsys) -> None:
    assert main(["analytic", "lubricatd"]) == EXIT_USAGE
    assert "lubricated" in capsys.readouterr().err


def test_analytic_refuses_a_case_without_analytic_table(capsys) -> None:
    assert main(["analytic", str(EXAMPLES / "lubricated_iiso.toml")]) == EXIT_USAGE
    assert "no [analytic] table" in capsys.readouterr().err


def test_reproduce_unknown_study(capsys) -> None:
    assert main(["reproduce", "--only", "fig7"]) == EXIT_USAGE
    assert "unknown study 'fig7'" in capsys.readouterr().err


#: Closed-form claims: these must hold at every resolution.
ANALYTIC_STUDIES = ("fig2", "lubricated", "noslip", "fig8", "appendix")


def test_reproduce_quick_end_to_end(tmp_path: Path) -> None:
    """``fiberflow reproduce --quick`` itself (about 1.5 min on 2 cores): every study runs, the
    report names every claim, each figure comes as PNG and PDF with its data."""
    import time

    from fiberflow.studies.registry import STUDIES

    t0 = time.perf_counter()
    rc = main(["reproduce", "--quick", "--out", str(tmp_path), "--no-progress"])
    wall = time.perf_counter() - t0
    data = json.loads((tmp_path / "claims.json").read_text())
    statuses = {s["name"]: s["status"] for s in data["studies"]}
    assert list(statuses) == [s.name for s in STUDIES if not s.extra]
    assert rc == (EXIT_OK if data["verdict"] == "ok" else 1)
    errored = {s["name"]: s["error"] for s in data["studies"] if s["status"] == "errored"}
    if not has_ngsolve():
        errored = {k: v for k, v in errored.items() if k not in ("fig4", "fig5", "fig6")}
    assert not errored, errored
    md, html = (tmp_path / "report.md").read_text(), (tmp_path / "report.html").read_text()
    for s in data["studies"]:
        assert s["name"] in md and s["name"] in html
        for c in s["claims"]:
            assert c["name"] in md and c["name"] in html
            if s["name"] in ANALYTIC_STUDIES:
                assert c["held"], c
        folder = tmp_path / s["name"]
        if s["status"] != "errored":
            assert list(folder.glob("*.png")) and list(folder.glob("*.pdf")), s["name"]
            assert list(folder.glob("*.csv")) or list(folder.glob("*.json")), s["name"]
    assert "data:image/png;base64," in html and 'src="http' not in html
    if has_ngsolve():
        assert len(list((tmp_path / "fem").glob("*/vtk/*.pvd"))) == 4
    print(f"reproduce --quick: {wall:.1f} s, verdict {data['verdict']}")


def test_reproduce_ctrl_c_keeps_the_report_and_says_how_to_resume(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    from fiberflow.studies import registry

    real = registry.run_study

    def run_study(study, out, quick):
        if study.name == "appendix":
            raise KeyboardInterrupt
        return real(study, out, quick)

    monkeypatch.setattr(registry, "run_study", run_study)
    argv = ["reproduce", "--tiny", "--only", "appendix", "fig8", "--out", str(tmp_path),
            "--jobs", "1"]  # run_study is patched in this process
    assert main(argv) == EXIT_INTERRUPTED
    assert "--resume" in capsys.readouterr().err
    data = json.loads((tmp_path / "claims.json").read_text())
    assert [s["name"] for s in data["studies"]] == ["fig8", "appendix"]
    assert data["studies"][1]["error"].startswith("not run: interrupted")
    assert data["verdict"] == "errored"
    assert "INTERRUPTED" in data["meta"]["mode"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [([], True), (["--quick"], False), (["--quick", "--extras"], True)],
)
def test_reproduce_default_mode_includes_the_sec6_studies(
    tmp_path: Path, monkeypatch, argv: list[str], expected: bool
) -> None:
    """The full reproduction runs the disk and artifact studies; --quick only with --extras."""
    from fiberflow.studies import registry

    seen: dict[str, bool] = {}

    def fake_run_all(out, quick, *, extras, **kw):
        seen["extras"] = extras
        return []

    monkeypatch.setattr(registry, "run_all", fake_run_all)
    main(["reproduce", *argv, "--out", str(tmp_path), "--no-progress"])
    assert seen["extras"] is expected


def test_squeeze_and_disk_help_list_the_case_keys(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["squeeze", "--help"])
    out = capsys.readouterr().out
    assert "compression:" in out and "gate_radius" not in out
    with pytest.raises(SystemExit):
        main(["disk", "--help"])
    out = capsys.readouterr().out
    assert "gate_radius:" in out and "coupling:" in out and "compression:" not in out


def test_disk_bad_case_names_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[process]\nwalls = 'glue'\n")
    assert main(["disk", str(bad)]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert "process.walls = 'glue' is not allowed" in err and "'noslip'" in err


def test_squeeze_check_prints_the_case_json(capsys) -> None:
    assert main(["squeeze", str(EXAMPLES / "noslip_iiso.toml"), "--check"]) == EXIT_OK
    out = capsys.readouterr().out
    assert '"kind": "squeeze"' in out and '"bc": "noslip"' in out


def test_the_cli_does_not_inspect_simulate() -> None:
    """Keyword arguments come from the case (fiberflow.case), not from simulate's signature."""
    import fiberflow.cli
    import fiberflow.studies._fem

    for module in (fiberflow.cli, fiberflow.studies._fem):
        text = Path(module.__file__).read_text()
        assert "inspect.signature" not in text and "import inspect" not in text, module.__name__


@pytest.mark.parametrize("command", [["reproduce", "--quick"], ["disk", "case.toml"], ["demo"]])
def test_serial_commands_refuse_an_mpi_launch(command, monkeypatch, capsys, tmp_path):
    """Under ``mpirun -np 3`` every rank would run a serial command in full: refused with exit 2,
    reported once (rank 0), before anything runs or is written."""
    monkeypatch.setenv("OMPI_COMM_WORLD_SIZE", "3")
    monkeypatch.setenv("OMPI_COMM_WORLD_RANK", "0")
    monkeypatch.chdir(tmp_path)
    assert main(command) == 2
    err = capsys.readouterr().err
    assert f"'fiberflow {command[0]}' runs serially" in err and "3 MPI ranks" in err
    assert not any(tmp_path.iterdir())
    monkeypatch.setenv("OMPI_COMM_WORLD_RANK", "2")
    assert main(command) == 2
    assert capsys.readouterr().err == ""
