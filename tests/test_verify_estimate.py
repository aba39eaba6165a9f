"""Grid-convergence estimator on manufactured sequences f(h) = f0 + c h^p with a known order."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fiberflow.verify import SAFETY_FACTOR, estimate_convergence, observed_order

F0, C = 3.0, 2.0
H_CONST = np.array([0.8, 0.4, 0.2, 0.1])  # ratio 2
H_VARY = np.array([1.0, 0.7, 0.3, 0.2])  # ratios 1.43, 2.33, 1.5


def power(h, p, f0=F0, c=C):
    return f0 + c * np.asarray(h) ** p


# An exact power law is reproduced to round-off: the differences are O(1e-2) and carry ~1e-16
# relative error, so the order and the extrapolate are good to ~1e-12; 1e-9 leaves margin.
@pytest.mark.parametrize("p", [1.0, 2.0, 1.5])
@pytest.mark.parametrize("h", [H_CONST, H_VARY], ids=["constant", "varying"])
def test_known_order_and_extrapolate(p, h):
    e = estimate_convergence(h, power(h, p))
    assert e.converged and e.reason == ""
    assert e.order == pytest.approx(p, abs=1e-9)
    assert e.estimate == pytest.approx(F0, abs=1e-9)
    # the GCI bar is Fs times the true error of the finest level for an exact power law
    h1 = h.min()
    assert e.error == pytest.approx(SAFETY_FACTOR * C * h1**p, rel=1e-9)
    assert SAFETY_FACTOR == 1.25


def test_level_order_does_not_matter():
    h = H_VARY[::-1]
    e = estimate_convergence(h, power(h, 1.5))
    assert e.order == pytest.approx(1.5, abs=1e-9)
    np.testing.assert_array_equal(e.h, h)  # stored as given


def test_noisy_sequence_brackets_the_truth():
    # noise of 1e-4 of the finest difference's size changes the differences by <1e-3 relative,
    # hence p by ~1e-3/ln 2; 0.02 is a generous bound, and the bar must still cover f0
    rng = np.random.default_rng(1)
    for p in (1.0, 1.5, 2.0):
        f = power(H_CONST, p) + 1e-4 * C * H_CONST.min() ** p * rng.standard_normal(4)
        e = estimate_convergence(H_CONST, f)
        assert e.converged
        assert abs(e.order - p) < 0.02
        assert abs(e.estimate - F0) <= e.error


def test_oscillating_sequence_is_flagged():
    f = F0 + C * (-1.0) ** np.arange(4) * H_CONST**2
    e = estimate_convergence(H_CONST, f)
    assert not e.converged and "oscillatory" in e.reason
    assert math.isnan(e.order)
    assert e.estimate == f[-1]  # the finest value
    assert e.error == pytest.approx(SAFETY_FACTOR * np.ptp(f))
    assert abs(f[-1] - F0) <= e.error


def test_non_monotone_coarse_level_is_flagged():
    # the three finest levels are a clean p = 2 sequence, the coarsest one lies on the other side
    f = power(H_CONST, 2.0)
    f[0] = F0 + 0.5 * (f[1] - F0)
    e = estimate_convergence(H_CONST, f)
    assert not e.converged and "non-monotone" in e.reason
    assert e.order is not None and math.isnan(e.order)


def test_implausible_orders_are_flagged():
    low = estimate_convergence(H_CONST, power(H_CONST, 0.3))
    assert not low.converged and "below 0.5" in low.reason
    assert low.order == pytest.approx(0.3, abs=1e-9)  # kept, and the bar is the true one
    high = estimate_convergence(H_CONST, power(H_CONST, 8.0))
    assert not high.converged and "above 6" in high.reason
    assert high.order == pytest.approx(8.0, abs=1e-6)
    # the bar uses p = 6: larger than the p = 8 bar 1.25 |f1 - f0|
    e21 = C * (0.2**8 - 0.1**8)
    assert high.error == pytest.approx(SAFETY_FACTOR * e21 / (2.0**6 - 1.0))
    assert high.error > SAFETY_FACTOR * C * 0.1**8
    diverging = estimate_convergence(H_CONST, power(H_CONST, -1.0))
    assert not diverging.converged


def test_diverging_sequence_is_not_extrapolated():
    """Differences that grow toward the fine end (order <= 0) give the finest value and a positive
    bar of Fs times the spread, not a Richardson step the wrong way with a negative bar (seen on
    an OCC axis-ratio sequence 1.0612, 1.0544, 1.0470: estimate 1.14, error -0.12)."""
    f = power(H_CONST, -0.3)
    e = estimate_convergence(H_CONST, f)
    assert not e.converged and "grow under refinement" in e.reason
    assert e.order < 0
    assert e.estimate == f[np.argmin(H_CONST)]
    assert e.error == pytest.approx(SAFETY_FACTOR * np.ptp(f))


def test_undefined_order_is_not_extrapolated():
    """Unequal ratios and nearly equal differences: Celik's fixed point has no positive solution.
    The finest value with Fs times the spread, flagged, not NaN (a slip IISO axis ratio,
    1 + 4.4e-10 / 2.5e-10 / 4.0e-11 on layered levels with rounded layer counts)."""
    h = [2.884499140614816, 3.634241185664279, 5.768998281229633]
    f = [1.0000000004431286, 1.0000000002524054, 1.0000000000402345]
    e = estimate_convergence(h, f)
    assert math.isnan(e.order) and not e.converged and "undefined" in e.reason
    assert e.estimate == f[0]
    assert e.error == pytest.approx(SAFETY_FACTOR * np.ptp(f))


def test_array_values_element_wise():
    # a "force history": 3 instants, the first identically zero on every level
    f = np.stack([np.zeros(4), power(H_CONST, 1.0), power(H_CONST, 2.0, f0=-1.0)], axis=1)
    e = estimate_convergence(H_CONST, f)
    assert e.converged
    assert e.order.shape == (3,)
    assert math.isnan(e.order[0]) and e.estimate[0] == 0.0 and e.error[0] == 0.0
    np.testing.assert_allclose(e.order[1:], [1.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(e.estimate[1:], [F0, -1.0], atol=1e-9)
    # one oscillating element makes the quantity unconverged, the others stay converged
    f[:, 2] = F0 + C * (-1.0) ** np.arange(4) * H_CONST**2
    e = estimate_convergence(H_CONST, f)
    assert not e.converged
    np.testing.assert_array_equal(e.converged_each, [True, True, False])


def test_to_json_has_exactly_the_issue_fields():
    e = estimate_convergence(H_CONST, power(H_CONST, 2.0))
    d = json.loads(e.to_json())
    assert set(d) == {"h", "values", "order", "estimate", "error", "converged"}
    assert d["h"] == H_CONST.tolist() and d["converged"] is True
    assert d["order"] == pytest.approx(2.0)
    osc = estimate_convergence(H_CONST, F0 + C * (-1.0) ** np.arange(4) * H_CONST**2)
    d = json.loads(osc.to_json())  # NaN order -> null, valid JSON
    assert d["order"] is None and d["converged"] is False


def test_observed_order_fixed_point_solves_its_equation():
    r21, r32 = 1.7, 2.9
    e21, e32 = 0.013, 0.2
    p = float(observed_order(e21, e32, r21, r32))
    # Celik et al. (2008) eq.: p ln r21 = |ln|e32/e21| + ln((r21^p - 1)/(r32^p - 1))|
    rhs = abs(math.log(e32 / e21) + math.log((r21**p - 1) / (r32**p - 1)))
    assert p * math.log(r21) == pytest.approx(rhs, rel=1e-10)
    # equal ratios: Roache's closed form
    assert float(observed_order(0.1, 0.4, 2.0, 2.0)) == pytest.approx(2.0)
    with pytest.raises(ValueError, match="ratios"):
        observed_order(0.1, 0.4, 1.0, 2.0)


@pytest.mark.parametrize(
    "h, values, match",
    [
        ([1.0, 0.5], [1.0, 2.0], "at least 3"),
        ([1.0, 0.5, 0.0], [1.0, 2.0, 3.0], "positive"),
        ([1.0, 0.5, 0.25], [1.0, 2.0], "one entry per level"),
        ([1.0, 0.5, 0.5], [1.0, 2.0, 3.0], "distinct"),
        ([1.0, 0.5, 0.25], [1.0, np.nan, 3.0], "finite"),
    ],
)
def test_bad_input(h, values, match):
    with pytest.raises(ValueError, match=match):
        estimate_convergence(h, values)
    with pytest.raises(ValueError, match="safety_factor"):
        estimate_convergence([1.0, 0.5, 0.25], [1.0, 2.0, 3.0], safety_factor=0.5)
