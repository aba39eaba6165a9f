"""Time steppers of the Lagrangian update, in the drive travel ``s`` instead of time.

The nodes follow ``dx/ds = u / w`` and the orientation ``dA/ds = f(A, L / w)`` (``w`` the drive
speed): exact reparametrizations for rate-independent orientation models (Folgar-Tucker is
homogeneous of degree one in ``L``) and, for laws homogeneous of degree one in ``D``, independent
of the speed history. Schemes (Hairer, Norsett & Wanner, *Solving ODEs I*, III.5):

* ``"ab2"``: second-order Adams-Bashforth for variable steps,
  ``x_{n+1} = x_n + ds_n ((1 + r/2) u_n - (r/2) u_{n-1})``, ``r = ds_n / ds_{n-1}``, started by the
  explicit midpoint rule (one extra solve); volume drift ``O(ds^2)``.
* ``"euler"``: forward Euler with the velocity of the step's start (first order; explicit codes).

Step control (:class:`StepControl`): the local error of a step is estimated by the difference of
the two schemes' node updates, ``e = x_AB2 - x_Euler = ds (r/2) (u_n - u_{n-1})`` (midpoint start:
``e = ds (u_{n+1/2} - u_n)``), an embedded pair of orders 2 and 1, with the step size selection of
Hairer, Norsett & Wanner, *Solving ODEs I*, II.4,
``ds_new = ds min(facmax, max(facmin, fac err^(-1/(q+1))))``, ``q = 1``, ``fac = 0.9``. Here
``err = max_nodes |e| / (tol ell)`` (the maximum norm, which II.4 names beside the root mean
square; ``ell`` the run's length scale: the charge height for the squeeze, the initial front
radius for the disk). A step with ``err <= 1`` is accepted; otherwise it is rejected and retried
with ``facmax = 1/2, facmin = 1/10`` (at least halved). After an accepted step the next one may
grow with ``facmax = 2, facmin = 1`` (an accepted step never shrinks the next: an AB2 retry costs
no solve), never beyond the output interval, so a run whose steps all meet the tolerance takes
exactly the output grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["INTEGRATORS", "MAX_HALVINGS", "Predictor", "StepControl", "Stepper"]

Array = NDArray[np.float64]
INTEGRATORS = ("ab2", "euler")
#: The smallest step is the output interval over ``2**MAX_HALVINGS``.
MAX_HALVINGS = 16
#: The highest order of the extrapolated first guess of a nonlinear solve (:class:`Predictor`).
PREDICTOR_ORDER = 2
_FAC, _FACMAX, _FACMIN = 0.9, 2.0, 0.1  # safety factor and growth limits (Hairer et al., II.4)


@dataclass
class Stepper:
    """The scheme and the history it needs (the previous step's rates and step size)."""

    scheme: str = "ab2"
    u_prev: Array | None = None
    L_prev: Array | None = None
    ds_prev: float | None = None

    def __post_init__(self) -> None:
        if self.scheme not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.scheme!r}")

    @property
    def needs_start(self) -> bool:
        """Whether the next step is the midpoint start of AB2 (no history yet)."""
        return self.scheme == "ab2" and self.u_prev is None

    def rates(self, u: Array, L: Array, ds: float) -> tuple[Array, Array]:
        """The node velocity and velocity gradient (per unit drive speed) to step ``ds`` with."""
        if self.scheme == "euler":
            return u, L
        r = ds / self.ds_prev
        a, b = 1.0 + 0.5 * r, 0.5 * r
        return a * u - b * self.u_prev, a * L - b * self.L_prev

    def error(self, u: Array, ds: float, u_mid: Array | None = None) -> Array | None:
        """The node-velocity difference whose ``ds`` multiple estimates the local error:
        ``ds (r/2) (u_n - u_{n-1})`` (AB2 against Euler), ``ds (u_mid - u_n)`` at the midpoint
        start; ``None`` for Euler's first step (no history, no estimate)."""
        if u_mid is not None:
            return ds * (u_mid - u)
        if self.u_prev is None:
            return None
        return (0.5 * ds * ds / self.ds_prev) * (u - self.u_prev)

    def push(self, u: Array, L: Array, ds: float) -> None:
        """Remember the step just taken."""
        self.u_prev, self.L_prev, self.ds_prev = u, L, ds

    def state(self) -> dict[str, Array]:
        """Arrays for a checkpoint (empty before the first step)."""
        if self.u_prev is None:
            return {}
        return {"u_prev": self.u_prev, "L_prev": self.L_prev, "dt_prev": np.array(self.ds_prev)}

    def restore(self, arrays: dict[str, Array]) -> None:
        """Inverse of :meth:`state`."""
        if "u_prev" in arrays:
            self.push(arrays["u_prev"], arrays["L_prev"], float(arrays["dt_prev"]))


@dataclass
class StepControl:
    """Step size control over an output interval (module docstring; Hairer et al., II.4).

    ``tol``: the largest local error of a step relative to ``length`` (mm). ``ds_next``: the
    proposed step (``None``: the whole output interval); ``accepted``/``rejected`` substeps,
    ``smallest`` step taken and ``largest_error`` (``err`` of an accepted step) for the record.
    """

    tol: float
    length: float
    ds_next: float | None = None
    accepted: int = 0
    rejected: int = 0
    smallest: float | None = None
    largest_error: float = 0.0

    def __post_init__(self) -> None:
        for name in ("tol", "length"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")

    def first(self, remaining: float) -> float:
        """The step to try from here: the proposal, or the rest of the interval when that is at
        most the proposal (to one part in 1e9, so that round-off leaves no sliver step)."""
        if self.ds_next is None or remaining <= self.ds_next * (1.0 + 1e-9):
            return remaining
        return self.ds_next

    def norm(self, e: Array | None) -> float:
        """``err = max |e| / (tol length)`` over the nodes of ``e`` ((n, dim) node vectors)."""
        if e is None or e.size == 0:
            return 0.0
        return float(np.sqrt(np.max(np.sum(e * e, axis=-1)))) / (self.tol * self.length)

    def accept(self, ds: float, err: float, interval: float) -> None:
        """Record an accepted step and propose the next (at most ``interval``)."""
        self.accepted += 1
        self.smallest = ds if self.smallest is None else min(self.smallest, ds)
        self.largest_error = max(self.largest_error, err)
        grow = _FACMAX if err <= 0.0 else min(_FACMAX, max(1.0, _FAC * err**-0.5))
        new = ds * grow
        self.ds_next = None if new >= interval * (1.0 - 1e-9) else new

    def reject(self, ds: float, err: float) -> float:
        """Record a rejected step; returns the smaller step to retry with."""
        self.rejected += 1
        return ds * min(0.5, max(_FACMIN, _FAC * err**-0.5))

    def state(self) -> dict[str, Array]:
        """Arrays for a checkpoint."""
        return {"ds_next": np.array(np.nan if self.ds_next is None else self.ds_next),
                "substeps": np.array([self.accepted, self.rejected]),
                "ds_smallest": np.array(np.nan if self.smallest is None else self.smallest),
                "err_largest": np.array(self.largest_error)}  # fmt: skip

    def restore(self, arrays: dict[str, Array]) -> None:
        """Inverse of :meth:`state` (a checkpoint without it: the fresh control)."""
        if "ds_next" not in arrays:
            return
        nxt, small = float(arrays["ds_next"]), float(arrays["ds_smallest"])
        self.ds_next = None if np.isnan(nxt) else nxt
        self.smallest = None if np.isnan(small) else small
        self.accepted, self.rejected = (int(v) for v in arrays["substeps"])
        self.largest_error = float(arrays["err_largest"])

    def summary(self) -> dict[str, float | int | None]:
        """The substep history for ``results.json`` (``tol`` None: step control off)."""
        tol = self.tol if np.isfinite(self.tol) else None
        return {"tol": tol, "length": self.length, "accepted": self.accepted,
                "rejected": self.rejected, "smallest": self.smallest,
                "largest_error": self.largest_error}  # fmt: skip


@dataclass
class Predictor:
    """The first guess of a state's nonlinear solve, extrapolated from the last solves.

    The mesh is Lagrangian, so a solution dof belongs to the same material point from one
    state to the next, and the solution per unit drive speed ``x = up / w`` (velocity and
    pressure) is a smooth function of the travel ``s``. The guess at ``s`` is the polynomial
    extrapolation (Lagrange form) through the last ``q + 1`` solves ``(s_j, x_j)``, ``q`` up to
    :data:`PREDICTOR_ORDER`: order 1 is the secant predictor of continuation methods (Allgower &
    Georg, *Introduction to Numerical Continuation Methods*, SIAM 2003), and extrapolating the
    last solutions is how implicit integrators start their Newton iterations (Hairer & Wanner,
    *Solving ODEs II*, IV.8). The error of order ``q`` is ``O(ds^(q+1))`` against ``O(ds)`` of
    the last solution (measured errors: docs/numerics.md, nonlinear iteration).
    """

    s: list[float] = field(default_factory=list)  # travels of the last solves, oldest first
    x: list[Array] = field(default_factory=list)  # their solutions per unit drive speed
    w: float = 1.0  # the drive speed of the last solve

    def push(self, s: float, up: Array, w: float) -> None:
        """Remember the solve at travel ``s`` (solution ``up`` at drive speed ``w``); a solve
        at the travel of the last one (an active-set repeat) replaces it."""
        if self.s and s == self.s[-1]:
            self.s.pop(), self.x.pop()
        keep = PREDICTOR_ORDER + 1
        self.s, self.x, self.w = (self.s + [s])[-keep:], (self.x + [up / w])[-keep:], w

    def increment(self, s: float) -> Array | None:
        """``w (x_q(s) - x_last)``, what the prediction of the highest order ``q`` the history
        allows adds to the last solution (at its speed ``w``); ``None`` without two earlier
        solves before ``s``."""
        t = self.s
        if len(t) < 2 or not all(a < b for a, b in zip(t, [*t[1:], s], strict=True)):
            return None
        guess = np.zeros_like(self.x[-1])
        for j, xj in enumerate(self.x):  # Lagrange extrapolation through all kept solves
            guess += np.prod([(s - tm) / (t[j] - tm) for m, tm in enumerate(t) if m != j]) * xj
        return self.w * (guess - self.x[-1])

    def state(self) -> dict[str, Array]:
        """Arrays for a checkpoint (empty before the first solve)."""
        if not self.s:
            return {}
        return {"pred_s": np.array(self.s), "pred_x": np.array(self.x), "pred_w": np.array(self.w)}

    def restore(self, arrays: dict[str, Array]) -> None:
        """Inverse of :meth:`state` (a checkpoint without it: no prediction for two states)."""
        if "pred_s" in arrays:
            self.s = [float(v) for v in arrays["pred_s"]]
            self.x = [v.copy() for v in arrays["pred_x"]]
            self.w = float(arrays["pred_w"])
