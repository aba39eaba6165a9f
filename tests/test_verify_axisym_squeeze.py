"""Axisymmetric Lagrangian squeeze: the slip flow's exact history (Newtonian and tensorial), the
no-slip fold and contact."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.analytic.lubricated import squeeze as lubricated_squeeze  # noqa: E402
from fiberflow.verify import axisymmetric_force, axisymmetric_squeeze, lubricated_force  # noqa: E402
from fiberflow.verify.axisym_squeeze import AxisymmetricFibers  # noqa: E402

ETA, V, R, H = 1.0e5, 1.0, 30.0, 6.0


def test_slip_history_is_exact_up_to_the_midpoint_rule():
    # slip plates: the flow stays homogeneous (u_r = r V / 2h), which P2 holds exactly, so only
    # the midpoint rule's error in the travel remains: R(c) = R0 / sqrt(1 - c) and the lubricated
    # force on the current R and h. To 30 % in 5 intervals of 4 and 8 midpoint steps: radius
    # errors measured 1.45e-5 and 3.6e-6, so the test asks for the second order (ratio 4 +- 0.5)
    # and bounds the errors with a factor 2
    err = []
    for sub in (4, 8):
        r = axisymmetric_squeeze(R, H, ETA, V, 0.3, 5, "slip", maxh=H / 2, grading=1.0,
                                 substeps=sub)  # fmt: skip
        exact = R / np.sqrt(1.0 - r.compression)
        err.append(np.max(np.abs(r.radius_mid / exact - 1.0)))
        F = lubricated_force(ETA, exact, H * (1.0 - r.compression), V)
        np.testing.assert_allclose(r.force, F, rtol=6e-5)  # force ~ R^2: twice the radius error
        np.testing.assert_allclose(r.volume, np.pi * R**2 * H, rtol=6e-5)  # also the update's
        # no contact: the contact radius is the rim's, which slides with the straight side
        np.testing.assert_allclose(r.contact_radius, r.radius_mid, rtol=1e-12)
    assert err[0] < 3e-5 and 3.5 < err[0] / err[1] < 4.5


@pytest.fixture(scope="module")
def noslip():
    kw = dict(maxh=H / 8, substeps=2)
    out = {}
    for c in (False, True):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            out[c] = axisymmetric_squeeze(R, H, ETA, V, 0.14, 14, contact=c, **kw)
        out[c, "warnings"] = [str(w.message) for w in caught]
    return out


def test_initial_state_is_the_axisymmetric_force(noslip):
    # the same mesh and solve as axisymmetric_force at the undeformed state: equal to round-off
    F0 = axisymmetric_force(R, H, ETA, V, maxh=H / 8).force
    assert noslip[False].force[0] == pytest.approx(F0, rel=1e-10)
    assert noslip[True].force[0] == pytest.approx(F0, rel=1e-10)


def test_noslip_free_surface_passes_through_the_plate_without_contact(noslip):
    # the free surface next to the no-slip rim rolls over: without contact it crosses the plate
    # plane (measured: -0.045 mm at 7 % on this mesh, the last valid state 8 %: -0.048 mm), the
    # documented defect of a squeeze without plate contact; incompressible flow keeps the volume
    # (7e-7)
    r = noslip[False]
    assert r.fold_gap[r.valid][-1] < -0.04
    assert np.all(r.contact_radius == R)
    assert abs(r.volume[-1] / r.volume[0] - 1.0) < 1e-5


def test_a_tangled_mesh_is_reported(noslip):
    # without contact the cells inside the fold follow it through the plate and one turns
    # inside out (vertex-triangle area ratio measured +0.077 at 8 %, -0.026 at 9 %): the states
    # from there on are flagged and one warning names the first; with contact none inverts here
    # (smallest ratio 0.078 at 14 %)
    r = noslip[False]
    k = int(np.argmin(r.valid))
    assert k > 4 and not r.valid[k:].any() and r.valid[:k].all()
    assert r.min_area_ratio[k] <= 0.0 < r.min_area_ratio[k - 1]
    assert len(noslip[False, "warnings"]) == 1
    assert f"by {r.compression[k]:.3g} compression" in noslip[False, "warnings"][0]
    assert noslip[True].valid.all() and noslip[True, "warnings"] == []


def test_noslip_contact_holds_the_free_surface_on_the_plate(noslip):
    # with sticking contact no free vertex is beyond the plate at a state, the contact spreads
    # beyond the rim (measured 30.45 mm at 14 %) and the force exceeds the no-contact one
    # (measured +3.7 % here: a wider plate contact); putting the touching vertices on the plate
    # changes the volume a little (measured 8e-5; the bound leaves a factor ~4)
    r, free = noslip[True], noslip[False]
    assert np.all(r.fold_gap >= 0.0)
    assert np.all(np.diff(r.contact_radius) >= 0.0) and r.contact_radius[-1] > R + 0.2
    assert r.force[-1] > 1.02 * free.force[-1]
    assert abs(r.volume[-1] / r.volume[0] - 1.0) < 3e-4


@pytest.mark.parametrize("args, kw, match", [
    ((0.0, 4), {}, "compression"),
    ((0.1, 0), {}, "n_steps"),
    ((0.1, 4), {"substeps": 0}, "substeps"),
    ((0.1, 4), {"bc": "slip", "contact": True}, "contact"),
    ((0.1, 4), {"bc": "glued"}, "bc"),
])  # fmt: skip
def test_bad_input(args, kw, match):
    with pytest.raises(ValueError, match=match):
        axisymmetric_squeeze(R, H, ETA, V, *args, **kw)


def test_tensorial_slip_history_is_the_lubricated_solution():
    # slip plates and a planar isotropic start: the flow stays homogeneous, every element sees
    # the same L and keeps the same A (spread measured 1e-15), and the history is the
    # closed-form lubricated squeeze (fiberflow.analytic.lubricated, its own ODE solver to
    # 1e-9) up to the midpoint rule: to 30 % in 5 intervals of 1 and 2 steps the force errors
    # measured 4.4e-4 and 1.12e-4 (order 2: ratio 3.9), the orientation's 2.3e-6 and 5.6e-7;
    # the bounds leave a factor ~1.5
    fibers = AxisymmetricFibers()
    err = []
    for sub in (1, 2):
        r = axisymmetric_squeeze(R, H, ETA, V, 0.3, 5, "slip", maxh=H / 2, grading=1.0,
                                 substeps=sub, fibers=fibers)  # fmt: skip
        ref = lubricated_squeeze(np.diag([0.5, 0.5, 0.0]), "tensorial", beta=fibers.beta,
                                 compression=r.compression, eta=ETA, h0=H, r0=R)  # fmt: skip
        assert r.force[0] == pytest.approx(ref.force[0], rel=1e-10)  # one exact solve
        err.append(np.max(np.abs(r.force / ref.force - 1.0)))
        assert np.ptp(r.A, axis=0).max() < 1e-12
        assert np.max(np.abs(r.A[0] - ref.A[-1])) < 3.5e-6 / sub**2
        np.testing.assert_allclose(r.radius_mid, ref.semi_axes[:, 0], rtol=3.5e-4)
    assert err[0] < 7e-4 and 3.5 < err[0] / err[1] < 4.5


def test_tensorial_without_anisotropy_is_newtonian():
    # beta = 0: V = 2 eta Idev, the Newtonian law on deviatoric rates. The discrete Taylor-Hood
    # velocity is divergence-free only against the pressure space, so the two forms differ by
    # 2 eta (div u)^2 / 3: measured 4.1e-4 at 0 % and 5.8e-4 at 2 % on this coarse mesh (the
    # bound leaves a factor ~2); the orientation is carried but does not act
    kw = dict(maxh=H / 4, grading=2.0)
    newt = axisymmetric_squeeze(R, H, ETA, V, 0.02, 1, **kw)
    tens = axisymmetric_squeeze(R, H, ETA, V, 0.02, 1, fibers=AxisymmetricFibers(beta=0.0), **kw)
    np.testing.assert_allclose(tens.force, newt.force, rtol=1.2e-3)
    assert newt.A is None and tens.A.shape == (tens.elements, 3, 3)


def test_tensorial_noslip_orientation_stays_admissible_and_axisymmetric():
    # no-slip: the element orientations differ (shear layers) but remain orientation tensors
    # with A_r theta = A_theta z = 0 (no swirl); the planar start gains out-of-plane components
    # from the shear near the plates (A_zz > 0 everywhere from Ci, A_rz != 0 in the layers)
    r = axisymmetric_squeeze(R, H, ETA, V, 0.04, 2, maxh=H / 4, grading=2.0,
                             fibers=AxisymmetricFibers())  # fmt: skip
    A = r.A
    np.testing.assert_allclose(np.trace(A, axis1=1, axis2=2), 1.0, atol=1e-10)
    assert np.all(np.linalg.eigvalsh(A)[:, 0] > -1e-10)
    assert np.all(A[:, 0, 1] == 0.0) and np.all(A[:, 1, 2] == 0.0)
    assert np.all(A[:, 2, 2] > 0.0) and np.ptp(A[:, 0, 2]) > 1e-3
    assert r.force[0] > 2.0 * axisymmetric_force(R, H, ETA, V, maxh=H / 4, grading=2.0).force


@pytest.mark.parametrize("kw, match", [
    ({"A0": ((0.5, 0.1, 0.0), (0.1, 0.5, 0.0), (0.0, 0.0, 0.0))}, "A_r theta"),
    ({"A0": ((0.6, 0.0, 0.0), (0.0, 0.5, 0.0), (0.0, 0.0, 0.0))}, "trace"),
    ({"A0": ((0.5, 0.0), (0.0, 0.5))}, "A0"),
    ({"orientation_model": "jefery"}, "orientation model"),
    ({"closure": "IBOFF"}, "closure"),
    ({"beta": -2.0}, "beta"),
])  # fmt: skip
def test_fibers_bad_input(kw, match):
    with pytest.raises(ValueError, match=match):
        AxisymmetricFibers(**kw)
