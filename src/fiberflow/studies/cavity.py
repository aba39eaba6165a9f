"""A rectangular charge filling a rectangular cavity: IISO against the tensorial model (issue 12).

The charge (80 x 40 mm, 6 mm, fibers along ``x``: ``A0 = diag(0.81, 0.19, 0)``, Folgar-Tucker
``xi = 1``, ``C_I = 0.01``, IBOF, ``R_s = 100``) is pressed between slip plates into a 100 x 56 mm
cavity (:mod:`fiberflow.fem.mold`) until it is full. With slip plates and a homogeneous ``A`` the
flow is homogeneous (paper Sec. 4.1) before and after the first contact, so the FE is exact on a
coarse mesh and each contact has a closed form:

* before any contact the sides scale with the in-plane deformation gradient of the closed form,
  ``x = 40 F11(c)``, ``y = 20 F22(c)`` (:func:`fiberflow.analytic.lubricated.squeeze`; ``F`` stays
  diagonal, ``A0`` being aligned with the axes): the first wall pair is reached where ``40 F11 =
  50`` or ``20 F22 = 30``;
* against one pair of (slip) walls the flow is plane elongation towards the other pair, whatever
  the law, and the cavity fills at ``c_full = 1 - 80 * 40 / (100 * 56) = 0.43`` (volume).

IISO is coaxial (``D11 = D22``, paper Sec. 4.1): it spreads like a Newtonian charge and reaches the
``x`` walls first (at ``1 - 0.8^2 = 0.36``); the tensorial model spreads across the fibers faster,
so which wall fills first is a question of the model. Outputs: front positions (the outline's
extents), the compression at each wall's first contact, the force, the filled fraction and the
mean orientation, with figures. The run ends at the state whose step would close the cavity
(:mod:`fiberflow.fem.mold`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fiberflow.studies._plot import pyplot
from fiberflow.studies.base import Claim, StudyResult, level, save_figure, write_csv

MODELS = ("iiso", "tensorial")
LENGTH, WIDTH, H0 = 80.0, 40.0, 6.0  # the charge (mm)
MOLD = (100.0, 56.0)  # the cavity (mm)
A0 = np.diag([0.81, 0.19, 0.0])
ETA, BETA = 1.0e5, 99.0
C_FULL = 1.0 - LENGTH * WIDTH / (MOLD[0] * MOLD[1])
#: level -> (final compression, maxh, n_steps): 2 % or 1 % compression per step. At 1 % the
#: contacts are within 6e-4 of the closed form and the volume within 3e-4 (0.5 % steps: 1.3e-4
#: and 7e-5), both well inside the claims' 5e-3, for half the run time.
SIZES = {"tiny": (0.1, 40.0, 3), "quick": (0.44, 20.0, 22), "full": (0.44, 10.0, 44)}
#: Contact compressions against the closed form: the AB2 error of the step (2 % per step in the
#: quick run) moves them by O(ds^2); the verification test (1 % steps) found 7e-5 and 3.6e-4.
CONTACT_TOL = 5e-3


def closed_form_contacts(model: str) -> dict[str, float]:
    """Compression at the first contact of each wall pair, from the closed-form homogeneous flow:
    the first pair from ``F(c)``, the other at ``c_full``."""
    from fiberflow.analytic.lubricated import squeeze

    c = np.linspace(0.0, C_FULL, 4001)
    F = np.asarray(squeeze(A0, model, beta=BETA, eta=ETA, compression=c).F)
    out = {}
    for k, ext, wall in (("x", LENGTH / 2 * F[:, 0, 0], MOLD[0] / 2),
                         ("y", WIDTH / 2 * F[:, 1, 1], MOLD[1] / 2)):  # fmt: skip
        i = int(np.argmax(ext >= wall))
        # the crossing, by linear interpolation of the extent between two samples
        out[k] = float(np.interp(wall, ext[i - 1 : i + 1], c[i - 1 : i + 1])) if i else np.inf
    lead = min(out, key=out.get)
    other = "y" if lead == "x" else "x"
    return {lead: out[lead], other: C_FULL}


def _run(model: str, out: Path, quick: bool) -> Any:
    from fiberflow.fem.errors import SimulationError
    from fiberflow.fem.squeeze import simulate

    c_end, maxh, n = SIZES[level(quick)]
    kw = dict(shape="rectangle", length=LENGTH, width=WIDTH, h0=H0, mold_shape="rectangle",
              mold_length=MOLD[0], mold_width=MOLD[1], bc="slip", compression=c_end,
              n_steps=n, maxh=maxh, layers=1, ramp=0.0, eta=ETA, beta=BETA, progress=False,
              out=out / model, overwrite=True, mold_fill_tol=2e-3)  # fmt: skip
    try:
        return simulate(A0, model, **kw)
    except SimulationError as e:  # keep what was computed
        if e.partial is None:
            raise
        e.partial.info["failure"] = str(e)
        return e.partial


def _extents(r: Any) -> np.ndarray:
    """Half-extents (n, 2) of the midplane outline along x and y: the front positions."""
    return np.array([0.5 * np.ptp(xy, axis=0) for xy in r.outline_mid])


def run(out: Path, quick: bool) -> StudyResult:
    """Both models into the cavity; contacts against the closed form, force, fill, orientation."""
    out = Path(out)
    res = {m: _run(m, out, quick) for m in MODELS}
    data = [_table(res, out / "cavity.csv")]
    figures = _plot(res, out / "cavity")
    claims = []
    if level(quick) != "tiny":
        claims += [_contact_claim(res, m) for m in MODELS]
        claims.append(_order_claim(res))
    claims += _force_claims(res) if level(quick) != "tiny" else []
    claims.append(_volume_claim(res))
    notes = [f"{m}: wall contact {res[m].wall_contact}, final fill "
             f"{res[m].fill_fraction[-1]:.4f}, final mean A11 {res[m].A[-1][0, 0]:.4f}, A22 "
             f"{res[m].A[-1][1, 1]:.4f}, {np.mean(res[m].wall_time):.3g} s per step"
             for m in MODELS]  # fmt: skip
    return StudyResult(data=data, figures=figures, claims=claims, notes=notes)


def _table(res: dict, path: Path) -> Path:
    rows = []
    for m, r in res.items():
        ext = _extents(r)
        for k in range(len(r.compression)):
            rows.append([m, float(r.compression[k]), float(ext[k, 0]), float(ext[k, 1]),
                         float(r.force[k]), float(r.fill_fraction[k]), float(r.A[k][0, 0]),
                         float(r.A[k][1, 1])])  # fmt: skip
    return write_csv(path, ["model", "compression", "front_x", "front_y", "force", "fill_fraction",
                            "A11", "A22"], rows)  # fmt: skip


def _contacts(r: Any) -> dict[str, float]:
    """First contact per wall pair (the earlier of the two walls), NaN if not reached."""
    wc = r.wall_contact
    pair = {"x": ("+x", "-x"), "y": ("+y", "-y")}
    return {k: min((wc[w] for w in ws if wc[w] is not None), default=np.nan)
            for k, ws in pair.items()}  # fmt: skip


def _contact_claim(res: dict, model: str) -> Claim:
    fe, cf = _contacts(res[model]), closed_form_contacts(model)
    err = max(abs(fe[k] - cf[k]) for k in cf)
    return Claim(
        f"cavity-{model}-contacts-closed-form",
        "Sec. 4.1 (homogeneous lubricated flow); issue 12 item 7",
        f"{model}: the FE reaches each wall pair at the compression of the closed-form "
        "homogeneous flow (first pair from F(c), the other when the cavity is full)",
        {"FE x": fe["x"], "FE y": fe["y"], "closed form x": cf["x"], "closed form y": cf["y"],
         "largest difference": err},  # fmt: skip
        f"|difference| <= {CONTACT_TOL:g} in compression (time-step error O(ds^2))",
        bool(err <= CONTACT_TOL),
    )


def _order_claim(res: dict) -> Claim:
    first = {m: min(_contacts(res[m]), key=_contacts(res[m]).get) for m in MODELS}
    return Claim(
        "cavity-model-decides-first-wall",
        "Sec. 4.1 (IISO coaxial, the tensorial model not); issue 12 item 6",
        "IISO reaches the x walls first (as a Newtonian charge); the tensorial model, spreading "
        "faster across the fibers, reaches the y walls first",
        {f"first wall pair, {m}": first[m] for m in MODELS},
        "IISO: x; tensorial: y",
        first == {"iiso": "x", "tensorial": "y"},
    )


def _force_ratio(res: dict, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """``F_iiso / F_tensorial`` on IISO's states in ``(0, hi]``."""
    ri, rt = res["iiso"], res["tensorial"]
    ci, ct = np.asarray(ri.compression), np.asarray(rt.compression)
    grid = ci[(ci > 0) & (ci <= hi + 1e-12)]
    return grid, np.interp(grid, ci, ri.force) / np.interp(grid, ct, rt.force)


def _force_claims(res: dict) -> list[Claim]:
    """Before any contact IISO presses harder (the paper's claim); after the tensorial charge
    meets the y walls it must elongate along its fibers, and its force overtakes IISO's."""
    first = min(min(_contacts(r).values()) for r in res.values())
    grid, ratio = _force_ratio(res, _state_before(res["iiso"].compression, first))
    free = Claim(
        "cavity-iiso-higher-force-before-contact",
        "Sec. 4.1 (end), Fig. 6",
        "before either charge meets a wall IISO predicts the higher compression force",
        {"min F_iiso/F_tensorial": float(ratio.min()), "up to compression": float(grid[-1])},
        "ratio > 1 at every compared compression", bool(np.all(ratio > 1.0)))  # fmt: skip
    end = min(float(r.compression[-1]) for r in res.values())
    grid, ratio = _force_ratio(res, end)
    after = ratio[grid > first]
    walls = Claim(
        "cavity-tensorial-force-overtakes-after-contact",
        "issue 12 item 6 (cavity filling)",
        "once the tensorial charge meets the y walls (flow along its fibers) its force exceeds "
        "IISO's until the cavity closes",
        {"max F_iiso/F_tensorial after the first contact": float(after.max()) if after.size
         else float("nan"), "compared up to compression": float(end)},  # fmt: skip
        "ratio < 1 at every compared compression after the first contact",
        bool(after.size and np.all(after < 1.0)))  # fmt: skip
    return [free, walls]


def _state_before(c: Any, limit: float) -> float:
    """The last compression ``c_k`` whose step ends before ``limit`` (``c_{k+1} < limit``): the
    solve at a state already holds the contacts its step will make (a one-step lead)."""
    c = np.asarray(c)
    ok = c[1:] < limit - 1e-12
    return float(c[:-1][ok][-1]) if ok.any() else float(c[0])


def _volume_claim(res: dict) -> Claim:
    drift = {m: float(r.volume_error) for m, r in res.items()}
    return Claim(
        "cavity-volume-conserved",
        "docs/numerics.md (incompressible flow); issue 12 item 4",
        "the charge keeps its volume while it fills the cavity",
        {f"max |V/V0 - 1|, {m}": v for m, v in drift.items()},
        "below 5e-3 (the explicit AB2 update's drift at 2 % steps; 1e-3 at 1 %)",
        bool(max(drift.values()) < 5e-3),
    )


def _plot(res: dict, stem: Path) -> list[Path]:
    from fiberflow.fem.mold import RectangleCavity

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    box = RectangleCavity(*MOLD).boundary()
    for ax, m in zip(axes[0], MODELS, strict=True):
        r = res[m]
        ax.plot(box[:, 0], box[:, 1], "k-", lw=1.5)
        picks = sorted(set(np.linspace(0, len(r.outline_mid) - 1, 6).astype(int).tolist()))
        for k in picks:
            xy = np.vstack([r.outline_mid[k], r.outline_mid[k][:1]])
            ax.plot(xy[:, 0], xy[:, 1], lw=1, label=f"c = {r.compression[k]:.2f}")
        ax.set(aspect="equal", xlabel="x (mm)", ylabel="y (mm)", title=f"{m}: midplane front")
        ax.legend(fontsize=7, loc="center")
    ax = axes[1, 0]
    for m, ls in zip(MODELS, ("-", "--"), strict=True):
        r = res[m]
        ax.plot(r.compression, r.force, ls, label=f"{m} force")
    ax.set(xlabel="compression", ylabel="plate force (N)", title="plate force")
    ax.legend(fontsize=8)
    ax = axes[1, 1]
    for m, ls in zip(MODELS, ("-", "--"), strict=True):
        r = res[m]
        ax.plot(r.compression, r.fill_fraction, ls, label=f"{m} fill fraction")
        ax.plot(r.compression, [a[0, 0] for a in r.A], ls, lw=0.8, label=f"{m} mean A11")
        for v in _contacts(r).values():
            if np.isfinite(v):
                ax.axvline(v, ls=ls, color="grey", lw=0.6)
    ax.set(xlabel="compression", title="filled fraction, mean A11; wall contacts (grey)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, stem)
