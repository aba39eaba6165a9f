"""The constitutive law per element: viscosity matrices from the element orientation and rates.

One ``A`` per element (the element mean is second-order accurate at the centroid; an
element-constant ``D`` keeps the IISO viscosity ``eta_iiso(D)`` well defined, docs/theory.md
section 5). The fourth-order orientation tensor comes from the closure, the secant (or tangent)
viscosity from the model (:mod:`fiberflow.viscosity`), stored as a 6x6 Mandel matrix per element
(Mandel 1965) for the Stokes solver. What the engine needs to know about a model it asks the model
(``linear``, ``symmetric_tangent``): no test of its class.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..closures import SCHEMES as _SCHEMES
from ..closures import closure as _closure
from ..tensors import I4_DEV, from_mandel2, to_mandel2, to_mandel4
from ..viscosity import DEFAULT_ETA, eta_iiso, get_model

__all__ = ["DEFAULT_ETA", "ElementLaw", "FD_STEP", "VISCOSITY_CHUNK", "model_object",
           "moment_closure", "reference_viscosity"]

Array = NDArray[np.float64]
#: Elements per chunk of the viscosity evaluation (bounds its temporary memory).
VISCOSITY_CHUNK = 16384
#: Relative step of the central differences of the secant in :meth:`ElementLaw.secant_derivative`
#: for models without an analytic ``eta_gradient`` (truncation ~1e-12, round-off ~1e-10 relative).
FD_STEP = 1e-5


class ElementLaw:
    """A viscosity model and a closure, evaluated element-wise.

    ``model`` is a :mod:`fiberflow.viscosity` model object, ``closure`` a closure name.
    ``rate_filter``: ``D -> Dbar``, the rates the viscosity is evaluated at (the nonlocal average
    of :mod:`fiberflow.fem.smoothing`; ``None``: the element's own rate). With a filter the law
    has no tangent here (its Jacobian couples the elements): Picard/Anderson only.
    """

    def __init__(self, model: Any, closure: str,
                 rate_filter: Callable[[Array], Array] | None = None) -> None:  # fmt: skip
        self.model, self.closure = model, closure
        self.rate_filter = rate_filter
        self._moment = moment_closure(closure)

    def _rates(self, D: Array | None) -> Array | None:
        """The rates the viscosity sees: ``rate_filter(D)`` when there is one."""
        if D is None or self.rate_filter is None or self.linear:
            return D
        return self.rate_filter(np.asarray(D, dtype=float))

    def _no_filter(self, what: str) -> None:
        if self.rate_filter is not None and not self.linear:
            raise ValueError(f"{what} is not available with a nonlocal rate average "
                             "(iiso_length): use nonlinear = 'anderson' or 'picard'")  # fmt: skip

    @property
    def linear(self) -> bool:
        """Whether the stress is linear in ``D`` (no nonlinear iteration needed)."""
        return bool(self.model.linear)

    def fourth_moment(self, A: Array) -> Array:
        """``AA`` of the closure (unvalidated: the orientation update checks ``A``)."""
        return _closure(A, self._moment, validate=False)

    def secant(self, A: Array, D: Array | None) -> Array:
        """Mandel 6x6 secant viscosity per element (Pa s); ``D`` is ignored by a linear law."""
        return self._chunked(A, self._rates(D), tangent=False)

    def tangent(self, A: Array, D: Array) -> Array:
        """Mandel 6x6 tangent ``d tau / d D`` per element (minor-symmetrized in ``(k, l)``)."""
        self._no_filter("the pointwise Newton tangent")
        return self._chunked(A, D, tangent=True)

    def secant_derivative(self, A: Array, D: Array) -> Array:
        """``N[e, i, j, m] = d V_ij / d D_m`` per element (ne, 6, 6, 6): the derivative of the
        Mandel secant ``V(D)`` with respect to the Mandel components ``D_m`` of the element rate
        (Mandel 1965; zero for a linear law). The consistent Newton tangent of the element-mean
        viscosity needs it (:mod:`fiberflow.fem.nonlinear`).

        A scalar-viscosity law with an analytic ``eta_gradient`` (IISO, ``V = 2 eta_iiso Idev``,
        paper eqs. 7-8) gives ``N = 2 Idev (x) d eta_iiso/dD`` exactly; any other law central
        differences of :meth:`secant` with the step :data:`FD_STEP` times ``|D|``.
        """
        self._no_filter("the exact Newton tangent")
        D = np.asarray(D, dtype=float)
        out = np.zeros((len(A), 6, 6, 6))
        if self.linear:
            return out
        factors = self.secant_factors(A, D)
        if factors is not None:
            V0, g = factors
            return V0[..., None] * g[:, None, None, :]
        for i in range(0, len(A), VISCOSITY_CHUNK):
            s = slice(i, i + VISCOSITY_CHUNK)
            out[s] = self._secant_difference(A[s], D[s])
        return out

    def secant_factors(self, A: Array, D: Array) -> tuple[Array, Array] | None:
        """``(V0, g)`` with ``V(D) = s(D) V0`` and ``g = ds/dD`` (Mandel, (ne, 6, 6) and (ne, 6))
        for a scalar-viscosity law with an analytic ``eta_gradient`` (IISO: ``V0 = 2 Idev``,
        ``s = eta_iiso``, paper eqs. 7-8); ``None`` for any other law (use
        :meth:`secant_derivative`). ``N = V0 (x) g``."""
        if self.linear or not hasattr(self.model, "eta_gradient"):
            return None
        self._no_filter("the exact Newton tangent")
        g = np.empty((len(A), 6))
        for i in range(0, len(A), VISCOSITY_CHUNK):
            s = slice(i, i + VISCOSITY_CHUNK)
            g[s] = to_mandel2(self.model.eta_gradient(D[s], self.fourth_moment(A[s])))
        return np.broadcast_to(2.0 * to_mandel4(I4_DEV), (len(A), 6, 6)), g

    def _secant_difference(self, A: Array, D: Array) -> Array:
        """Central differences of the secant in the six Mandel rate components."""
        AA = self.fourth_moment(A)
        h = FD_STEP * np.maximum(np.linalg.norm(D, axis=(1, 2)), 1e-300)
        out = np.empty((len(A), 6, 6, 6))
        for m in range(6):
            E = from_mandel2(np.eye(6)[m]) * h[:, None, None]
            Vp = to_mandel4(self.model.viscosity_tensor(AA, D + E))
            Vm = to_mandel4(self.model.viscosity_tensor(AA, D - E))
            out[..., m] = (Vp - Vm) / (2.0 * h[:, None, None])
        return out

    def _chunked(self, A: Array, D: Array | None, tangent: bool) -> Array:
        """Evaluated in chunks of :data:`VISCOSITY_CHUNK` elements: the closure's fourth-order
        temporaries (~3 kB per element) would otherwise add ~0.2 GB on 70k elements, on top of
        the factorization that sets the memory peak of large runs. Pointwise, so chunking does
        not change the result."""
        out = np.empty((len(A), 6, 6))
        for i in range(0, len(A), VISCOSITY_CHUNK):
            s = slice(i, i + VISCOSITY_CHUNK)
            out[s] = self._mandel(A[s], None if D is None else D[s], tangent)
        return out

    def _mandel(self, A: Array, D: Array | None, tangent: bool) -> Array:
        AA = self.fourth_moment(A)
        if tangent:
            T = self.model.tangent(D, AA)
            T = 0.5 * (T + np.swapaxes(T, -1, -2))  # minor symmetry in (k, l)
        elif self.linear:
            T = self.model.viscosity_tensor(AA)
        else:
            T = self.model.viscosity_tensor(AA, D)
        # a Newtonian model returns one tensor for all elements: broadcast it to the batch
        return np.broadcast_to(to_mandel4(T), (len(A), 6, 6))

    def isotropic(self, ne: int, eta: float) -> Array:
        """``2 eta Idev`` per element: the first guess of a nonlinear law without one."""
        from ..viscosity import Newtonian

        return np.broadcast_to(to_mandel4(Newtonian(eta=eta).viscosity_tensor()), (ne, 6, 6))

    def scalar_viscosity(self, A: Array, D: Array) -> Array:
        """The dissipation-equivalent scalar viscosity ``eta (1 + 2 beta d:AA[d])`` per element
        (paper eq. 7; ``eta`` for a Newtonian law), for output."""
        beta = getattr(self.model, "beta", 0.0)
        return eta_iiso(self._rates(D), self.fourth_moment(A), self.model.eta, beta)


def moment_closure(closure: str) -> str:
    """The closure of the viscosity's ``AA`` for the orientation closure or scheme ``closure``.

    ``"FEC"`` and ``"ODF"`` (:data:`fiberflow.closures.SCHEMES`) carry only ``A`` per element
    between steps and give ``closure(A, "EXACT")``: for the FEC that is its own fourth moment
    (Montgomery-Smith, Jack & Smith 2011, J. Non-Newton. Fluid Mech. 166:343); for the
    ODF step, which rebuilds a distribution from ``A`` at every step, it is the fourth moment of
    the distribution Jeffery's equation reaches from isotropy with that ``A`` (Montgomery-Smith,
    He, Jack & Smith 2011, J. Fluid Mech. 680:321), at a small fraction of the cost of the
    rebuilt (maximum-entropy) distribution's own moment.
    """
    return "EXACT" if closure.upper() in _SCHEMES else closure


def model_object(model: Any, eta: Any, beta: float | None) -> Any:
    """A viscosity model object from a name (``eta`` default 1e5 Pa s, ``beta`` 99)."""
    if isinstance(model, str):
        return get_model(model, eta=DEFAULT_ETA if eta is None else eta,
                         beta=99.0 if beta is None else beta)  # fmt: skip
    return model


def reference_viscosity(vm: Any, rate: Array) -> float:
    """``eta`` of the model, or its shear-thinning law at the rate ``rate`` (Pa s)."""
    if callable(vm.eta):  # a shear-thinning law
        return float(np.asarray(vm.eta_at(rate)))
    return float(vm.eta)
