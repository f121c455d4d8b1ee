"""Solve a problem: optimal control, the trajectories derived from it, static optimization
along its motion, the summary (the run layer, above kneeforce.ocp and kneeforce.results).

``solve(problem)`` returns a :class:`Solution` with the optimal-control trajectory, the
static-optimization trajectory on the same motion (the paper's "static" curves of Figs 4-7)
and the solver diagnostics; ``solve_tracking`` the same for a measured motion (the tracking
task).  A solve that does not converge raises :class:`SolveFailed` with its diagnostics; it
is never returned as a result.
"""
from __future__ import annotations

import time

from ..model import musculotendon as mt
from ..ocp.collocation import Collocation
from ..ocp.mesh import refine
from ..ocp.result import OcpResult, resample
from ..ocp.static import OptimizationFailed, StaticOptimizer
from ..ocp.tasks import Task, task_for
from ..ocp.tasks.tracking import TrackingReference, TrackingTask
from ..problem.definition import Problem
from ..results.solution import Solution
from ..results.summary import summarize, versions
from ..results.trajectory import derive
from .fork import both
from .readings import quasistatic_along_motion, static_along_motion


class SolveFailed(RuntimeError):
    """The optimizer did not converge; ``stats`` holds its diagnostics."""

    def __init__(self, message: str, stats: dict):
        super().__init__(message)
        self.stats = stats


def solve(problem: Problem, guess: OcpResult | None = None, progress=None, static_along: bool = True,
          task: Task | None = None) -> Solution:
    """Solve the problem with its configured method; raises SolveFailed if not converged.

    ``guess``: a previous collocation result (``Solution.raw``).  Of the same structure and
    mesh (a parameter change, kneeforce.ocp.collocation.Collocation.warm_compatible), IPOPT is
    warm-started from its variables and multipliers; otherwise it is interpolated onto this
    mesh as the initial guess.  ``task``: default the one the problem's data select
    (kneeforce.ocp.tasks)."""
    t0 = time.perf_counter()
    task = task if task is not None else task_for(problem)
    if problem.solver.method == "shooting":
        from ..ocp.shooting import solve_shooting
        try:
            raw = solve_shooting(problem, progress=progress, guess=guess, task=task)   # guess: a collocation result
        except OptimizationFailed as e:   # an end posture has no solution: infeasible task
            raise SolveFailed(f"infeasible: {e}", {**e.stats, "infeasible": True}) from None
    else:
        col = Collocation(problem, task=task)
        interp = warm = None
        if guess is not None:
            if col.warm_compatible(guess):
                warm = guess           # same structure and mesh: its variables and multipliers
            else:
                interp = resample(guess, col.times(), col)
        try:
            raw = col.solve(guess=interp, progress=progress, warm=warm)
            if problem.solver.mesh_refinement is not None:       # kneeforce.ocp.mesh
                raw = refine(col, raw, progress)
        except OptimizationFailed as e:   # an end posture (eq 33) has no solution: infeasible task
            raise SolveFailed(f"infeasible: {e}", {**e.stats, "infeasible": True}) from None
    return finish(problem, raw, t0, static_along, task)


def finish(problem: Problem, raw: OcpResult, t0: float, static_along: bool = True, task: Task | None = None,
           parallel: bool = False) -> Solution:
    """A solver's raw result as a Solution (the trajectories derived from it, static
    optimization along its motion, the summary with the task's outputs); raises SolveFailed
    if it did not converge.  The task (default: the problem's) adds its time offset to the
    mesh times (a tracked motion keeps its file's times) and says the likely cause of an
    infeasible problem.  ``parallel``: the two static readings on two processors
    (kneeforce.run.fork.both: the same numbers)."""
    task = task if task is not None else task_for(problem)
    stats = dict(raw.stats)
    if not stats.get("success") and stats.get("return_status") == "Infeasible_Problem_Detected":
        stats["infeasible"] = True
        raise SolveFailed(f"infeasible: IPOPT found no motion that meets the task's constraints "
                          f"(Infeasible_Problem_Detected after {stats.get('iterations')} iterations, constraint "
                          f"violation {stats.get('constraint_violation', float('nan')):.2e}); "
                          + task.infeasible_hint()
                          + " (IPOPT's verdict is local: a different start may still solve it)", stats)
    if not stats.get("success"):
        raise SolveFailed(f"optimal control did not converge: {stats.get('return_status')} after "
                          f"{stats.get('iterations')} iterations (constraint violation "
                          f"{stats.get('constraint_violation', float('nan')):.2e})", stats)
    body = problem.body
    meta = {"kind": "optimal_control", "config_hash": problem.config_hash(), "stats": stats, "versions": versions()}
    optimal = derive(body, raw.t + task.time_offset, raw["z"], raw["zd"], raw["zdd"], mt.forces(body.muscles, raw["f"]),
                     raw["S"][:, 0], raw["alpha"][:, 0], activation=raw["a"], excitation=raw["u"], meta=meta)
    static = quasistatic = None
    if static_along:
        so = StaticOptimizer(problem)           # built once, shared by both readings
        static, quasistatic = both(lambda: static_along_motion(problem, optimal, so),
                                   lambda: quasistatic_along_motion(problem, optimal, so), parallel=parallel)
    stats["total_wall_time_s"] = time.perf_counter() - t0
    sol = Solution(optimal, static, stats, raw, quasistatic=quasistatic)
    sol.summary = summarize(problem, sol)
    sol.summary.update(task.outputs(sol))
    if "seat_off_time_s" in sol.summary:      # a chair rise: seat-off travels with the trajectory (Fig 3)
        optimal.meta["seat_off_time_s"] = sol.summary["seat_off_time_s"]
    return sol


def solve_tracking(problem: Problem, reference: TrackingReference, progress=None,
                   static_along: bool = True, parallel: bool = False) -> Solution:
    """Track ``reference`` (``problem`` from kneeforce.ocp.tasks.tracking.tracking_problem):
    collocation with the tracking task; raises SolveFailed if the optimizer does not converge
    (or the motion has no static solution for the guess).  ``parallel``: finish's."""
    t0 = time.perf_counter()
    task = TrackingTask(problem, reference)
    try:
        raw = Collocation(problem, task=task).solve(progress=progress)
    except OptimizationFailed as e:
        raise SolveFailed(f"tracking: {e}", dict(e.stats)) from None
    return finish(problem, raw, t0, static_along, task, parallel=parallel)
