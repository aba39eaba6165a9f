"""Artifact options of the squeeze driver (fiberflow.fem.artifacts; issue #7, paper Sec. 6).

Coarse meshes only (maxh 10-30 mm, one layer): the lubricated exact solution is homogeneous and
lies in the P2 space, so it is reproduced on any mesh; that is what the tolerances rely on.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.fem.artifacts import (  # noqa: E402
    ArtifactOptions,
    artifact_mesh,
    initial_response,
    mode2_rates,  # noqa: E402
    simulate_artifacts,
)
from fiberflow.studies.artifacts import paper_A0  # noqa: E402

COARSE = {"maxh": 10.0, "layers": 1, "beta": 99.0, "eta": 1e5}


def test_options_are_validated() -> None:
    with pytest.raises(ValueError, match="jitter"):
        ArtifactOptions(jitter=0.5)
    with pytest.raises(ValueError, match="initial_velocity"):
        ArtifactOptions(initial_velocity="vortex")
    assert ArtifactOptions().label == "consistent"
    assert ArtifactOptions(forward_euler=True).label == "euler"
    assert ArtifactOptions(lagged=True, initial_velocity="tensorial", jitter=0.2).label == (
        "lag+tensorial+jitter0.2"
    )
    with pytest.raises(ValueError, match="bc"):
        simulate_artifacts(paper_A0(), "iiso", bc="sticky")


def test_jitter_keeps_the_geometry() -> None:
    """Rim nodes stay on the circle and plate/midplane nodes on their planes (round-off), while
    the interior nodes move (by up to 0.25 maxh)."""
    cm0 = artifact_mesh(6.0, 30.0, 10.0, layers=2)
    cm = artifact_mesh(6.0, 30.0, 10.0, layers=2, jitter=0.25, seed=4)
    x0 = np.array([v.point for v in cm0.mesh.vertices])
    x1 = np.array([v.point for v in cm.mesh.vertices])
    for idx in cm.rings.values():
        assert np.allclose(np.hypot(x1[idx, 0], x1[idx, 1]), 30.0, atol=1e-12)
        assert np.allclose(x1[idx, 2], x0[idx, 2], atol=1e-12)
    moved = np.linalg.norm(x1 - x0, axis=1)
    assert 0.0 < moved.max() <= 0.25 * 10.0 * np.sqrt(2.0) + 1e-12
    flat = np.isclose(x0[:, 2], 0.0) | np.isclose(x0[:, 2], 3.0)
    assert np.allclose(x1[flat, 2], x0[flat, 2], atol=1e-12)


def test_consistent_iiso_stays_circular() -> None:
    """Lubricated, consistent IISO: circular to 1e-6 at 6 % (measured ~1e-7: the nonlinear
    tolerance 1e-7 on D and the 1e-6 slip friction; the tensorial ellipse is ~3e-2 there)."""
    r = simulate_artifacts(paper_A0(), "iiso", bc="slip", compression=0.06, n_steps=3, **COARSE)
    assert np.max(np.abs(r.axis_ratio - 1.0)) < 1e-6


def test_lag_with_homogeneous_anisotropic_start_stays_circular() -> None:
    """Lag seeded with the (homogeneous, anisotropic) tensorial field: a homogeneous scalar
    viscosity gives the isotropic homogeneous flow, so the shape stays circular (1e-6 as above);
    only the force of the first step is off (the lagged eta_iiso is that of the wrong D)."""
    opts = ArtifactOptions(lagged=True, initial_velocity="tensorial")
    r = simulate_artifacts(paper_A0(), "iiso", opts, bc="slip", compression=0.06, n_steps=3,
                           **COARSE)  # fmt: skip
    c = simulate_artifacts(paper_A0(), "iiso", bc="slip", compression=0.06, n_steps=3, **COARSE)
    assert np.max(np.abs(r.axis_ratio - 1.0)) < 1e-6
    assert abs(r.force[0] / c.force[0] - 1.0) > 0.1
    assert abs(r.force[-1] / c.force[-1] - 1.0) < 1e-3  # the lag relaxes within a step or two


def _growth(field, n: int) -> float:
    opts = ArtifactOptions(lagged=True, initial_velocity=field)
    r = simulate_artifacts(paper_A0(), "iiso", opts, bc="slip", compression=0.04, n_steps=n,
                           **COARSE)  # fmt: skip
    return float(abs(r.axis_ratio[-1] - r.axis_ratio[0]))


def test_lag_with_inhomogeneous_start_shrinks_with_the_step() -> None:
    """Lag seeded by a spatially varying, orientation-informed field (``mode2_rates``, 50 %):
    a measurable non-circularity that shrinks with the step. Measured at 4 % compression: growth
    1.9e-4 with 2 steps, 9.9e-5 with 4, 5.0e-5 with 8, 2.5e-5 with 16 (first order: the seed acts
    during the first step or two and Picard relaxes it). Asserted: > 6e-5 at 2 steps (a third of
    the measured value, far above the 1e-7 of the consistent run) and at least halved at 8.

    The same seed evaluated at z = 0 (a field of (x, y) only) does next to nothing: in the
    continuum any z-independent scalar viscosity keeps the homogeneous flow exact with slip plates
    (``mode2_rates`` docstring). Discretely it is not exactly zero (measured 3.7e-6 at 4 steps: an
    element-constant field on the tetrahedra of split prisms still varies through the height, and
    the continuous P1 pressure cannot represent ``p = epsdot eta``); asserted: < 0.1 x the
    z-dependent seed's growth."""
    m2 = mode2_rates(0.5)

    def inplane(c: np.ndarray) -> np.ndarray:
        c = c.copy()
        c[:, 2] = 0.0
        return m2(c)

    g2, g8, g_plane = _growth(m2, 2), _growth(m2, 8), _growth(inplane, 2)
    assert g2 > 6e-5
    assert g8 < 0.5 * g2
    assert g_plane < 0.1 * g2


@pytest.mark.slow
def test_noslip_initial_response_mesh_dependence() -> None:
    """No-slip IISO at c = 0: the force on a 2-element-thick mesh exceeds the 4-element one by
    more than the tensorial force does (ill-posedness; measured 1.2x vs 1.03x)."""
    kw = {"bc": "noslip", "maxh": 15.0, "beta": 99.0, "eta": 1e5, "nl_tol": 1e-6,
          "max_nonlinear": 80}  # fmt: skip
    fi = [initial_response(paper_A0(), "iiso", layers=k, **kw).force for k in (1, 2)]
    ft = [initial_response(paper_A0(), "tensorial", layers=k, **kw).force for k in (1, 2)]
    assert fi[0] / fi[1] > ft[0] / ft[1] > 1.0


@pytest.mark.slow
def test_study_runs_at_tiny_size(tmp_path) -> None:
    """The study end to end at the test size: files, figures (PNG + PDF), the LH claims held."""
    from fiberflow.studies import artifacts as study
    from fiberflow.studies.base import settings

    with settings(tiny=True):
        res = study.run(tmp_path, quick=True)
    assert all(p.exists() for p in res.data + res.figures)
    assert {p.suffix for p in res.figures} == {".png", ".pdf"}
    held = {c.name: c.held for c in res.claims}
    assert held["artifacts-lh-tensorial"] and held["artifacts-lh-iiso"]
    assert held["artifacts-consistent-circular"]
    assert (tmp_path / "artifacts_report.md").read_text().startswith("## Numerical artifacts")
