"""The task of tracking a measured motion (``kneeforce track``).

The same problem as the predictive one on the same transcription (kneeforce.ocp.collocation:
the equations of motion, the implicit musculotendon dynamics of eqs 20-21, the patellar
equilibrium, the path constraints), with three changes, all the task's:

* the objective is the study's terms (eq 29 by default) plus a
  :class:`~kneeforce.problem.goals.TrackingTerm` weighted by ``objective.tracking_weight``: the
  mean squared error of the measured joint angles (rad^2) and, with a measured ground force,
  of the vertical ground force (in body weights), integrated over the motion and divided by its
  duration.  The measured values at each mesh point are that point's reference (a parameter
  of the per-point functions, not a variable);
* the time horizon is the motion's duration and the mesh a uniform grid over it (the
  measured motion is sampled on the mesh by the spline through its filtered samples,
  kneeforce.motion.filter);
* the initial and final states are free (no end constraints; only the general bounds hold):
  no squat at rest, no standing posture, no steady final activations.  They are tracked like
  the rest.

The initial guess is the measured motion with the muscle forces of static optimization along
it (inverse dynamics, eq 33), the activations that hold them isometrically and the
excitations that hold those.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ...config.schema import ParameterError, spec
from ...model import musculotendon as mt
from ...problem.definition import Posture, Problem, Solver
from ...problem.goals import TrackingTerm
from ..static import OptimizationFailed, StaticOptimizer, steady_activations
from .base import Task

#: the default mesh: intervals per second of motion (the predictive default: 50 over 1 s)
DEFAULT_MESH_RATE_HZ = 50.0
#: the mesh rate's allowed range (kneeforce track --rate, kneeforce.track's ``rate``)
MESH_RATE = spec("Hz", gt=0, le=10000, doc="mesh intervals per second of motion")
#: the mesh's allowed intervals: solver.intervals' range
INTERVALS = {f.name: f.metadata for f in fields(Solver)}["intervals"]


@dataclass
class TrackingReference:
    """A measured motion on the collocation mesh (SI).  ``t`` from 0 (the motion's first
    time in its file is ``time_offset``); ``z``, ``zd``, ``zdd`` (n, n_z) the measured
    coordinates in the order of the model's ``coordinates`` (kneeforce.model.coordinates; x_k
    the file's if ``x_k_measured``, else 0); ``grf_vertical`` (n,) the measured vertical
    ground force under both feet (N) or None.  The tracked angles are the ones the model
    declares tracked."""
    t: np.ndarray
    z: np.ndarray
    zd: np.ndarray
    zdd: np.ndarray
    coordinates: object             # the model's Coordinates
    x_k_measured: bool = False
    grf_vertical: np.ndarray | None = None
    time_offset: float = 0.0

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def tracked(self) -> tuple[str, ...]:
        """The measured joint angles the tracking term follows."""
        return self.coordinates.named("tracked")

    def column(self, name: str, values=None) -> np.ndarray:
        """One coordinate's column of ``values`` (default the measured z)."""
        return (self.z if values is None else values)[:, self.coordinates.index(name)]

    def term(self, weight: float) -> TrackingTerm:
        return TrackingTerm(float(weight), self.duration, self.tracked, self.grf_vertical is not None)

    def values(self) -> np.ndarray:
        """(reference size, mesh points): the measured angles (rad), then the vertical ground
        force (N) when measured: what the tracking term reads at each point."""
        rows = [self.column(n) for n in self.tracked]
        if self.grf_vertical is not None:
            rows.append(np.asarray(self.grf_vertical, float))
        return np.vstack(rows)


def mesh_points(intervals: int, transcription: str) -> int:
    """Mesh points of a transcription (Hermite-Simpson adds the midpoints)."""
    return 2 * intervals + 1 if transcription == "hermite-simpson" else intervals + 1


def default_intervals(duration: float, rate_hz: float | None = None) -> int:
    """Mesh intervals for a motion of ``duration`` s: ``rate_hz`` intervals per second
    (default DEFAULT_MESH_RATE_HZ), within INTERVALS (solver.intervals' range)."""
    rate = DEFAULT_MESH_RATE_HZ if rate_hz is None else float(rate_hz)
    return int(min(INTERVALS["le"], max(INTERVALS["ge"], round(duration * rate))))


def tracking_problem(problem: Problem, reference: TrackingReference, intervals: int) -> Problem:
    """The problem on the motion's horizon: duration = the motion's, the task's postures its
    first and last measured ones (for the record, clipped to the task's ranges so that the
    configuration reloads: they are not imposed), ``intervals``.  Refuses (ParameterError)
    ``solver.mesh_refinement``: the measured motion is the reference at the uniform mesh's points."""
    if problem.solver.mesh_refinement is not None:
        raise ParameterError("solver.mesh_refinement: not with a tracked motion (the measured motion is "
                             "resampled onto the uniform mesh of --intervals or --rate); leave it out of the study")
    ranges = {f.name: (f.metadata["ge"], f.metadata["le"]) for f in fields(Posture)}
    coords = reference.coordinates

    def posture(z):
        # a posture's angles are named by their coordinates' column stems (problem.definition.posture_z)
        v = {c.column: z[coords.index(c.name)] for c in coords if c.column in ranges}
        return Posture(**{k: float(np.clip(x, *ranges[k])) for k, x in v.items()})
    task = replace(problem.task, initial=posture(reference.z[0]), final=posture(reference.z[-1]),
                   duration=reference.duration)      # (a chair, if the study has one, stays)
    p = replace(problem, settings=replace(problem.settings, task=task))
    return p.with_solver(intervals=int(intervals), method="collocation")


class TrackingTask(Task):
    """Track ``reference`` (``problem`` from :func:`tracking_problem`): free end states, the
    tracking term, the reference on the mesh, the measured motion as the initial guess."""

    name = "tracking"
    #: a measured motion may unload as fast as the muscles relax (eq 21's fold; Collocation.solve)
    branch_first = True

    def __init__(self, problem: Problem, reference: TrackingReference):
        super().__init__(problem)
        self.reference_motion = reference
        self.time_offset = reference.time_offset

    def goals(self) -> tuple:
        return (self.reference_motion.term(self.problem.objective.tracking_weight),)

    def _check_mesh(self, t) -> None:
        ref, T = self.reference_motion, self.duration
        if len(t) != len(ref.t) or not np.allclose(t, ref.t, rtol=0, atol=1e-9 * max(1.0, T)):
            raise ValueError(f"tracking: the reference has {len(ref.t)} points over {ref.duration:g} s, "
                             f"the mesh {len(t)} over {T:g} s")

    def reference(self, fm, t) -> np.ndarray:
        self._check_mesh(t)
        return self.reference_motion.values()

    def end_constraints(self, fm) -> tuple:
        """None: the initial and final states are free (and tracked)."""
        return ()

    def initial_guess(self, fm, t):
        """The measured motion; forces, contact location, toe torque and patella from static
        optimization along it (inverse dynamics) with the residual and reserve actuators, which
        take what the muscles cannot (kneeforce analyze's reading; the actuators are not part
        of the tracking problem); activations and excitations that hold the forces
        isometrically.  Frames without a static solution are interpolated.

        Without the actuators a frame the muscles cannot hold within their isometric bounds is
        solved elastic (forces beyond them) or has no solution: on the six windows of the
        track benchmark (README) 23 of the 76 frames of the video squat's 1.70-3.20 s had none,
        and the guess took 3.3-4.0 s of CPU against 0.3 s; with the actuators IPOPT took 48-91
        iterations against 65-133, 64 s of CPU in all against 96 s, to the same objective on
        four windows and to 0.05 % and 0.3 % higher ones on two."""
        self._check_mesh(t)
        body, ref = fm.body, self.reference_motion
        so = StaticOptimizer(fm, actuators=True)
        found = fm.coordinates.named("found")
        xk = ref.z[:, [fm.coordinates.index(n) for n in found]] if ref.x_k_measured else None
        st = so.solve(t, ref.z, ref.zd, ref.zdd, x_k_guess=xk, skip_failed=True)
        ok = np.isfinite(st.F_mt).all(axis=1)
        if not ok.any():
            raise OptimizationFailed("no frame of the measured motion has a static solution (eq 33): the model "
                                     "cannot hold it", {"return_status": "No_Static_Solution", **st.stats})

        def fill(v):
            v = np.asarray(v, float)
            if v.ndim == 1:
                return np.interp(t, t[ok], v[ok])
            return np.column_stack([np.interp(t, t[ok], v[ok, j]) for j in range(v.shape[1])])
        coords = fm.coordinates
        z, zd, zdd = ref.z.copy(), ref.zd.copy(), ref.zdd.copy()
        for n in coords.named("fixed"):               # the foot, held flat
            i = coords.index(n)
            z[:, i] = zd[:, i] = zdd[:, i] = 0.0
        for n in found:                               # the contact location: static optimization's
            i = coords.index(n)
            z[:, i] = fill(st.z[:, i])
            zd[:, i] = np.gradient(z[:, i], t)
            zdd[:, i] = np.gradient(zd[:, i], t)
        F, S, alpha = fill(st.F_mt), fill(st.S), fill(st.alpha)
        au = [steady_activations(body, z[k], F[k], alpha[k]) for k in range(len(t))]
        a = np.array([v[0] for v in au])
        u = np.array([v[1] for v in au])
        f = mt.normalized_forces(body.muscles, F)
        X = fm.x_layout.join({"z": z, "zd": zd, "f": f, "a": a}, rows=len(t))
        Y = fm.y_layout.join({"zdd": zdd, "df": np.gradient(f, t, axis=0), "u": u, "S": S[:, None],
                              "alpha": alpha[:, None]}, rows=len(t))
        return X, Y

    def outputs(self, sol) -> dict:
        ref = self.reference_motion
        return {**tracking_errors(sol, ref, self.problem.body.body_weight),
                "kind": "tracking", "tracking_weight": self.problem.objective.tracking_weight,
                "tracked_coordinates": ", ".join(ref.tracked), "tracked_ground_force": ref.grf_vertical is not None,
                "branch_first_iterations": sol.stats.get("branch_first_iterations")}

    def infeasible_hint(self) -> str:
        return ("the measured motion may be beyond the model's muscles or bounds; a lower "
                "objective.tracking_weight lets the motion deviate from it")


def tracking_errors(sol, reference: TrackingReference, body_weight: float) -> dict:
    """summary.json keys: RMS and largest error of each tracked angle (deg) and, with a
    measured ground force, of the vertical ground force (BW), on the mesh."""
    raw, out = sol.raw, {}
    for n in reference.tracked:
        e = reference.column(n, raw["z"]) - reference.column(n)
        out[f"tracking_rms_error_{n}_deg"] = float(np.degrees(np.sqrt(np.mean(e * e))))
        out[f"tracking_max_error_{n}_deg"] = float(np.degrees(np.max(np.abs(e))))
    if reference.grf_vertical is not None:
        out.update(ground_force_errors(sol.optimal["grf_vertical_N"], reference.grf_vertical, body_weight))
    return out


def ground_force_errors(model, measured, body_weight: float) -> dict:
    """summary.json keys: RMS and largest error of the vertical ground force ``model`` against
    ``measured`` (N, on the same points), in BW, and the measured peak."""
    bw = float(body_weight)
    e = (np.asarray(model, float) - np.asarray(measured, float)) / bw
    return {"tracking_rms_error_grf_vertical_bw": float(np.sqrt(np.mean(e * e))),
            "tracking_max_error_grf_vertical_bw": float(np.max(np.abs(e))),
            "peak_vertical_grf_measured_bw": float(np.max(measured) / bw)}
