"""Axisymmetric Lagrangian squeeze: the slip flow's exact history, the no-slip fold and contact."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.verify import axisymmetric_force, axisymmetric_squeeze, lubricated_force  # noqa: E402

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
    return {c: axisymmetric_squeeze(R, H, ETA, V, 0.14, 14, contact=c, **kw) for c in (False, True)}


def test_initial_state_is_the_axisymmetric_force(noslip):
    # the same mesh and solve as axisymmetric_force at the undeformed state: equal to round-off
    F0 = axisymmetric_force(R, H, ETA, V, maxh=H / 8).force
    assert noslip[False].force[0] == pytest.approx(F0, rel=1e-10)
    assert noslip[True].force[0] == pytest.approx(F0, rel=1e-10)


def test_noslip_free_surface_passes_through_the_plate_without_contact(noslip):
    # the free surface next to the no-slip rim rolls over: without contact it crosses the plate
    # plane (measured: -0.045 mm at 7 % and -0.156 mm at 14 % on this mesh), the documented
    # defect of a squeeze without plate contact; incompressible flow keeps the volume (7e-7)
    r = noslip[False]
    assert r.fold_gap[-1] < -0.05
    assert np.all(r.contact_radius == R)
    assert abs(r.volume[-1] / r.volume[0] - 1.0) < 1e-5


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
