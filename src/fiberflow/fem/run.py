"""The time loop of a Lagrangian run, its histories and its files.

A :class:`Run` advances a :class:`~fiberflow.fem.flow.LagrangianFlow` over a grid of drive travels
``s`` (plate displacement, gate travel): at each state it solves, lets the configuration
(:class:`Problem`) record its outputs, and steps nodes and orientation with the
:class:`~fiberflow.fem.stepper.Stepper`. Files, in the output folder: ``results.json`` (written
atomically after every step), ``checkpoint.npz`` (the state a resume continues from; per rank
under MPI) and the ParaView series ``vtk/<name>.pvd``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..orientation import AdmissibilityError
from . import output as _out
from . import parallel as _par
from .errors import AccuracyError, NonFiniteError, OrientationError, SimulationError
from .flow import LagrangianFlow
from .stepper import MAX_HALVINGS, Predictor, StepControl, Stepper

__all__ = ["Problem", "Run", "checkpoint_name", "resume_found"]

Array = NDArray[np.float64]
#: Default ``step_tol``: the largest local error of a step in the node positions, relative to the
#: run's length scale (the charge height ``h0`` for the squeeze, the initial front radius for the
#: disk). The loosest tolerance that still takes the 95 %-in-2-steps slip squeeze through the 1 %
#: volume guard (0.9 % drift, semi-axes within 0.7 %), and the tightest under which every pinned
#: regression run (no-slip IISO, 2 % per step: largest estimate 0.0193) and the four paper runs
#: (largest 0.0015) keep their steps (docs/numerics.md section 7).
STEP_TOL = 0.02


class Problem(Protocol):
    """What a configuration (squeeze, disk, ...) tells the run loop."""

    name: str  # the ParaView series name
    meta: dict[str, Any]  # the parameters (results.json, checkpoint check)
    grid: Array  # drive travels of the output states (mm)
    min_jacobian: float
    max_stretch: float | None

    def speed(self, s: float) -> tuple[float, float]:
        """``(w, w_s)``: the drive speed at travel ``s`` and the (positive) speed to solve at."""

    def time(self, k: int) -> float:
        """Time (s) of output state ``k``."""

    def record(self, run: Run, w: float, w_s: float, its: int, D: Array) -> None:
        """Append the outputs of state ``run.k`` to ``run.hist`` and ``run.series``."""

    def result(self, run: Run) -> Any:
        """The result object of the histories so far."""

    def results_json(self, run: Run) -> dict[str, Any]:
        """The content of ``results.json``."""

    def progress(self, run: Run) -> str:
        """One line for the progress bar."""


def checkpoint_name(comm: Any | None) -> str:
    """``checkpoint.npz``; under MPI one file per rank, ``checkpoint-rank<r>of<n>.npz``."""
    if comm is None:
        return "checkpoint.npz"
    return f"checkpoint-rank{comm.rank}of{comm.size}.npz"


def resume_found(path: Path, comm: Any | None) -> bool:
    """Whether ``path`` (this rank's checkpoint) exists; under MPI every rank must have its own,
    and checkpoints of another number of ranks (or of a serial run) are refused."""
    if comm is None:
        if not path.exists() and any(path.parent.glob("checkpoint-rank*.npz")):
            raise ValueError(
                f"cannot resume in {path.parent}: it holds the per-rank checkpoints of an MPI "
                "run; resume it with mpirun and the same number of ranks"
            )
        return path.exists()
    have = comm.allgather(path.exists())
    if all(have):
        return True
    others = sorted(p.name for p in path.parent.glob("checkpoint*.npz"))
    if any(have) or others:
        raise ValueError(
            f"cannot resume in {path.parent}: the checkpoint files there ({', '.join(others)}) "
            f"are not one per rank of this {comm.size}-rank run; resume with the number of "
            "ranks (or serially) as the run that wrote them"
        )
    return False


class Run:
    """Time loop, histories (``hist``: one value per state; ``series``: one array per state)
    and files of one run."""

    def __init__(self, flow: LagrangianFlow, problem: Problem, A0: Array, *,
                 hist_keys: tuple[str, ...], series_keys: tuple[str, ...],
                 D_guess: Array | None, out: str | Path | None, vtk: bool = True,
                 vtk_every: int | None = None, progress: bool = False,
                 integrator: str = "ab2", overwrite: bool = False,
                 volume_tol: float = 1e-2, step_tol: float = STEP_TOL,
                 length: float = 1.0) -> None:  # fmt: skip
        self.flow, self.problem = flow, problem
        self.n_steps = len(problem.grid) - 1
        self.A = np.broadcast_to(A0, (flow.ne, 3, 3)).copy()
        self.k = 0
        self.D_guess = D_guess
        self.stepper = Stepper(integrator)
        self.predictor = Predictor()  # the first guess of the exact Newton solves
        self.predict = True  # off where the Dirichlet set changes between solves (a mold)
        self.control = StepControl(step_tol, length)
        problem.meta.setdefault("step_tol", step_tol)  # another tolerance takes other steps
        self.hist: dict[str, list] = {k: [] for k in hist_keys}
        self.series: dict[str, list] = {k: [] for k in series_keys}
        self.info: dict[str, Any] = {"meta": problem.meta}
        self.out = Path(out) if out is not None else None
        self.root = _par.is_root(flow.comm)  # writes results.json and shows the progress bar
        name = checkpoint_name(flow.comm)
        self.ckpt_path = (self.out / name) if self.out else Path("/nonexistent")
        self.vtk_on, self.vtk = vtk and self.out is not None, None
        self.vtk_every = vtk_every or max(1, self.n_steps // 20)
        self.progress = progress and self.root
        self.overwrite, self.volume_tol = overwrite, volume_tol
        self.volume0 = float(np.sum(flow.element_volumes()))  # this rank's initial volume
        self.stretch = 1.0  # largest cell stretch after the last step
        self.corrections = np.zeros(2)  # planar corrections: element-steps, largest |A_33|

    def set_D_guess(self, D: Array) -> None:
        """Initial element rates (symmetrized), checked for shape and finiteness."""
        D = np.asarray(D, dtype=float)
        if D.shape != (self.flow.ne, 3, 3):
            raise ValueError(f"D_init must have shape ({self.flow.ne}, 3, 3), got {D.shape}")
        if not np.all(np.isfinite(D)):
            raise ValueError("D_init contains NaN or Inf")
        self.D_guess = 0.5 * (D + np.swapaxes(D, 1, 2))

    # -------------------------------------------------------------------------- persistence
    def save(self) -> None:
        if self.out is None:
            return
        flow = self.flow
        arrays = {"disp": flow.disp.vec.FV().NumPy().copy(), "A": self.A,
                  "up": flow.S.up.vec.FV().NumPy().copy(), "stretch": np.array(self.stretch),
                  "nonlinear": np.array([flow.nonlinear.warm, flow.nonlinear.newton]),
                  "step": np.array(self.k)}  # fmt: skip
        arrays |= self.stepper.state() | self.control.state() | self.predictor.state()
        arrays["corrections"] = self.corrections
        arrays |= self.extra_state()
        if self.D_guess is not None:
            arrays["D_guess"] = self.D_guess
        if self.flow.comm is not None:  # this rank's piece: resume checks it is the same one
            arrays["xyz0"] = self.flow.xyz0
        for key, vals in self.hist.items():
            arrays["h_" + key] = np.array(vals, dtype=float)
        for key, items in self.series.items():
            for i, o in enumerate(items):
                arrays[f"o_{key}_{i}"] = o
        _out.save_checkpoint(self.ckpt_path, arrays, self.problem.meta)
        self.write_results()

    def load(self) -> None:
        """Continue from the checkpoint (refused when it is for other parameters)."""
        arrays, meta = _out.load_checkpoint(self.ckpt_path)
        mine = _out.jsonable(self.problem.meta)
        diff = [k for k in mine if k in meta and meta[k] != mine[k] and k != "solver"]
        if diff:
            raise ValueError(f"checkpoint {self.ckpt_path} is for other parameters: {diff}")
        if self.flow.comm is not None:
            self._check_piece(arrays)
        self.flow.disp.vec.FV().NumPy()[:] = arrays["disp"]
        self.A = arrays["A"].copy()
        self.D_guess = arrays["D_guess"].copy() if "D_guess" in arrays else None
        self.k = int(arrays["step"])
        self.stepper.restore(arrays)
        self.control.restore(arrays)
        self.predictor.restore(arrays)
        self.corrections = arrays.get("corrections", np.zeros(2)).copy()
        self.restore_extra(arrays)
        if "up" in arrays:  # the solver state the next step starts from (bit-identical resume)
            self.flow.S.up.vec.FV().NumPy()[:] = arrays["up"]
            self.stretch = float(arrays["stretch"])
            self.flow.nonlinear.warm, self.flow.nonlinear.newton = map(bool, arrays["nonlinear"])
        n_rec = len(arrays["h_" + next(iter(self.hist))])
        for key in self.hist:  # counters a checkpoint of an older version lacks: zero
            self.hist[key] = list(arrays.get("h_" + key, np.zeros(n_rec)))
        for key in self.series:
            self.series[key] = [arrays[f"o_{key}_{i}"] for i in range(n_rec)
                                if f"o_{key}_{i}" in arrays]  # fmt: skip
        self.info["resumed_at_step"] = self.k

    def extra_state(self) -> dict[str, Array]:
        """Arrays of a subclass's own state for the checkpoint (none here)."""
        return {}

    def restore_extra(self, arrays: dict[str, Array]) -> None:
        """Restore :meth:`extra_state` from a checkpoint's ``arrays`` (nothing here)."""

    def _check_piece(self, arrays: dict[str, Array]) -> None:
        """Refuse (on every rank) a per-rank checkpoint of another mesh partition, or per-rank
        checkpoints of different steps."""
        xyz = arrays.get("xyz0")
        same = xyz is not None and xyz.shape == self.flow.xyz0.shape and np.array_equal(
            xyz, self.flow.xyz0)  # fmt: skip
        msg = None if same else f"{self.ckpt_path} holds another piece of the mesh"
        steps = self.flow.comm.allgather(int(arrays["step"]))  # a run stopped between two saves
        if msg is None and len(set(steps)) > 1:
            msg = f"the per-rank checkpoints are of different steps {steps}"
        msg = _par.first_error(msg, self.flow.comm)
        if msg is not None:
            raise ValueError(
                f"cannot resume: {msg}; resume with the same number of MPI ranks "
                "and the same fiberflow/netgen versions, or start afresh"
            )

    def write_results(self) -> None:
        if self.out is None or not self.root:  # every rank holds the same histories
            return
        d = self.problem.results_json(self)
        d["complete"] = self.k > self.n_steps  # False while running or after a failure
        _out.atomic_write_json(self.out / "results.json", d)

    def write_orientation(self) -> None:
        """``orientation.csv``: the orientation per element at the end, for mapping onto a
        structural model: centroid ``x, y, z`` (mm, current configuration), volume (mm^3) and the
        six components ``A11, A22, A33, A23, A13, A12`` (all ranks' elements, written by rank 0)."""
        if self.out is None:
            return
        A = self.A
        rows = np.column_stack([self.flow.element_centroids(), self.flow.element_volumes(),
                                A[:, 0, 0], A[:, 1, 1], A[:, 2, 2], A[:, 1, 2], A[:, 0, 2],
                                A[:, 0, 1]])  # fmt: skip
        rows = _par.gather_rows(rows.reshape(-1, 10), self.flow.comm)
        if self.root:
            import io

            buf = io.StringIO()
            np.savetxt(buf, rows, delimiter=",", fmt="%.10g",
                       header="x,y,z,volume,A11,A22,A33,A23,A13,A12", comments="")  # fmt: skip
            _out.atomic_write_bytes(self.out / "orientation.csv", buf.getvalue().encode())

    def write_vtk(self) -> None:
        if not self.vtk_on:
            return
        if self.vtk is None:
            resumed = self.info.get("resumed_at_step")
            self.vtk = _out.VTKSeries(self.flow, self.out, self.problem.name,
                                      None if resumed is None else self.problem.time(resumed))
        self.vtk.write(self.A, self.problem.time(self.k))

    # ------------------------------------------------------------------------------- steps
    def solve_at(self, s: float) -> tuple[float, float, int, Array, Array, Array]:
        """Solve at drive travel ``s``; returns ``(w, w_s, solves, u/w_s dofs, L/w_s, D)``."""
        w, w_s = self.problem.speed(s)
        predicting = self._predicting()
        if predicting:
            self._predict(s)
        its, D = self.flow.solve(self.A, w_s, self.D_guess, self.k)
        self.D_guess = D
        if predicting:
            self.predictor.push(s, self.flow.S.up.vec.FV().NumPy(), w_s)
        u = self.flow.S.up.components[0].vec.FV().NumPy() / w_s
        return w, w_s, its, u, self.flow.element_L() / w_s, D

    def _predicting(self) -> bool:
        """Whether the solves start from the predictor: a rate-dependent law under the exact
        Newton method, which linearizes at the guess's own rates (a Picard solve, the lagged
        viscosity and a linear law do not depend on the guess)."""
        flow = self.flow
        return self.predict and not flow.law.linear and flow.nonlinear.exact_newton(flow.S)

    def _predict(self, s: float) -> None:
        """Start the solve at travel ``s`` from the extrapolation of the last solutions
        (:class:`~fiberflow.fem.stepper.Predictor`) on the free dofs. The Dirichlet dofs keep
        the last data: a change of the drive speed scales the whole guess as before
        (:meth:`StokesSolver.set_drive_velocity
        <fiberflow.fem.stokes.StokesSolver.set_drive_velocity>`)."""
        flow = self.flow
        inc = self.predictor.increment(s)
        if inc is None:
            return
        x = flow.S.up.vec.FV().NumPy()
        free = np.ones(len(x), dtype=bool)
        free[: flow.S.V.ndof] = ~flow.S.dirichlet_mask()
        x[free] += inc[free]

    def advance(self) -> None:
        """From state ``k`` to ``k + 1``: solve at ``k``, record, update the nodes and ``A``."""
        flow, k, s = self.flow, self.k, self.problem.grid
        t0 = time.perf_counter()
        counts0 = (flow.S.linear_iterations, flow.S.factorizations)
        w, w_s, its, u, L, D = self.solve_at(s[k])
        self.problem.record(self, w, w_s, its, D)
        flow.geta.vec.FV().NumPy()[:] = flow.law.scalar_viscosity(self.A, D)
        if k % self.vtk_every == 0 or k == self.n_steps:
            self.write_vtk()
        if k < self.n_steps:
            its += self._interval(u, L, float(s[k]), float(s[k + 1]))
            self.hist["iterations"][-1] = its
        self.info["substeps"] = self.control.summary()
        self.info["orientation_corrections"] = {"element_steps": int(self.corrections[0]),
                                                "largest": float(self.corrections[1])}
        self._count(t0, counts0)
        self.k = k + 1

    def _interval(self, u: Array, L: Array, s0: float, s1: float) -> int:
        """Substeps from travel ``s0`` to the next output state ``s1`` under the step control
        (:class:`~fiberflow.fem.stepper.StepControl`); returns the extra solves."""
        interval, s, extra = s1 - s0, s0, 0
        ds_min = interval * 0.5**MAX_HALVINGS
        ds = self.control.first(interval)
        while True:
            err, solves = self._step(u, L, s, ds)
            extra += solves
            if err > 1.0:
                if ds <= ds_min * (1.0 + 1e-9):
                    raise AccuracyError(self.k + 1, (
                        f"the local error estimate of the step from travel {s:.6g} mm of size "
                        f"{ds:.3g} mm (the output interval / 2^{MAX_HALVINGS}) is {err:.3g} times "
                        f"step_tol = {self.control.tol:g} (of {self.control.length:g} mm): the "
                        "flow changes faster than the smallest step resolves"))  # fmt: skip
                ds = max(self.control.reject(ds, err), ds_min)
                continue
            self.control.accept(ds, err, interval)
            end = ds >= (s1 - s) * (1.0 - 1e-12)
            s = s1 if end else s + ds
            if end:
                return extra
            _, _, its, u, L, _ = self.solve_at(s)  # the rates at the substep's start
            extra += its
            ds = self.control.first(s1 - s)

    def _step(self, u: Array, L: Array, s: float, ds: float) -> tuple[float, int]:
        """Nodes and orientation from travel ``s`` to ``s + ds``; returns ``(err, solves)``, the
        local error estimate relative to ``step_tol`` and the extra solves. A step with
        ``err > 1`` is undone (nodes, orientation) and leaves the stepper's history alone."""
        flow, extra = self.flow, 0
        d = flow.disp.vec.FV().NumPy()
        d0, A0 = d.copy(), self.A
        if self.stepper.needs_start:  # explicit midpoint (one extra solve)
            d[:] = d0 + 0.5 * ds * u
            flow.set_boundary(s + 0.5 * ds)
            self.A = self._orient(A0, L, 0.5 * ds)
            _, _, extra, u_eff, L_eff, _ = self.solve_at(s + 0.5 * ds)
            e = self.stepper.error(u, ds, u_eff)
        else:
            e = self.stepper.error(u, ds)
            u_eff, L_eff = self.stepper.rates(u, L, ds)
        err = self._error(e)
        if err > 1.0:
            d[:], self.A = d0, A0
            return err, extra
        d[:] = d0 + ds * u_eff
        flow.set_boundary(s + ds)
        self.A = self._orient(A0, L_eff, ds)
        self._count_corrections()
        finite = np.all(np.isfinite(d)) and np.all(np.isfinite(self.A))
        if not _par.all_ranks(finite, flow.comm):
            raise NonFiniteError(self.k + 1, "non-finite displacement or orientation after the "
                                 "update")  # fmt: skip
        self.stretch = flow.check_mesh(self.k + 1, self.problem.min_jacobian,
                                       self.problem.max_stretch)  # fmt: skip
        self._check_volume(self.k + 1)
        self.stepper.push(u, L, ds)
        return err, extra

    def _error(self, e: Array | None) -> float:
        """``err`` of the node-displacement difference ``e`` (dof vector; vertex values, global
        maximum under MPI)."""
        flow = self.flow
        if e is None:
            return 0.0
        n1 = len(e) // flow.dim  # vertex dofs come first in each component
        nodes = e.reshape(flow.dim, n1)[:, : flow.nv].T
        local = self.control.norm(nodes) if flow.nv else None
        return float(_par.maximum(local, flow.comm))

    def _orient(self, A: Array, L: Array, ds: float) -> Array:
        """The orientation update; a closure that leaves the admissible set stops the run."""
        try:
            return self.flow.orient(A, L, ds)
        except AdmissibilityError as e:
            raise OrientationError(self.k + 1, str(e)) from e

    def _count_corrections(self) -> None:
        """Add the planar corrections of the orientation update just taken (element-steps whose
        out-of-plane closure error was removed, :func:`fiberflow.orientation.step`; summed over
        the ranks) and its largest removed ``|A_33|``."""
        info = getattr(self.flow.orient, "info", None) or {}
        n, big = info.get("planar_corrected", 0), info.get("planar_correction", 0.0)
        if self.flow.comm is not None:
            n = _par.total(n, self.flow.comm)
            big = _par.maximum(big, self.flow.comm)
        self.corrections += (float(n), 0.0)
        self.corrections[1] = max(self.corrections[1], float(big))

    def _check_volume(self, step: int) -> None:
        """Stop (:class:`AccuracyError`) when the volume drifted by more than ``volume_tol``
        (relative): the flow is incompressible, so a drift is the time discretization's error."""
        now = _par.total([np.sum(self.flow.element_volumes()), self.volume0], self.flow.comm)
        drift = abs(now[0] / now[1] - 1.0)
        if drift > self.volume_tol:
            raise AccuracyError(step, f"the volume drifted by {drift:.3g} (relative), more than "
                                f"the tolerance {self.volume_tol:g}: the steps are too large "
                                "for this flow; raise n_steps")  # fmt: skip

    def _count(self, t0: float, counts0: tuple[int, int]) -> None:
        """Wall time, Krylov iterations and factorizations of the step just recorded."""
        S = self.flow.S
        self.hist["wall_time"][-1] = time.perf_counter() - t0
        if "linear_iterations" in self.hist:
            self.hist["linear_iterations"][-1] = S.linear_iterations - counts0[0]
            self.hist["factorizations"][-1] = S.factorizations - counts0[1]

    def execute(self) -> Any:
        """Run to the end; on a failure keep what was computed (``partial``, checkpoint). The
        output folder is held (:class:`~fiberflow.fem.output.RunFolder`) for the run."""
        if self.out is None:
            return self._loop()
        with _out.RunFolder(self.out, self.problem.meta, resume="resumed_at_step" in self.info,
                            overwrite=self.overwrite, comm=self.flow.comm):  # fmt: skip
            return self._loop()

    def _loop(self) -> Any:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        cols = (TextColumn(f"[bold]{self.problem.name} {{task.fields[tag]}}"), BarColumn(),
                TextColumn("{task.completed}/{task.total} {task.fields[text]}"),
                TimeElapsedColumn())  # fmt: skip
        tag = f"{self.problem.meta.get('model')}/{self.problem.meta.get('bc', '')}"
        t_start = time.perf_counter()
        if self.k == 0:
            self.save()  # the initial state is the first good state on disk
        with Progress(*cols, disable=not self.progress, transient=False) as bar:
            task = bar.add_task("", total=self.n_steps + 1, completed=self.k, tag=tag, text="")
            while self.k <= self.n_steps:
                try:
                    self.advance()
                except SimulationError as e:
                    self._failed(e)
                    raise
                bar.update(task, advance=1, text=self.problem.progress(self))
                self.save()
        self.info["run_seconds"] = time.perf_counter() - t_start
        self.info["ndof"] = self.flow.S.ndof
        self.write_orientation()
        result = self.problem.result(self)
        self.info["volume_error"] = result.volume_error  # result.info is self.info
        self.write_results()
        return result

    def _failed(self, e: SimulationError) -> None:
        e.partial = self.problem.result(self)
        if self.out:
            e.checkpoint = self.ckpt_path
            e.args = (f"{e.args[0]}; last good state in {self.ckpt_path}",)
            self.write_results()
