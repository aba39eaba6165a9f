"""Finite-element claims decided within their error bars.

In the default mode every paper FE run (:mod:`fiberflow.studies._fem`) also runs on two coarser
meshes (:func:`fiberflow.verify.mesh_levels` with ``finest=True``: ``maxh sqrt(2)^k`` in plane,
``layers / sqrt(2)^k`` through the thickness, rounded up). Each number of an FE claim is
computed on every level and estimated by :func:`fiberflow.verify.estimate_convergence`: Roache's
observed order (Celik et al. 2008 for varying ratios), the Richardson extrapolate and the
grid-convergence index with the safety factor ``Fs = 1.25`` (Roache 1998, ch. 5) as the error
bar; the quantity is flagged not converged when its levels are non-monotone or its observed
order lies outside ``(0.5, 6)``. Differences between levels within ``floor`` (the nonlinear
solver's tolerance) count as round-off.

A claim compares some of its numbers with thresholds (:class:`Check`). Its status:

* ``"unconverged"``: a tested number is flagged not converged (whatever its value), or a
  coarser level failed to run (the no-slip IISO nonlinear iteration may not converge on a
  coarse mesh: ``fiberflow.ellipticity``), so that there is no error bar to trust;
* ``"held"``: the whole interval ``estimate +- error`` of every tested number passes its test
  (the finest value lies inside it: ``|f_1 - estimate| = error / Fs``);
* ``"failed"``: the whole interval of a tested number fails its test;
* ``"undecided"``: otherwise (an interval straddles a threshold).

With one level (quick mode) the finest value decides and every error bar says there is none.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fiberflow.studies import base
from fiberflow.studies.base import Claim
from fiberflow.verify.estimate import estimate_convergence

__all__ = ["FAILED", "HELD", "NO_ERROR_BAR", "STATUSES", "UNCONVERGED", "UNDECIDED", "Check",
           "decide", "error_bar", "fe_claim"]  # fmt: skip

HELD = "held"
FAILED, UNCONVERGED, UNDECIDED = base.FAILED, base.UNCONVERGED, base.UNDECIDED
STATUSES = (HELD, FAILED, UNCONVERGED, UNDECIDED)
NO_ERROR_BAR = "one mesh (quick mode): no error bar"
_OPS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


@dataclass(frozen=True)
class Check:
    """``number op threshold``, e.g. ``Check("max |aspect - 1|", "<=", 1e-3)``."""

    label: str
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in _OPS:
            raise ValueError(f"op must be one of {sorted(_OPS)}, got {self.op!r}")

    def passes(self, x: float) -> bool:
        """Whether ``x`` passes (NaN never does)."""
        return bool(_OPS[self.op](x, self.threshold))

    def interval(self, bar: Mapping[str, Any]) -> tuple[bool, bool]:
        """(every value of ``estimate +- error`` passes, every value fails)."""
        lo, hi = bar["estimate"] - bar["error"], bar["estimate"] + bar["error"]
        worst, best = (hi, lo) if self.op in ("<", "<=") else (lo, hi)
        return self.passes(worst), not self.passes(best)


def _finite(x: Any) -> Any:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return float(a) if math.isfinite(float(a)) else None
    return [_finite(v) for v in a]


def error_bar(h: Sequence[float], values: Sequence[Any], floor: float,
              failed: str = "") -> dict[str, Any]:  # fmt: skip
    """The error bar of one number from its values on mesh levels ``h`` (finest first).

    ``{"value", "estimate", "error", "order", "converged", "reason", "h", "values"}``: ``value``
    is the finest level's, NaN is ``None``. With fewer than three levels ``estimate``, ``error``,
    ``order`` and ``converged`` are ``None`` and ``reason`` says why; ``converged`` is ``False``
    when a coarser level ``failed`` (the text says why). ``floor``: differences below
    ``floor * max(1, max |values|)`` are round-off.
    """
    vals = np.asarray(values, dtype=float)
    out = {"value": _finite(vals[0]), "h": [float(x) for x in h], "values": _finite(vals)}
    none = {"estimate": None, "error": None, "order": None}
    if failed:
        return out | none | {"converged": False, "reason": f"a coarser mesh failed: {failed}"}
    if len(vals) < 3:
        return out | none | {"converged": None, "reason": NO_ERROR_BAR}
    scale = max(1.0, float(np.max(np.abs(vals))))
    e = estimate_convergence(h, vals, atol=floor * scale)
    return out | {"estimate": _finite(e.estimate), "error": _finite(e.error),
                  "order": _finite(e.order), "converged": bool(e.converged),
                  "reason": e.reason}  # fmt: skip


def decide(checks: Sequence[Check], bars: Mapping[str, Mapping[str, Any]]) -> str:
    """The claim's status from its tested numbers' error bars (module docstring)."""
    if not checks:
        raise ValueError("a claim needs at least one Check")
    missing = [t.label for t in checks if t.label not in bars]
    if missing:
        raise ValueError(f"no error bar for the tested numbers {missing}; have {sorted(bars)}")
    if any(bars[t.label]["converged"] is False for t in checks):
        return UNCONVERGED
    single = [bars[t.label]["estimate"] is None for t in checks]
    if all(single):
        ok = all(t.passes(_nan(bars[t.label]["value"])) for t in checks)
        return HELD if ok else FAILED
    if any(single):
        raise ValueError("tested numbers must all have an error bar or none")
    verdicts = [t.interval(bars[t.label]) for t in checks]
    if all(p for p, _ in verdicts):
        return HELD
    return FAILED if any(f for _, f in verdicts) else UNDECIDED


def _nan(x: float | None) -> float:
    return float("nan") if x is None else float(x)


def fe_claim(
    name: str,
    reference: str,
    statement: str,
    levels: Sequence[Mapping[str, Any]],
    h: Sequence[float],
    tolerance: str,
    checks: Sequence[Check],
    *,
    floor: float,
    fixed: Mapping[str, Any] | None = None,
    failed: str = "",
) -> Claim:
    """An FE claim with an error bar per number, decided by :func:`decide`.

    ``levels``: the claim's numbers (label -> float or list of floats) on each mesh level,
    finest (the paper's run) first; ``h`` a mesh size per level. ``fixed``: numbers shown but not
    estimated (settings such as the final compression). ``failed``: why a coarser level did not
    run (:class:`fiberflow.studies._fem.LevelRuns`), which makes every number unconverged.
    ``numbers`` of the claim are the finest level's values and ``fixed``.
    """
    if len(levels) != len(h) or not levels:
        raise ValueError(f"need one mesh size per level, got {len(h)} for {len(levels)} levels")
    labels = list(levels[0])
    bars = {k: error_bar(h, [lv[k] for lv in levels], floor, failed) for k in labels}
    status = decide(checks, bars)
    numbers = dict(levels[0]) | dict(fixed or {})
    return Claim(name, reference, statement, numbers, tolerance, status == HELD, status, bars)
