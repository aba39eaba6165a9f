"""Navier (hydrodynamic) plate friction, ``t = -k u_t`` (Barone & Caulk 1986): its limits.

The initial plate force of a Newtonian cylinder (one solve on the same mesh for every ``k``):
``k -> 0`` must give the slip result and ``k -> infinity`` the no-slip result, and the force must
grow monotonically in between. With the slip length ``eta / k`` against the half height, the
Navier solution departs from slip by about ``k R^2 / (eta h)`` and from no-slip by about
``eta / (k h_e)`` (``h_e`` the element size next to the plate); the tolerances below are ten
times those estimates.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("ngsolve")

from fiberflow.fem import simulate  # noqa: E402

ETA, H0, R0 = 1e5, 6.0, 30.0
RUN = dict(model="newtonian", eta=ETA, compression=0.02, n_steps=1, ramp=0.0, maxh=10.0,
           layers=2, h0=H0, r0=R0, orientation_model="none", progress=False)  # fmt: skip


def force(**kw) -> float:
    return float(simulate(np.eye(3) / 3, **RUN, **kw).force[0])


def test_friction_limits_and_monotone():
    slip, noslip = force(bc="slip"), force(bc="noslip")
    k_small, k_large = 1e-3, 1e9  # Pa s/mm
    assert force(bc="friction", plate_friction=k_small) == pytest.approx(
        slip, rel=10 * k_small * R0**2 / (ETA * H0))
    assert force(bc="friction", plate_friction=k_large) == pytest.approx(
        noslip, rel=10 * ETA / (k_large * 10.0 / 2))
    ks = [0.0, 1e2, 1e3, 1e4, 1e5]
    forces = [force(bc="friction", plate_friction=k) for k in ks]
    assert np.all(np.diff(forces) > 0), forces
    assert slip <= forces[0] < forces[-1] < noslip


def test_friction_must_be_non_negative():
    from fiberflow.case import CaseError

    with pytest.raises(CaseError, match="plate_friction"):
        force(bc="friction", plate_friction=-1.0)


@pytest.mark.parametrize("friction", [1e-6, 1e-12])
def test_lubricated_force_to_solver_precision(friction):
    """Slip plates carry the homogeneous elongation exactly (linear velocities are in the
    isoparametric P2 space), so the force is ``3 eta (V/h) A`` with ``A`` the discrete plate
    area (the initial volume over ``h0``, both on the curved mesh), times the bias of the slip
    regularization ``kappa = friction * eta / (h0/2)``: its dissipation ``kappa u_r^2`` on the
    plate against the elongation's gives ``friction (R/h0)^2 / 6`` (4.2e-6 at the default 1e-6).
    Measured beyond that bias: -3.4e-10 at 1e-6 (its next order), 2e-15 at 1e-12 (round-off);
    tolerance 1e-9."""
    from fiberflow.verify import lubricated_force

    r = simulate(np.eye(3) / 3, **RUN, bc="slip", friction=friction)
    area = r.volume[0] / H0
    lub = lubricated_force(ETA, R0, H0, 1.0) * area / (np.pi * R0**2)
    bias = friction * (R0 / H0) ** 2 / 6
    assert r.force[0] / lub - 1 == pytest.approx(bias, abs=1e-9)
