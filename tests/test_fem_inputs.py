"""Absurd sizes are refused before meshing, with the estimate that decided it."""

from __future__ import annotations

import pytest

pytest.importorskip("ngsolve")

from fiberflow.case import Case, CaseError  # noqa: E402
from fiberflow.fem import paper_A0, simulate  # noqa: E402
from fiberflow.fem.size import estimate_size  # noqa: E402


def test_estimate_matches_a_real_mesh():
    """The DOF estimate against the mesh it describes: within 20 % (the fit's 10 % scatter
    plus netgen's triangulation at another size)."""
    kw = Case.from_kwargs("squeeze", bc="noslip", maxh=4.0, layers=3,
                          progress=False).simulate_kwargs()  # fmt: skip
    est = estimate_size(kw, 4.0, None)
    r = simulate(**{**kw, "compression": 0.01, "n_steps": 1})
    assert est.dofs == pytest.approx(r.info["ndof"], rel=0.2)


@pytest.mark.parametrize(("maxh", "rim", "layers"), [(6.0, 0.75, 2), (3.0, 1.0, 2)])
def test_estimate_counts_the_rim_grading(maxh, rim, layers):
    """A layered mesh graded toward the rim (``rim_maxh``): its Taylor-Hood DOFs ``3 (nv +
    nedges) + nv`` within 15 % of the estimate (the band fit's 10 % plus netgen's scatter); the
    uniform estimate missed them by 4x at ``rim_maxh = maxh / 8``."""
    from fiberflow.fem.mesh import cylinder_mesh

    kw = Case.from_kwargs("squeeze", bc="noslip", maxh=maxh, rim_maxh=rim, layers=layers,
                          progress=False).simulate_kwargs()  # fmt: skip
    m = cylinder_mesh(maxh=maxh, layers=layers, rim_maxh=rim).mesh
    assert estimate_size(kw, maxh, None).dofs == pytest.approx(3 * (m.nv + m.nedge) + m.nv,
                                                               rel=0.15)  # fmt: skip


@pytest.mark.parametrize(("maxh", "rim", "layers"), [(6.0, None, 4), (3.0, 1.0, 6)])
def test_estimate_of_an_anisotropic_occ_mesh(maxh, rim, layers):
    """An OCC mesh with ``layers`` (tetrahedra ``height / layers`` thick): the estimate is a
    memory guard, within a factor 2 of the real DOFs (measured 1.67 and 0.83)."""
    from fiberflow.fem.mesh import cylinder_mesh

    kw = Case.from_kwargs("squeeze", bc="noslip", maxh=maxh, rim_maxh=rim, layers=layers,
                          mesh_kind="occ", progress=False).simulate_kwargs()  # fmt: skip
    m = cylinder_mesh(maxh=maxh, layers=layers, rim_maxh=rim, kind="occ").mesh
    assert 0.5 < estimate_size(kw, maxh, None).dofs / (3 * (m.nv + m.nedge) + m.nv) < 2.0


def test_huge_mesh_is_refused_before_meshing():
    with pytest.raises(ValueError, match=r"GiB are available.*--force"):
        simulate(paper_A0(), maxh=0.01, layers=3, progress=False)
    with pytest.raises(CaseError, match="n_steps"):
        simulate(paper_A0(), n_steps=1_000_000_000, progress=False)


def test_inaccurate_run_stops_and_is_not_complete(tmp_path):
    """95 % compression in 2 steps used to exit 0 with 78 % of the volume lost. The step control
    now substeps it (tests/test_fem_adaptive.py); with the loosest step_tol (1, no substeps here)
    the volume guard (default tolerance 1e-2) stops it at the step that breaks it."""
    import json

    from fiberflow.fem import AccuracyError

    with pytest.raises(AccuracyError, match="volume drifted") as info:
        simulate(paper_A0(), "tensorial", compression=0.95, n_steps=2, maxh=10.0, layers=1,
                 out=tmp_path, progress=False, step_tol=1.0)  # fmt: skip
    assert info.value.step == 1
    assert json.loads((tmp_path / "results.json").read_text())["complete"] is False
