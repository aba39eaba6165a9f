"""Post-processing and files of the squeeze driver: outlines, ellipse fits, JSON, checkpoints.

* Ellipse fit: algebraic least-squares conic ``a x^2 + b xy + c y^2 + d x + e y = 1`` through the
  outline points (Fitzgibbon, Pilu & Fisher 1999, IEEE TPAMI 21:476, without their ellipse
  constraint, which the near-elliptical outlines here do not need), with the polygon's second
  moments (Green's theorem; Steger 1996, "On the calculation of arbitrary moments of polygons") as a
  fallback when the conic is not an ellipse. The outline vertices of the lateral surface lie exactly
  on an ellipse when the flow is homogeneous, so the conic fit is exact there.
* Files are written atomically: to a temporary name in the same folder, then ``os.replace``.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "RunFolder",
    "VTKSeries",
    "atomic_write_bytes",
    "atomic_write_json",
    "boundary_order",
    "fit_ellipse",
    "load_checkpoint",
    "order_by_angle",
    "plate_pressure",
    "plate_regions",
    "polygon_moments",
    "save_checkpoint",
    "signed_area",
]

Array = NDArray[np.float64]


def order_by_angle(xy: Array) -> Array:
    """Order points of a closed outline by their angle about the centroid."""
    c = xy.mean(axis=0)
    return xy[np.argsort(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0]))]


def boundary_order(xy: Array) -> Array:
    """A closed outline given in order along it (either direction), counter-clockwise and
    starting at the point of the smallest angle about the centroid: for a star-shaped outline
    the same as :func:`order_by_angle`, and right for any other (an L-shaped charge)."""
    if signed_area(xy) < 0:
        xy = xy[::-1]
    c = xy.mean(axis=0)
    return np.roll(xy, -int(np.argmin(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0]))), axis=0)


def signed_area(xy: Array) -> float:
    """The area of a closed polygon (k, 2) by the shoelace formula: positive when its points
    run counter-clockwise."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_moments(xy: Array) -> tuple[float, Array, Array]:
    """Area, centroid and central second-moment tensor ``int (x - c)(x - c)^T dA`` of a polygon."""
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    area = 0.5 * cr.sum()
    cx = ((x + xn) * cr).sum() / (6 * area)
    cy = ((y + yn) * cr).sum() / (6 * area)
    ixx = ((x**2 + x * xn + xn**2) * cr).sum() / 12 - area * cx**2
    iyy = ((y**2 + y * yn + yn**2) * cr).sum() / 12 - area * cy**2
    ixy = ((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cr).sum() / 24
    ixy -= area * cx * cy
    return float(area), np.array([cx, cy]), np.array([[ixx, ixy], [ixy, iyy]])


def _moments_ellipse(xy: Array) -> tuple[Array, float, Array]:
    """Ellipse with the polygon's area moments: ``J = (pi a b / 4) diag(a^2, b^2)``."""
    area, c, J = polygon_moments(xy)
    w, V = np.linalg.eigh(J / area)
    ab = 2.0 * np.sqrt(np.maximum(w[::-1], 0.0))
    v = V[:, 1]
    return ab, float(np.arctan2(v[1], v[0])), c


def fit_ellipse(xy: Array) -> dict[str, Any]:
    """Fit an ellipse to outline points ``xy`` (n, 2).

    Returns ``semi_axes`` (major first, same unit as ``xy``), ``angle`` (radians, of the major axis
    from ``e1``, in ``(-pi/2, pi/2]``), ``center`` and ``method`` (``"conic"`` or ``"moments"``).
    """
    xy = np.asarray(xy, dtype=float)
    c0 = xy.mean(axis=0)
    s = np.abs(xy - c0).max()
    p = (xy - c0) / s
    M = np.column_stack([p[:, 0] ** 2, p[:, 0] * p[:, 1], p[:, 1] ** 2, p[:, 0], p[:, 1]])
    coef, *_ = np.linalg.lstsq(M, np.ones(len(p)), rcond=None)
    a, b, c, d, e = coef
    Q = np.array([[a, b / 2], [b / 2, c]])
    method = "conic"
    try:
        ctr = np.linalg.solve(2 * Q, -np.array([d, e]))
        k = 1.0 + ctr @ Q @ ctr  # (x - ctr)^T Q (x - ctr) = k
        w, V = np.linalg.eigh(Q / k)
        if not np.all(w > 0):
            raise np.linalg.LinAlgError("not an ellipse")
        ab = 1.0 / np.sqrt(w)  # ascending w -> descending axes
        v = V[:, 0]
        semi, ang, center = ab * s, float(np.arctan2(v[1], v[0])), ctr * s + c0
    except np.linalg.LinAlgError:
        semi, ang, center = _moments_ellipse(xy)
        method = "moments"
    ang = (ang + np.pi / 2) % np.pi - np.pi / 2
    if np.isclose(ang, -np.pi / 2):
        ang = np.pi / 2
    return {"semi_axes": np.asarray(semi), "angle": ang, "center": np.asarray(center),
            "method": method}


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Mode of the files written (``0666`` less the process's umask, as ``open`` would give).
FILE_MODE = 0o666 & ~_umask()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``
    (the file gets :data:`FILE_MODE`, not the temporary file's 0600)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        os.fchmod(fd, FILE_MODE)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def jsonable(x: Any) -> Any:
    """``x`` with numpy arrays and scalars as lists and floats (NaN and Inf as ``None``)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        if x.dtype.kind in "iub" or (x.dtype.kind == "f" and np.isfinite(x).all()):
            return x.tolist()  # plain floats and ints already: no walk over the elements
        return jsonable(x.tolist())
    if isinstance(x, np.floating | float):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def atomic_write_json(path: Path, obj: Any) -> None:
    """Write ``obj`` (numpy arrays allowed; NaN -> null) as JSON, atomically: dictionaries one
    key a line, indented; everything else on the key's line (json's C encoder: ``indent=``
    would take the pure-Python one, 10x slower on the per-step histories)."""
    atomic_write_bytes(path, _dumps(jsonable(obj)).encode())


def _dumps(x: Any, level: int = 0) -> str:
    if isinstance(x, dict) and x:
        pad = " " * (level + 1)
        items = (f"{pad}{json.dumps(k)}: {_dumps(v, level + 1)}" for k, v in x.items())
        return "{\n" + ",\n".join(items) + "\n" + " " * level + "}"
    return json.dumps(x)


def save_checkpoint(path: Path, arrays: dict[str, Array], meta: dict[str, Any]) -> None:
    """Save arrays plus a JSON ``meta`` string as ``.npz``, atomically."""
    import io

    buf = io.BytesIO()
    np.savez(buf, __meta__=np.array(json.dumps(jsonable(meta))), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: Path) -> tuple[dict[str, Array], dict[str, Any]]:
    """Inverse of :func:`save_checkpoint`."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if k != "__meta__"}
        meta = json.loads(str(z["__meta__"]))
    return arrays, meta


class VTKSeries:
    """A ParaView series (``vtk/<name>.pvd`` + one ``.vtu`` per call) of an FE state: velocity,
    pressure, the element orientation ``A`` (9 components) and ``eta_iiso``; and, for a 3D flow
    with plates (walls normal to ``e3`` that are not symmetry planes), the surface series
    ``vtk/plates/<name>_plates.pvd`` of the plate faces with ``plate_pressure`` (Pa), the normal
    compressive traction ``-sigma_33`` of the adjacent element (:func:`plate_pressure`).

    ``fe`` is a :class:`fiberflow.fem.flow.LagrangianFlow` (or anything with ``mesh``, ``S.up``,
    ``gA`` and ``geta``); the writer is created on the first call, so a run that fails before its
    first good step leaves no empty series. A resumed run (``resume_time``: the time of the
    state it resumes from) keeps the entries written before it and adds its own files under a
    new name, so the series covers the whole run.
    """

    def __init__(self, fe: Any, folder: Path, name: str, resume_time: float | None = None) -> None:
        self.fe, self.folder, self.name, self._vtk = fe, Path(folder), name, None
        self.master = self.folder / "vtk" / f"{name}.pvd"
        self.kept: list[str] = []
        self.prefix = name
        self.plates = plate_regions(fe)
        self._plates_vtk, self._plates_elems = None, None
        self.kept_plates: list[str] = []
        if resume_time is not None and self.master.exists():
            self.kept = [d for d in _datasets(self.master) if _before(d, resume_time)]
            plates = self.folder / "vtk" / "plates" / f"{name}_plates.pvd"
            self.kept_plates = [d for d in _datasets(plates) if _before(d, resume_time)]
            n = len(list(self.master.parent.glob(f"{name}_resume*.pvd")))
            self.prefix = f"{name}_resume{n + 1}"

    def write(self, A: Array, time: float) -> None:
        from ngsolve import VTKOutput

        fe = self.fe
        fe.gA.vec.FV().NumPy()[:] = np.asarray(A).reshape(-1)
        vtk = self.folder / "vtk"
        if self._vtk is None:
            vtk.mkdir(parents=True, exist_ok=True)
            u, p = fe.S.up.components
            self._vtk = VTKOutput(fe.mesh, coefs=[u, p, fe.gA, fe.geta],
                                  names=["velocity", "pressure", "A", "eta_iiso"],
                                  filename=str(vtk / self.prefix))  # fmt: skip
        self._vtk.Do(time=float(time))
        if self.plates:
            self._write_plates(float(time))
        if self.prefix != self.name:  # merge this segment into the whole run's series
            own = _datasets(vtk / f"{self.prefix}.pvd")
            atomic_write_bytes(self.master, _pvd(self.kept + own).encode())
            if self.plates:
                own = _datasets(vtk / "plates" / f"{self.prefix}_plates.pvd")
                atomic_write_bytes(vtk / "plates" / f"{self.name}_plates.pvd",
                                   _pvd(self.kept_plates + own).encode())  # fmt: skip

    def _write_plates(self, time: float) -> None:
        from ngsolve import BND, BitArray, BoundaryFromVolumeCF, VTKOutput

        fe = self.fe
        if self._plates_vtk is None:
            (self.folder / "vtk" / "plates").mkdir(parents=True, exist_ok=True)
            on = fe.mesh.Boundaries(self.plates).Mask()
            self._plates_elems = BitArray(on)
            self._plates_vtk = VTKOutput(
                fe.mesh, coefs=[BoundaryFromVolumeCF(plate_pressure(fe.S))],
                names=["plate_pressure"],
                filename=str(self.folder / "vtk" / "plates" / f"{self.prefix}_plates"))  # fmt: skip
        self._plates_vtk.Do(time=time, vb=BND, drawelems=self._plates_elems)


def plate_regions(fe: Any) -> str:
    """The ``|``-joined plate regions of a 3D flow: walls normal to ``e3`` (moving or at rest),
    not symmetry planes (``""``: none)."""
    from .boundaries import SymmetryPlane, Wall

    if getattr(fe, "dim", 3) != 3:
        return ""
    conds = getattr(getattr(fe, "S", None), "conditions", ())
    return "|".join(c.region for c in conds
                    if isinstance(c, Wall) and not isinstance(c, SymmetryPlane)
                    and c.normal == 2)  # fmt: skip


def plate_pressure(S: Any) -> Any:
    """The compressive normal stress ``-sigma_33 = p - gamma div u - tau_33`` (Pa) of the Stokes
    solution of ``S`` (:class:`fiberflow.fem.stokes.StokesSolver`), with ``tau = V : eps(u)``
    (Mandel) and the grad-div term as in the discrete reaction (the plate force integrates it:
    :func:`fiberflow.fem.probes.plate_force`)."""
    from ngsolve import div

    u, p = S.up.components
    tau = S.visc.Reshape((S.nm, S.nm)) * S.strain(u)
    return p - S.gamma * div(u) - tau[2]


def _datasets(pvd: Path) -> list[str]:
    """The ``<DataSet .../>`` lines of a ParaView collection file (empty if unreadable)."""
    try:
        text = pvd.read_text(encoding="utf-8")
    except OSError:
        return []
    return [ln.strip() for ln in text.splitlines() if ln.strip().startswith("<DataSet")]


def _before(dataset: str, time: float) -> bool:
    """Whether a ``.pvd`` entry is of a state before ``time``: NGSolve writes the times with six
    significant digits, so an entry within 1e-5 (relative) of ``time`` is that state itself."""
    return _timestep(dataset) < time - 1e-5 * abs(time)


def _timestep(dataset: str) -> float:
    m = re.search(r'timestep="([^"]+)"', dataset)
    return float(m.group(1)) if m else -math.inf


def _pvd(datasets: list[str]) -> str:
    body = "\n".join(datasets)
    return ('<?xml version="1.0"?>\n<VTKFile type ="Collection" version="1.0" '
            f'byte_order="LittleEndian">\n<Collection>\n{body}\n</Collection>\n</VTKFile>\n')


class RunFolder:
    """The output folder of one run, held for its duration (a context manager).

    A lock file (``.fiberflow.lock``, the process id) refuses a second run writing to the same
    folder at the same time (a lock left by a process that no longer exists is taken over).
    Without ``resume``, a folder holding an earlier run (``results.json``) is refused when that
    run had other parameters, unless ``overwrite``; its files (results, checkpoints, the VTU
    series) are removed before the new run starts, so no file of the old run is left behind.
    """

    LOCK = ".fiberflow.lock"

    def __init__(self, folder: Path, meta: dict[str, Any], *, resume: bool, overwrite: bool,
                 comm: Any | None = None) -> None:  # fmt: skip
        self.folder, self.meta, self.resume, self.overwrite = Path(folder), meta, resume, overwrite
        self.comm, self.lock, self.held = comm, Path(folder) / self.LOCK, False

    def __enter__(self) -> RunFolder:
        """Rank 0 checks, locks and clears; every rank raises the same error (MPI)."""
        from .parallel import first_error, is_root

        msg = None
        if is_root(self.comm):
            try:
                self._open()
            except ValueError as exc:
                msg = str(exc)
        msg = first_error(msg, self.comm)  # also the barrier before any rank writes
        if msg is not None:
            self._release()
            raise ValueError(msg)
        return self

    def __exit__(self, *exc: Any) -> None:
        self._release()

    def _open(self) -> None:
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"the output folder {self.folder} is an existing file")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"cannot create the output folder {self.folder}: {exc}") from None
        self._acquire()
        if not self.resume:
            self._clear_earlier_run()

    def _acquire(self) -> None:
        for _ in range(2):
            try:
                fd = os.open(self.lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, FILE_MODE)
            except FileExistsError:
                if _alive(self.lock):
                    raise ValueError(
                        f"another run (process {self.lock.read_text().strip()}) is writing to "
                        f"{self.folder}; wait for it or choose another output folder") from None
                self.lock.unlink(missing_ok=True)  # stale: its process is gone
                continue
            except OSError as exc:
                raise ValueError(f"cannot write to the output folder {self.folder}: {exc}"
                                 ) from None  # fmt: skip
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            self.held = True
            return
        raise ValueError(f"cannot lock the output folder {self.folder}")

    def _release(self) -> None:
        if self.held:
            self.lock.unlink(missing_ok=True)
            self.held = False

    def _clear_earlier_run(self) -> None:
        results = self.folder / "results.json"
        earlier = results.exists() or any(self.folder.glob("checkpoint*.npz"))
        if not earlier:
            return
        if results.exists():
            try:
                old = json.loads(results.read_text(encoding="utf-8"))["info"]["meta"]
            except (OSError, ValueError, KeyError, TypeError):
                old = None
            mine = jsonable(self.meta)
            same = isinstance(old, dict) and all(
                old.get(k) == v for k, v in mine.items() if k != "solver")  # fmt: skip
            if not (same or self.overwrite):
                raise ValueError(
                    f"{self.folder} holds an earlier run with other parameters "
                    "(results.json); continue it with --resume, choose another output folder, "
                    "or replace it with --overwrite")  # fmt: skip
        for pattern in ("results.json", "results.json.*.tmp", "checkpoint*.npz",
                        "checkpoint*.npz.*.tmp", "orientation.csv", "vtk/*.vtu", "vtk/*.pvd",
                        "vtk/plates/*.vtu", "vtk/plates/*.pvd"):
            for f in self.folder.glob(pattern):
                f.unlink(missing_ok=True)


def _alive(lock: Path) -> bool:
    """Whether the process named in ``lock`` still runs (on this machine)."""
    try:
        pid = int(lock.read_text().strip())
    except (OSError, ValueError):
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
