"""``fiberflow converge`` / fiberflow.verify.converge on a tiny no-slip Newtonian case.

The estimator itself is tested on manufactured sequences (test_verify_estimate.py); here the
driver: the levels it builds, the names and fields of convergence.json, the reuse of finished
runs, and that the no-slip force converges from above as the mesh is refined (the plate-edge
corner makes coarse meshes stiff: docs/theory.md section 5).
"""

from __future__ import annotations

import json

import pytest

pytest.importorskip("ngsolve")

from fiberflow.case import parse_case  # noqa: E402
from fiberflow.cli import main  # noqa: E402
from fiberflow.verify import QUANTITIES, converge, mesh_levels  # noqa: E402

CASE = """
[material]
model = "newtonian"
eta = 1.0e5
[orientation]
model = "none"
[process]
bc = "noslip"
compression = 0.04
[mesh]
maxh = 20.0
layers = 1
[solver]
n_steps = 2
"""


def test_levels_refine_by_the_ratio():
    lv = mesh_levels(parse_case(CASE), levels=3, ratio=2.0)
    assert [m["maxh"] for m in lv] == [20.0, 10.0, 5.0]
    assert [m["layers"] for m in lv] == [1, 2, 4]
    assert lv[0]["h"] / lv[1]["h"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="at least 3"):
        mesh_levels(parse_case(CASE), levels=2)


def test_a_rim_size_scales_with_the_level():
    """A graded mesh is refined as a whole: before, the rim size stayed fixed, so the levels were
    not one mesh refined and a fine level with maxh below it failed to mesh."""
    lv = mesh_levels(parse_case(CASE.replace("layers = 1", "layers = 1\nrim_maxh = 5.0")),
                     levels=3, ratio=2.0)  # fmt: skip
    assert [m["rim_maxh"] for m in lv] == [5.0, 2.5, 1.25]
    assert [m["maxh"] for m in lv] == [20.0, 10.0, 5.0]
    assert all(m["rim_maxh"] is None for m in mesh_levels(parse_case(CASE), levels=3))


def test_levels_coarsen_from_the_finest():
    lv = mesh_levels(parse_case(CASE.replace("layers = 1", "layers = 3")), levels=3, ratio=2.0,
                     finest=True)  # fmt: skip
    assert [m["maxh"] for m in lv] == [80.0, 40.0, 20.0]  # coarsest first, the case's last
    assert [m["layers"] for m in lv] == [1, 2, 3]  # 3/4 and 3/2 rounded up
    height = 3.0  # half of the default 6 mm (symmetric)
    assert lv[-1]["h"] == pytest.approx((20.0**2 * height / 3) ** (1 / 3))


def test_unstructured_levels_have_no_layers():
    occ = CASE.replace("layers = 1", 'kind = "occ"')
    lv = mesh_levels(parse_case(occ), levels=3, ratio=2.0)
    assert [m["layers"] for m in lv] == [None, None, None]
    assert [m["h"] for m in lv] == [20.0, 10.0, 5.0]  # the isotropic mesh's size is its maxh


def test_anisotropic_unstructured_levels_refine_their_layers():
    """An OCC mesh with ``layers`` is refined like a layered one: layers and ``h`` scale too."""
    occ = CASE.replace("layers = 1", 'layers = 1\nkind = "occ"')
    assert mesh_levels(parse_case(occ), levels=3, ratio=2.0) == mesh_levels(
        parse_case(CASE), levels=3, ratio=2.0)


def test_converge_writes_the_named_quantities_and_reuses_runs(tmp_path):
    study = converge(parse_case(CASE), tmp_path, levels=3, time_levels=3)
    data = json.loads((tmp_path / "convergence.json").read_text())
    for q in QUANTITIES:
        assert set(data[q]) >= {"h", "values", "order", "estimate", "error", "converged"}
        assert len(data[q]["values"]) == 3
    f = study.mesh["force_initial"].values  # finest first
    assert f[0] < f[1] < f[2]  # from above: the coarse corner is stiff
    assert study.mesh["force_initial"].converged
    assert (tmp_path / "convergence_force_initial.png").exists()
    # the coarse levels do not resolve the rolling free surface: none passed through the plate
    assert [m["plate_crossing"] for m in data["levels"]] == [None] * 3
    stamp = (tmp_path / "mesh_2" / "checkpoint.npz").stat().st_mtime_ns  # no step is redone
    converge(parse_case(CASE), tmp_path, levels=3, time_levels=3)
    assert (tmp_path / "mesh_2" / "checkpoint.npz").stat().st_mtime_ns == stamp


def test_cli_converge_exit_code(tmp_path):
    case = tmp_path / "c.toml"
    case.write_text(CASE)
    code = main(["converge", str(case), "--levels", "3", "--out", str(tmp_path / "o"),
                 "--quantities", "force_initial", "force_final", "--no-progress"])  # fmt: skip
    assert code == 0
    assert main(["converge", str(case), "--levels", "2", "--out", str(tmp_path / "o")]) == 2


def test_too_few_time_levels_stop_before_any_run(tmp_path, capsys):
    """Two step sizes give no observed order: refused up front (exit 2), not after the mesh
    levels have run."""
    case = tmp_path / "c.toml"
    case.write_text(CASE)
    out = tmp_path / "o"
    assert main(["converge", str(case), "--time-levels", "2", "--out", str(out)]) == 2
    assert "time_levels must be at least 3" in capsys.readouterr().err
    assert not (out / "mesh_0").exists()


def test_no_time_levels_runs_the_mesh_levels_only(tmp_path):
    """``time_levels = 0``: a study of fine meshes only, with no step-size runs."""
    study = converge(parse_case(CASE), tmp_path, levels=3, time_levels=0,
                     quantities=["force_final"])  # fmt: skip
    assert study.time == {}
    assert len(study.mesh["force_final"].values) == 3
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir()) == ["mesh_0", "mesh_1",
                                                                          "mesh_2"]  # fmt: skip
    assert json.loads((tmp_path / "convergence.json").read_text())["time"] == {}
    with pytest.raises(ValueError, match="or 0"):
        converge(parse_case(CASE), tmp_path, levels=3, time_levels=1)
