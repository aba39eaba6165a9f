"""Verification of the FE squeeze flow (paper Section 4.2) on coarse meshes.

The strongest check: lubricated squeeze with a homogeneous A has a homogeneous exact solution (a
linear velocity), which P2 represents exactly, so the FE run must reproduce the analytical ODE of
Section 4.1 (fiberflow.analytic.lubricated) up to the time integration and solver tolerances.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.analytic.lubricated import squeeze  # noqa: E402
from fiberflow.fem import paper_A0, simulate  # noqa: E402

SLIP = {"bc": "slip", "maxh": 15.0, "n_steps": 25, "compression": 0.5, "progress": False}
NOSLIP = {"bc": "noslip", "maxh": 15.0, "layers": 2, "n_steps": 5, "compression": 0.14,
          "progress": False, "nl_tol": 3e-4}  # fmt: skip


@pytest.fixture(scope="module")
def lubricated():
    return {m: simulate(paper_A0(), m, beta=99.0, **SLIP) for m in ("tensorial", "iiso")}


@pytest.fixture(scope="module")
def nonlubricated():
    return {m: simulate(paper_A0(), m, beta=99.0, **NOSLIP) for m in ("tensorial", "iiso")}


@pytest.mark.parametrize("model", ["tensorial", "iiso"])
def test_lubricated_matches_analytic(lubricated, model):
    fe = lubricated[model]
    an = squeeze(paper_A0(), model, beta=99.0, compression=fe.compression, eta=1e5)
    assert fe.compression[-1] == pytest.approx(0.5)
    np.testing.assert_allclose(fe.semi_axes[-1], an.semi_axes[-1], rtol=5e-3)
    np.testing.assert_allclose(fe.semi_axes[1:], an.semi_axes[1:], rtol=5e-3)
    # the analytic run moves the plate at a constant speed; the FE one with a smooth step:
    # for a rate-linear stress the force scales with the instantaneous speed
    k = fe.plate_speed > 0
    np.testing.assert_allclose(fe.force[k] / fe.plate_speed[k], an.force[k] / 1.0, rtol=1e-2)
    np.testing.assert_allclose(fe.A[-1], an.A[-1], atol=2e-3)
    assert fe.volume_error < 2e-3  # 25 steps; < 1e-4 at the default 100 steps
    if model == "tensorial":
        assert abs(np.degrees(fe.angle[-1] - an.angle[-1])) < 1.0
        assert fe.axis_ratio[-1] > 1.6
    else:
        assert abs(fe.axis_ratio[-1] - 1.0) < 1e-3


def test_lubricated_iiso_force_above_tensorial(lubricated):
    assert np.all(lubricated["iiso"].force[1:] > lubricated["tensorial"].force[1:])
    ratio = lubricated["iiso"].force[1] / lubricated["tensorial"].force[1]
    assert ratio == pytest.approx(2, rel=0.2)  # docs/theory.md section 4: about 2 initially


def test_nonlubricated_iiso_stays_circular(nonlubricated):
    r = nonlubricated["iiso"]
    assert r.compression[-1] == pytest.approx(0.14)
    assert np.all(np.abs(r.axis_ratio - 1.0) < 0.01)
    assert np.all(r.iterations[1:] >= 1)


def test_nonlubricated_tensorial_elliptical_perpendicular(nonlubricated):
    r = nonlubricated["tensorial"]
    assert r.axis_ratio[-1] > 1.02
    # fibers along +45 degrees, the major axis along -45 degrees
    assert np.degrees(r.angle[-1]) == pytest.approx(-45.0, abs=5.0)
    # no-slip: the outline at the plate does not move
    np.testing.assert_allclose(r.semi_axes_top[-1], 30.0, rtol=1e-3)
    # the sample bulges: midplane outline grows
    assert r.semi_axes[-1, 1] > 30.0


def test_nonlubricated_iiso_force_above_tensorial(nonlubricated):
    assert np.all(nonlubricated["iiso"].force[1:] > nonlubricated["tensorial"].force[1:])


@pytest.mark.parametrize("factor", ["pardiso", "sparsecholesky"])
def test_iterative_solver_matches_direct(factor):
    """MinRes to 1e-12 against UMFPACK: the same discrete solution to ~1e-9 in the force."""
    from fiberflow.fem import pardiso

    if factor == "pardiso" and not pardiso.available():
        pytest.skip("MKL PARDISO not installed (mkl)")
    kw = {"bc": "noslip", "maxh": 15.0, "layers": 2, "compression": 0.03, "n_steps": 2,
          "progress": False}  # fmt: skip
    d = simulate(paper_A0(), "tensorial", solver="direct", **kw)
    i = simulate(paper_A0(), "tensorial", solver="iterative", factor=factor, linear_tol=1e-12,
                 **kw)  # fmt: skip
    np.testing.assert_allclose(i.force, d.force, rtol=1e-9)
    # counters: one "iteration" and one factorization per direct solve; MinRes iterates and
    # reuses its factor (built once at the first solve of this small, slowly changing run)
    np.testing.assert_array_equal(d.linear_iterations, d.iterations)
    np.testing.assert_array_equal(d.factorizations, d.iterations)
    assert np.all(i.linear_iterations[1:] > i.iterations[1:])
    assert i.factorizations[0] == 1 and i.factorizations.sum() <= 2
    np.testing.assert_allclose(i.semi_axes, d.semi_axes, rtol=1e-8)


def test_newtonian_lubricated_matches_analytic():
    """Newtonian (one viscosity tensor for all elements) runs and matches the exact solution.

    Tolerance 0.5 % on semi-axes and force: 4 steps of the second-order update to 10 % compression
    leave a time-discretization error of about 2e-4 (semi-axes) and 1.3e-3 (force) here.
    """
    r = simulate(paper_A0(), "newtonian", beta=0.0, compression=0.1, bc="slip", maxh=15,
                 n_steps=4, progress=False)  # fmt: skip
    a = squeeze(paper_A0(), "newtonian", beta=0.0, compression=0.1)
    np.testing.assert_allclose(r.semi_axes[-1], a.semi_axes[-1], rtol=5e-3)
    np.testing.assert_allclose(r.force[-1], a.force[-1], rtol=5e-3)


def test_plate_overlap_measures_how_far_vertices_pass_the_plates():
    # a stand-in flow with chosen vertex heights: the top plate of the meshed height h at
    # compression c lies at h (1 - c), the bottom plate (or midplane) at 0; exact arithmetic
    from types import SimpleNamespace

    from fiberflow.fem.mesh import CylinderMesh
    from fiberflow.fem.squeeze import plate_overlap

    def flow(z):
        xyz = np.column_stack([np.zeros(len(z)), np.zeros(len(z)), z])
        return SimpleNamespace(nv=len(z), comm=None, vertex_positions=lambda idx: xyz[idx])

    cm = CylinderMesh(None, h0=6.0, r0=30.0, symmetric=True, maxh=3.0, layers=1, kind="layered",
                      rings={})  # the half: meshed height 3 mm  # fmt: skip
    top = 3.0 * (1.0 - 0.1)
    assert plate_overlap(flow(np.array([0.0, 1.0, top])), cm, 0.1) == 0.0
    assert plate_overlap(flow(np.array([0.0, top + 0.25, top])), cm, 0.1) == pytest.approx(0.25)
    assert plate_overlap(flow(np.array([-0.5, top + 0.25])), cm, 0.1) == pytest.approx(0.5)


def test_coarse_noslip_run_stays_between_the_plates(nonlubricated):
    # the coarse no-slip meshes do not resolve the rolling free surface next to the rim, so it
    # stays below the plate (plate_overlap is 0 to round-off) and no crossing is reported; the
    # top plate's own vertices sit on the plate, so a plate placed too low would show here
    for r in nonlubricated.values():
        assert np.all(r.plate_overlap < 1e-12) and r.info["plate_crossing"] is None


def test_first_crossing_warns_once_and_is_reported():
    # SqueezeProblem's bookkeeping on a stand-in run whose vertices pass the top plate from the
    # second state on: one RuntimeWarning, and info["plate_crossing"] is that state's compression
    from types import SimpleNamespace

    from fiberflow.fem.mesh import CylinderMesh
    from fiberflow.fem.squeeze import SqueezeProblem

    prob = SqueezeProblem.__new__(SqueezeProblem)
    prob.cm = CylinderMesh(None, h0=6.0, r0=30.0, symmetric=True, maxh=3.0, layers=1,
                           kind="layered", rings={})  # the half: meshed height 3 mm  # fmt: skip
    prob.c = np.array([0.0, 0.05, 0.1])
    z = {0: 2.0, 1: 3.0 * 0.95 + 1e-3, 2: 3.0 * 0.9 + 2e-3}
    run = SimpleNamespace(hist={"plate_overlap": []}, info={}, k=0)
    with pytest.warns(RuntimeWarning, match="plate contact") as caught:
        for k in range(3):
            run.k = k
            run.flow = SimpleNamespace(nv=1, comm=None,
                                       vertex_positions=lambda idx, k=k: np.array([[0, 0, z[k]]]))
            run.hist["plate_overlap"].append(prob.overlap(run))
    assert len(caught) == 1 and "0.05" in str(caught[0].message)
    np.testing.assert_allclose(run.hist["plate_overlap"], [0.0, 1e-3, 2e-3], atol=1e-15)
