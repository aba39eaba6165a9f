"""Grid-convergence estimates from values on a sequence of meshes (Richardson, Roache's GCI).

Given mesh sizes ``h_1 < h_2 < h_3`` (the three finest levels, ``h_1`` finest) and values
``f_1, f_2, f_3`` of a quantity, with ``e21 = f_2 - f_1``, ``e32 = f_3 - f_2`` and the ratios
``r21 = h_2 / h_1``, ``r32 = h_3 / h_2``:

* observed order (Roache 1998, ch. 5, constant ratio ``r``): ``p = ln(e32 / e21) / ln r``;
  for varying ratios the fixed point of (Celik et al. 2008, J. Fluids Eng. 130:078001, step 3)
  ``p = |ln|e32 / e21| + q(p)| / ln r21``, ``q(p) = ln((r21^p - s) / (r32^p - s))``,
  ``s = sign(e32 / e21)``, which reduces to Roache's formula when ``r21 = r32``;
* Richardson extrapolate (Richardson 1911, Phil. Trans. R. Soc. A 210:307; Roache 1998):
  ``f_ext = f_1 + (f_1 - f_2) / (r21^p - 1)``;
* grid-convergence index of the finest level, as an error bar in the quantity's units:
  ``error = Fs |f_2 - f_1| / (r21^p - 1)`` with the safety factor ``Fs = 1.25`` for studies with
  three or more grids and an observed order (Roache 1994, J. Fluids Eng. 116:405; Roache 1998,
  "Verification and Validation in Computational Science and Engineering", Hermosa, ch. 5).
  (Roache's GCI is the relative form ``error / |f_1|``.)

Monotonicity and the plausible range. The estimate assumes the levels lie in the asymptotic range
``f(h) = f_0 + c h^p``. A quantity is ``converged = False`` when its successive differences over
*all* levels change sign (oscillatory or non-monotone; then ``order`` is NaN, ``estimate`` the
finest value and ``error`` ``Fs`` times the spread ``max - min`` of the levels), or when the
observed order lies outside ``order_range`` (default ``(0.5, 6.0)``: below 0.5 the extrapolation
multiplies the last difference by more than ``1 / (2^0.5 - 1) = 2.4``, above 6 no scheme here is
that accurate and the differences are round-off). An order above the range is replaced by the
range's upper bound in the extrapolate and the error bar (which makes the bar larger, never
smaller); an order below it is kept, except a non-positive one (the differences grow toward the
fine end, so the sequence diverges) or an undefined one (the fixed point has no positive
solution, as when ``|e32 / e21|`` is near 1 with unequal ratios): then, as for an oscillation,
``estimate`` is the finest value and ``error`` ``Fs`` times the spread. Each case is named in
``reason``. Levels whose differences are all within ``atol`` (round-off) give the finest value
with ``error = atol``, ``order`` NaN and ``converged = True``.

Values may be scalars or arrays (a force history, a field); every element is estimated
separately and ``converged`` is the conjunction (``converged_each`` holds the elements).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["SAFETY_FACTOR", "ConvergenceEstimate", "estimate_convergence", "observed_order"]

SAFETY_FACTOR: float = 1.25
"""Roache's GCI safety factor for three or more grids (Roache 1994, 1998)."""
ORDER_RANGE: tuple[float, float] = (0.5, 6.0)
"""Default plausible range of observed orders (module docstring)."""


@dataclass(frozen=True)
class ConvergenceEstimate:
    """A grid-convergence estimate (module docstring). Arrays have the shape of one level's value.

    ``h`` and ``values`` are as given (``values`` with the level first); ``order``, ``estimate``
    (Richardson) and ``error`` (the GCI error bar, the quantity's units) are floats for scalar
    quantities; ``converged`` is a bool, ``converged_each`` per element, ``reason`` says why not
    (empty when converged). ``safety_factor`` is the ``Fs`` used.
    """

    h: NDArray[np.float64]
    values: NDArray[np.float64]
    order: Any
    estimate: Any
    error: Any
    converged: bool
    converged_each: Any
    reason: str
    safety_factor: float = SAFETY_FACTOR

    def to_dict(self) -> dict[str, Any]:
        """The per-quantity object of ``convergence.json``: ``h, values, order, estimate, error,
        converged`` (NaN as ``None``)."""
        return {
            "h": _jsonable(self.h),
            "values": _jsonable(self.values),
            "order": _jsonable(self.order),
            "estimate": _jsonable(self.estimate),
            "error": _jsonable(self.error),
            "converged": bool(self.converged),
        }

    def to_json(self, **kwargs: Any) -> str:
        """:meth:`to_dict` as a JSON string (``kwargs`` go to :func:`json.dumps`)."""
        return json.dumps(self.to_dict(), **kwargs)


def _jsonable(x: Any) -> Any:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        v = float(a)
        return v if math.isfinite(v) else None
    return [_jsonable(v) for v in a]


def observed_order(
    e21: ArrayLike, e32: ArrayLike, r21: float, r32: float, *, tol: float = 1e-12,
    maxiter: int = 200,
) -> NDArray[np.float64]:
    """Observed order from the differences ``e21 = f2 - f1``, ``e32 = f3 - f2`` (module docstring).

    Roache's closed form when ``r21 == r32``, Celik et al.'s fixed point otherwise (converged to
    ``tol`` in ``p``). NaN where a difference is zero or the fixed point does not settle within
    ``maxiter`` iterations (the caller then reports the order as undefined).
    """
    e21, e32 = np.broadcast_arrays(np.asarray(e21, float), np.asarray(e32, float))
    if not (r21 > 1 and r32 > 1):
        raise ValueError(f"refinement ratios must be > 1, got r21={r21!r}, r32={r32!r}")
    with np.errstate(divide="ignore", invalid="ignore"):
        q = e32 / e21
        lq = np.log(np.abs(q))
        if math.isclose(r21, r32, rel_tol=1e-12):
            return np.where(np.isfinite(lq), lq / math.log(r21), np.nan)
        s = np.sign(q)
        p = np.abs(lq) / math.log(r21)
        settled = np.zeros(p.shape, dtype=bool)
        for _ in range(maxiter):
            qp = np.log((r21**p - s) / (r32**p - s))
            p_new = np.abs(lq + qp) / math.log(r21)
            settled = ~np.isfinite(p_new) | (np.abs(p_new - p) <= tol * np.maximum(1.0, p))
            p = p_new
            if np.all(settled):
                break
        return np.where(np.isfinite(lq) & settled, p, np.nan)


def estimate_convergence(
    h: ArrayLike,
    values: ArrayLike,
    *,
    safety_factor: float = SAFETY_FACTOR,
    order_range: tuple[float, float] = ORDER_RANGE,
    atol: float = 0.0,
    rtol: float = 1e-12,
) -> ConvergenceEstimate:
    """Observed order, Richardson extrapolate and GCI error bar from ``>= 3`` mesh levels.

    ``h``: a mesh size per level (any order, distinct, positive). ``values``: ``(levels, ...)``,
    the quantity on each level. Differences within ``atol + rtol * |f_1|`` count as round-off.
    The three finest levels give the order and the estimate; all levels enter the monotonicity
    check. See the module docstring for the formulas and the flags.
    """
    h = np.asarray(h, dtype=float)
    f = np.asarray(values, dtype=float)
    if h.ndim != 1 or len(h) < 3:
        raise ValueError(f"h must be a 1D sequence of at least 3 mesh sizes, got {h!r}")
    if not (np.all(np.isfinite(h)) and np.all(h > 0)):
        raise ValueError(f"mesh sizes must be positive and finite, got {h!r}")
    if f.shape[:1] != h.shape:
        raise ValueError(f"values must have one entry per level ({len(h)}), got shape {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("values must be finite (a level that failed has no value)")
    lo, hi = order_range
    if not (0 < lo < hi):
        raise ValueError(f"order_range must be (low, high) with 0 < low < high, got {order_range}")
    if not safety_factor >= 1:
        raise ValueError(f"safety_factor must be >= 1, got {safety_factor!r}")
    idx = np.argsort(h)  # finest first
    hs, fs = h[idx], f[idx]
    if np.any(np.diff(hs) <= 0):
        raise ValueError(f"mesh sizes must be distinct, got {h!r}")
    r21, r32 = hs[1] / hs[0], hs[2] / hs[1]
    f1, f2, f3 = fs[0], fs[1], fs[2]
    e21, e32 = f2 - f1, f3 - f2
    d = np.diff(fs, axis=0)  # successive differences, fine to coarse
    tiny = atol + rtol * np.abs(f1)
    flat = np.all(np.abs(d) <= tiny, axis=0)
    big = np.abs(d) > tiny
    pos = np.any(big & (d > 0), axis=0)
    neg = np.any(big & (d < 0), axis=0)
    oscill = ~flat & ((pos & neg) | (np.abs(e21) <= tiny) | (np.abs(e32) <= tiny))
    p = observed_order(np.where(oscill | flat, 1.0, e21), np.where(oscill | flat, 2.0, e32),
                       r21, r32)
    p = np.where(oscill | flat, np.nan, p)
    low, high = (p < lo), (p > hi)
    grows = ~(oscill | flat) & (p <= 0)  # the differences grow toward the fine end: diverging
    undefined = ~(oscill | flat) & ~np.isfinite(p)
    p_eff = np.where(high, hi, p)
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = r21**p_eff - 1.0
        no_rate = oscill | grows | undefined  # not extrapolated: the finest value, the spread
        est = np.where(no_rate | flat, f1, f1 + (f1 - f2) / denom)
        spread = np.ptp(fs, axis=0)
        err = np.where(flat, tiny, np.where(no_rate, safety_factor * spread,
                                            safety_factor * np.abs(e21) / denom))
    ok = ~(oscill | low | high | undefined)
    reasons = []
    if np.any(undefined):
        reasons.append("observed order undefined (the fixed point left p > 0)")
    if np.any(oscill):
        reasons.append("oscillatory or non-monotone sequence")
    if np.any(grows):
        reasons.append("differences grow under refinement (order <= 0: not extrapolated)")
    if np.any(low & ~grows):
        reasons.append(f"observed order below {lo}")
    if np.any(high):
        reasons.append(f"observed order above {hi} (estimate and error use p = {hi})")

    def out(a):
        a = np.asarray(a)
        return a.item() if a.ndim == 0 else a

    return ConvergenceEstimate(
        h=h, values=f, order=out(p.astype(float)), estimate=out(est.astype(float)),
        error=out(err.astype(float)), converged=bool(np.all(ok)), converged_each=out(ok),
        reason="; ".join(reasons), safety_factor=float(safety_factor),
    )
