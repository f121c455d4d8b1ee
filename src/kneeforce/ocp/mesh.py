"""Mesh refinement with error control (``solver.mesh_refinement``): estimate the local error of
the collocation on every interval, split the intervals where it is above the tolerance, re-solve
from the previous solution interpolated onto the new mesh, and repeat until every interval is
below the tolerance or the next mesh would have more than ``max_intervals`` intervals.

The error estimate (:func:`interval_errors`) is the local truncation error of the transcription's
quadrature of the state derivatives: on each interval, the integral of x' by the transcription's
own rule (trapezoidal h/2 (f_k + f_k+1); Simpson h/6 (f_k + 4 f_m + f_k+1)) against the integral
of the polynomial that interpolates x' at the interval's points and two neighbouring points (a
cubic for the trapezoidal rule, a quartic for Simpson's; the stencil shifts inwards at the ends
of the horizon).  Their difference is the change of the state over the interval that the
transcription misses to the next order (for the trapezoidal rule -h^3/12 x''', for Simpson's
-h^5/2880 x^(5)), in each state's own unit; it is divided by the state's nominal scale (the
formulation's x scale: rad or m for the coordinates, rad/s or m/s for their velocities, 1 for
F/F0 and the activations) and the largest over the states is the interval's error.  With
piecewise-constant excitations (the default ``solver.controls``) the activations are integrated
exactly over each interval and left out.

Why this estimate and not the dynamics' residual between the nodes: in the implicit formulation
the derivatives of the velocities and forces are algebraic variables (the accelerations, dF/dt)
that only the mesh points' equations of motion and musculotendon equilibrium define; between two
points the dynamics cannot be evaluated without solving those equations there.  At the mesh
points the collocated x' is consistent with the dynamics (the path constraints hold), so the
estimate uses what the solution determines, costs one evaluation of x' per point, and falls
with the mesh at the rule's order where the motion is smooth.

While an interval is above the tolerance, every interval above tolerance / :data:`SPLIT_MARGIN`
(the target) is split into ceil((error / target)^(1/(p+1))) equal parts (p + 1 the local order:
3 trapezoidal, 5 Simpson), at least 2 and at most :data:`MAX_SPLIT`;
with too little room below ``max_intervals`` the intervals of the largest errors are split
first.  The warm start of a refined mesh is the previous solution's states and variables
interpolated linearly onto its points (kneeforce.ocp.result.resample); IPOPT's multipliers do
not carry over to another mesh.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .collocation import Collocation
from .result import OcpResult, resample

#: the most parts one interval is split into in one refinement
MAX_SPLIT = 4
#: a refinement aims at tolerance / SPLIT_MARGIN: it splits every interval above that, into the
#: parts that bring it there at the rule's order.  The solution's features (where a muscle
#: switches off, the launch) move a little between meshes, so errors reappear elsewhere:
#: aiming at the tolerance itself took 7 re-solves on the default problem from 25 intervals
#: (79 intervals, 49 s), a margin of 2 took 4 (103 intervals, 23 s) and 4 took 3 (129
#: intervals, 11-16 s; a uniform 200 in the same conditions 21 s; peak contact force within
#: 0.07 % of the uniform 400's either way; measured side by side on a loaded 2-core machine)
SPLIT_MARGIN = 4.0


def state_derivatives(col, res: OcpResult) -> np.ndarray:
    """x' (SI) at every mesh point of ``res``, by the formulation's state derivative."""
    fm = col.formulation
    x, y = ca.SX.sym("x", fm.x_layout.size), ca.SX.sym("y", fm.y_layout.size)
    f = ca.Function("xdot", [x, y], [fm.state_derivative(x, y)])
    return np.array(f.map(len(res.t))(res.x.T, res.y.T)).T


def _interval_weights(t: np.ndarray, a: float, b: float) -> np.ndarray:
    """Weights w with sum_j w_j f(t_j) = the integral over [a, b] of the polynomial that
    interpolates f at the points t (shifted and scaled to the interval for conditioning)."""
    h = b - a
    tau = (t - a) / h
    m = len(t)
    V = np.vander(tau, m, increasing=True)             # V[j, i] = tau_j^i
    moments = 1.0 / np.arange(1, m + 1)                # integral of tau^i over [0, 1]
    return h * np.linalg.solve(V.T, moments)


def interval_errors(col, res: OcpResult) -> np.ndarray:
    """(intervals,) the estimated local error of each interval of ``col``'s mesh in the
    solution ``res`` on it: the largest over the states of |integral of x' by the
    transcription's rule - by the higher-order interpolant| / the state's scale (module
    docstring)."""
    F = state_derivatives(col, res)
    t = res.t
    n, stride = len(t), 2 if col.hs else 1
    own = np.array([1.0, 4.0, 1.0]) / 6 if col.hs else np.array([0.5, 0.5])
    m = len(own) + 2                                   # the stencil: the interval's points and two more
    scale = np.asarray(col.formulation.x_layout.scale, float)
    # piecewise-constant excitations (solver.controls): the activations are integrated exactly
    # over each interval (Collocation._activation_rows), so they have no transcription error,
    # and x' at a point holds that point's interval's excitation, not a derivative to integrate
    rows = np.arange(len(scale))
    if col.piecewise:
        rows = np.setdiff1d(rows, rows[col.formulation.x_layout["a"]])
    F, scale = F[:, rows], scale[rows]
    err = np.zeros(col.N)
    for k in range(col.N):
        i0 = stride * k
        a, b = t[i0], t[i0 + stride]
        s = min(max(i0 - 1, 0), n - m)
        w = _interval_weights(t[s:s + m], a, b)
        high = w @ F[s:s + m]
        low = (b - a) * (own @ F[i0:i0 + stride + 1])
        err[k] = np.max(np.abs(high - low) / scale)
    return err


def split_mesh(mesh: np.ndarray, errors: np.ndarray, tolerance: float, max_intervals: int,
               order: int) -> np.ndarray | None:
    """The boundaries of the refined mesh (module docstring), or None when every error is at
    most ``tolerance`` or there is no room below ``max_intervals``.  ``order``: the local
    order p + 1 of the error (3 trapezoidal, 5 Simpson)."""
    over = errors > tolerance
    room = max_intervals - (len(mesh) - 1)
    if not over.any() or room <= 0:
        return None
    want = np.where(over, np.clip(np.ceil((errors / tolerance) ** (1.0 / order)), 2, MAX_SPLIT), 1).astype(int)
    parts = np.ones(len(errors), int)
    for k in np.argsort(-errors, kind="stable")[:over.sum()]:     # the largest errors first, within the room
        parts[k] += min(want[k] - 1, room)
        room -= parts[k] - 1
    pieces = [np.linspace(mesh[k], mesh[k + 1], p + 1)[:-1] for k, p in enumerate(parts)]
    return np.r_[np.concatenate(pieces), mesh[-1]]


def refine(col, res: OcpResult, progress=None) -> OcpResult:
    """Refine from the solution ``res`` of the collocation ``col`` (its problem's
    ``solver.mesh_refinement``) until every interval's estimated error is at most the
    tolerance or the next mesh would exceed ``max_intervals``; returns the last solution, its
    stats with ``mesh_intervals``, ``mesh_max_error`` (the last mesh's largest estimated error)
    and ``mesh_refinements`` (the re-solves on refined meshes).  A re-solve that does not
    converge ends the refinement: its result is returned (the caller reports the failure)."""
    opts = col.problem.solver.mesh_refinement
    order = 5 if col.hs else 3
    refinements = 0
    while True:
        errors = interval_errors(col, res)
        if progress is not None:
            progress.write(f"mesh: {col.N} intervals, largest estimated error {errors.max():.2e} "
                           f"(tolerance {opts.tolerance:g})\n")
        done = not res.stats.get("success") or errors.max() <= opts.tolerance
        mesh = None if done else split_mesh(col.mesh, errors, opts.tolerance / SPLIT_MARGIN, opts.max_intervals, order)
        if mesh is None:
            break
        col = Collocation(col.problem, col.formulation, col.use_compiled, col.task, mesh=mesh)
        res = col.solve(guess=resample(res, col.times()), progress=progress)
        refinements += 1
    res.stats.update(mesh_intervals=col.N, mesh_max_error=float(errors.max()), mesh_refinements=refinements)
    return res
