"""Static optimization (paper eq 33), frame by frame, with the knee contact location free.

For each frame the joint angles, velocities and accelerations are given; the unknowns are
the musculotendon forces, the coordinates the knee declares ``found`` (its anterior-posterior
coordinate x_k, the location of the tibiofemoral contact, as in the paper;
kneeforce.model.coordinates), the toe torque S and the patella angle::

    minimize   the problem's objective terms (eq 33: sum_i w_i (F_i / F0_i)^2 by default;
               activations are the isometric ones that hold the forces, eq 20 with dF/dt = 0)
    subject to the equations of motion, patellar equilibrium,
               isometric force at a_min <= F_i <= isometric force at full activation
               (the force-length region: passive force included),
               compressive contact and the centre of pressure within the foot (options).

The frames are independent: one small NLP is built once and solved per frame.  Each frame is
solved first by CasADi's SQP method (``sqpmethod``: exact Hessian convexified by eigenvalue
clipping, a dense active-set QP solver, QP_SOLVERS), which on this 11-17-variable problem needs
about 4 iterations and 1 ms; IPOPT (interior point), about 9 iterations and 4-6 ms, most of it
IPOPT's fixed cost per call, is the fallback for a frame where SQP stops without converging.
Whichever method returns a point, it is accepted on IPOPT's scaled optimality error
(:func:`kkt_error`), not on the method's word.  Both converge to the problem's own
tolerance and agree to it (tests/test_static_solvers.py).

Why SQP left so many frames to IPOPT before (the video squat of tests/data/recordings: 701 of
its 1602 frame solves; now 69): CasADi's eigenvalue clipping computes each Hessian block's
eigenvalues by symmetric QR (Golub & Van Loan's Alg. 8.3.3), but where the tridiagonal matrix
splits at an interior off-diagonal it keeps iterating the block above the split with the shift
of the block below and never iterates the block below, so the decomposition fails whenever the
block below is not yet diagonal.  The frame's Hessian splits so wherever the Krylov space of the
block's first variable misses an eigenvector: with the contact location first, the muscles'
equal weights (a repeated eigenvalue 2) and the two residual forces' equal costs (a repeated
eigenvalue 2000, their coupling to the contact location 1e-6) left two of them outside it, with
different eigenvalues.  With the actuators first only the muscles' repeated eigenvalue can be
left out, and its eigenspace is diagonal in any basis (``casadi.convexify`` fails on the
first order's Hessian block and succeeds on the second's).  Of the 801 inverse-dynamics frames
SQP (then with qrqp) left 477 to IPOPT with the contact location first and 93 with the
actuators first, no other change.  The rest were SQP's absolute dual tolerance, below what
floating point resolves where the actuators' cost reaches 1e2-1e5 (OBJECTIVE_MAX_GRADIENT,
kkt_error), and qrqp's QPs (QP_SOLVERS).
Everything the NLP shares with the optimal control problem (residuals, bounds, scales,
objective terms) comes from :class:`~kneeforce.ocp.formulation.Formulation`.
"""
from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..model import musculotendon as mt
from ..problem.constraints import CopWithinFoot, check_path, path_inequality
from ..problem.goals import weighted_sum
from .blas import limit_blas_threads
from .formulation import (
    ALPHA_BOUNDS,
    FORCE_BOUND,
    PATELLA_RESIDUAL_FACTOR,
    S_SCALE,
    Formulation,
    muscle_force_bound,
    residual_scale,
)
from .layout import Block, Layout

S_STATIC_BOUND = 1000.0    # N m
#: the axes of a measured ground force a StaticOptimizer can apply (its ``ground``, in this order):
#: the forces (N, + anterior, + up) and the moment about the MTP (N m, counter-clockwise)
GROUND_AXES = ("horizontal", "vertical", "moment")


class OptimizationFailed(RuntimeError):
    """An optimizer did not converge; carries its diagnostics."""

    def __init__(self, message, stats=None):
        super().__init__(message)
        self.stats = stats or {}


@dataclass
class StaticSolution:
    t: np.ndarray
    z: np.ndarray          # (K, n_z)
    zd: np.ndarray
    zdd: np.ndarray
    F_mt: np.ndarray       # (K, n_muscles) N
    S: np.ndarray          # (K,) N m
    alpha: np.ndarray      # (K,) rad
    stats: dict
    bound_excess: np.ndarray | None = None   # (K, n_muscles) F/F0 above the isometric maximum (elastic frames)
    bound_deficit: np.ndarray | None = None  # (K, n_muscles) F/F0 below the isometric minimum (elastic frames)
    actuators: dict | None = None   # residual and reserve actuators: trajectory column -> (K,) N or N m


#: weight of the exact (L1) penalty on force outside the isometric bounds in the elastic retry
ELASTIC_PENALTY = 100.0
#: weight of the objective in the feasibility NLP (it only picks among the points of least slack)
FEASIBILITY_OBJECTIVE_WEIGHT = 1e-4
#: SQP iterations before the frame goes on to its next attempt (converged frames take 3-8)
SQP_MAX_ITER = 50
#: the QP solver's iterations (working-set changes) per QP.  A frame's QP has 11-17 variables and
#: 19-25 constraints and is solved in 1-10; a degenerate one it cannot solve is left to the
#: frame's next attempt without spending more: qrqp's default 1000 iterations, 5-80 ms, on the
#: 801 frames of the video squat of tests/data/recordings took 5.9 s of the SQP attempts' 6 s,
#: against 1.5 s with this limit, every frame's outcome and solution unchanged
QP_MAX_ITER = 100
#: the QP solvers, both dense active-set methods on the convexified (positive definite) Hessian.
#: qpOASES (Ferreau et al. 2014, Math. Program. Comput. 6:327-363) is the faster: on the 1602
#: frame solves of the video squat its QPs took 0.2 s against qrqp's 1.35 s, and SQP left 69
#: frames to IPOPT against 144 (the analysis in 7.4-9.6 s against 10-12 s).  But CasADi 3.7
#: hot-starts each of its QPs from the last one, and once one fails (an infeasible
#: linearization) every later hot start fails too, each printing "Unable to perform homotopy as
#: previous QP is not solved" to the terminal: the paper's static optimization along the rise
#: of a tracked squat then left every later frame to IPOPT.  So qpOASES solves the QPs of the
#: NLP with the residual and reserve actuators, whose constraints the actuators can meet at any
#: point (their linearization is feasible), and qrqp, which keeps no state from one QP to the
#: next, those of the others (the paper's static optimization, whose bounds a frame may not
#: meet, and the elastic and feasibility NLPs); a qpOASES SQP that fails twice in a row is built
#: anew (StaticOptimizer.solve_frame)
QP_SOLVERS = {
    "qpoases": {"printLevel": "none", "sparse": False, "schur": False, "hessian_type": "posdef",
                "nWSR": QP_MAX_ITER, "error_on_fail": False},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False,
             "max_iter": QP_MAX_ITER}}
#: the residual actuators on the HAT, as trajectory columns: a force at the hip along the ground's
#: x (anterior) and y (up), N, and a sagittal couple, N m (counter-clockwise seen from the right)
RESIDUAL_COLUMNS = ("residual_force_x_N", "residual_force_y_N", "residual_moment_Nm")
#: the cost of one residual or reserve actuator, ACTUATOR_WEIGHT (value / 1 N or 1 N m)^2: 1 N m
#: of reserve costs ten times a muscle at full activation under the default objective
#: (w_i (F_i/F0_i)^2 = 1 at F = F0), so reserves and residuals take only what the muscles (and
#: the ground) cannot supply; where they can, the reserves are the marginal muscle cost over
#: 2 ACTUATOR_WEIGHT: at most 0.001 N m (N) in the quasi-static reading of the video squat of
#: tests/data/recordings, every posture of which the muscles hold (tests/test_motion.py)
ACTUATOR_WEIGHT = 10.0
#: nominal magnitude of the actuators (N, N m), their NLP variables' unit
ACTUATOR_SCALE = 10.0


def reserves(coordinates, free_angles=()) -> dict[str, str]:
    """{coordinate: its reserve torque's trajectory column, reserve_<joint>_Nm}: the joint
    angles of a body's coordinates that are neither fixed (the foot, held by the toe torque) nor
    found (nor among ``free_angles``), i.e. ankle, hip and knee."""
    return {c.name: f"reserve_{c.joint}_Nm" for c in coordinates
            if c.unit == "rad" and not c.fixed and not c.found and c.name not in free_angles}


def _sqp(name, nlp, tolerance, qpsol="qrqp"):
    """CasADi's SQP method with the exact Hessian (convexified by clipping its eigenvalues,
    so every QP is convex) and a dense active-set QP solver (QP_SOLVERS), all printing off:
    qpOASES prints its banner when it is built, through CasADi's output, which is Python's
    standard output here, so it is built with that output caught."""
    with contextlib.redirect_stdout(io.StringIO()):
        return ca.nlpsol(name, "sqpmethod", nlp, {
            "qpsol": qpsol, "qpsol_options": QP_SOLVERS[qpsol], "hessian_approximation": "exact",
            "convexify_strategy": "eigen-clip", "max_iter": SQP_MAX_ITER, "tol_pr": tolerance,
            "tol_du": tolerance, "print_time": False, "print_header": False, "print_iteration": False,
            "print_status": False, "error_on_fail": False,
            # a QP the QP solver cannot solve (a degenerate active set) can leave sqpmethod a
            # step far beyond the variables' bounds (with qrqp: a contact location of 1.8 m, F/F0
            # of 6000, the fast sit-to-stand of tests/data/recordings), where the passive fibre
            # force overflows; the attempt then fails and the next one takes over.  Within the
            # bounds every function of the NLP is finite (tests/test_static_domain.py); CasADi's
            # warning about a point outside them is not for the user
            "show_eval_warnings": False})


def _ipopt(name, nlp, tolerance, warm=False):
    """IPOPT to ``tolerance``; ``warm``: started from given multipliers as well as the point
    (IPOPT_WARM_START)."""
    return ca.nlpsol(name, "ipopt", nlp, {
        "ipopt.print_level": 0, "print_time": False, "ipopt.tol": tolerance, "ipopt.mu_strategy": "adaptive",
        "ipopt.max_iter": 500, "ipopt.sb": "yes", **(IPOPT_WARM_START if warm else {})})


#: IPOPT from the previous frame's solution and its multipliers (consecutive frames of a motion
#: are close): a small barrier parameter and hardly any push off the bounds, so that it does not
#: leave the start's neighbourhood.  On the 801 frames of the video squat of
#: tests/data/recordings, the 701 solves SQP leaves to IPOPT took 5036 iterations and 3.7 s of
#: CPU, against 6502 and 5.1 s from the point alone; a warm start that fails is followed by the
#: cold one (StaticOptimizer.solve_frame)
IPOPT_WARM_START = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_strategy": "monotone", "ipopt.mu_init": 1e-5,
                    "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9}


#: the largest objective gradient (scaled variables) a frame's plain NLP starts with: its objective
#: is multiplied by min(1, this / ||grad f(w0)||_inf), IPOPT's gradient-based scaling rule and
#: default (its options nlp_scaling_method = gradient-based, nlp_scaling_max_gradient = 100).
#: IPOPT scales its own problem so; SQP's dual tolerance is absolute, and where a frame needs
#: the actuators (objective 1e2-1e5) it could not be met in floating point: on the 801 frames of
#: the video squat of tests/data/recordings SQP stalled at 220 of them (SQP_STALL) with the
#: contact location first (StaticOptimizer's layout), 194 with the factor
OBJECTIVE_MAX_GRADIENT = 100.0
#: the scaled optimality error (kkt_error) at which a point SQP cannot improve on (SQP_STALL) is
#: accepted, its constraints met to the frame's tolerance: IPOPT's acceptable_tol (default 1e-6),
#: the error it accepts where it cannot reach its tolerance
ACCEPTABLE_TOL = 1e-6
#: sqpmethod's status when its QP step falls below its minimum step size.  With the actuators'
#: cost the objective reaches 1e2-1e5 where a frame needs them, and SQP's absolute dual
#: tolerance is then below what the QP step can resolve: it stops there with a zero step.  Its
#: point is accepted at ACCEPTABLE_TOL (StaticOptimizer.solve_frame).  The status is read only
#: for that: after a failure CasADi 3.7 can report the previous call's status (a frame whose
#: convexification failed read "Solve_Succeeded"), so a point is never accepted on it alone
SQP_STALL = "Search_Direction_Becomes_Too_Small"


def _violation(x, g, lbx, ubx, lbg, ubg) -> float:
    """The largest violation of a point's bounds and constraints (scaled units)."""
    return float(max(np.max(lbx - x, initial=0.0), np.max(x - ubx, initial=0.0),
                     np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0)))


#: s_max of IPOPT's scaled optimality error (Waechter & Biegler 2006, Math. Program. 106:25-57,
#: eqs 5-6; IPOPT's default): the dual and complementarity errors are divided by
#: max(s_max, the multipliers' mean magnitude) / s_max
KKT_S_MAX = 100.0


def _complementarity(v, lam, lb, ub) -> float:
    """The largest |multiplier| x distance to the bound its sign selects (CasADi's convention:
    lam > 0 at an upper bound, lam < 0 at a lower one); towards an absent bound, the
    multiplier itself (it should be zero)."""
    gap = np.abs(np.where(lam > 0, ub - v, v - lb))
    return float(np.max(np.abs(lam) * np.where(np.isfinite(gap), gap, 1.0), initial=0.0))


def kkt_error(grad_lagrangian, x, g, lam_x, lam_g, lbx, ubx, lbg, ubg) -> float:
    """IPOPT's scaled optimality error of a point and its multipliers (Waechter & Biegler 2006,
    eq 5): the largest of the constraints' violation, the Lagrangian's gradient and the
    complementarity, the last two divided by s_d = max(KKT_S_MAX, the multipliers' mean magnitude) /
    KKT_S_MAX.  A point with error <= the tolerance is a KKT point to it, whichever method
    found it and whatever it reported (kneeforce.ocp.static.StaticOptimizer.solve_frame)."""
    s_d = max(KKT_S_MAX, (np.abs(lam_x).sum() + np.abs(lam_g).sum()) / max(lam_x.size + lam_g.size, 1)) / KKT_S_MAX
    dual = float(np.max(np.abs(grad_lagrangian), initial=0.0))
    compl = max(_complementarity(x, lam_x, lbx, ubx), _complementarity(g, lam_g, lbg, ubg))
    return max(_violation(x, g, lbx, ubx, lbg, ubg), dual / s_d, compl / s_d)


def _stats(solver) -> dict:
    """The solver's statistics.  CasADi 3.7's sqpmethod cannot report them after some
    failures (a QP step it gave up on leaves its return status unset, and ``stats()`` raises
    "construction from null"); that is a failure to converge."""
    try:
        return solver.stats()
    except RuntimeError as e:
        return {"success": False, "return_status": f"no statistics ({str(e).splitlines()[-1].strip()})"}


class StaticOptimizer:
    """One per-frame NLP, built once (SX, exact Hessian) and solved frame by frame with a
    warm start from the previous frame; frames are independent problems.

    A frame whose isometric bounds cannot be met is solved again in elastic mode: slacks
    s >= 0 on each muscle's upper and lower bound with an exact L1 penalty.  Along a motion
    (an optimal-control solution or a measured one) a fully activated fibre that lengthens
    gives more than its isometric maximum, and a minimally activated one that shortens less
    than its isometric minimum (force-velocity); a static reading cannot, so such a frame
    would otherwise have no solution at all.  The optimal-control solution itself is a
    feasible point of the elastic NLP, so along it every frame has one.  Elastic frames are
    reported (``stats["elastic_frames"]``, ``bound_excess``, ``bound_deficit``), never hidden.

    Attempts per frame (:meth:`solve_frame`), each to the same tolerance:

    1. SQP on the plain NLP; most frames end here.
    2. SQP on the feasibility NLP: the smallest total slack that meets the constraints (the
       objective enters with a weight of 1e-4, which only picks among the feasible points).
       No slack left: the plain NLP has feasible points, and IPOPT solves it from there.  A
       positive slack is a stationary point of the bounds' violation, the evidence IPOPT's
       restoration phase gives when it declares a problem infeasible: the frame is elastic.
    3. The elastic NLP, SQP then IPOPT.  (Its penalty is exact only while the plain NLP's
       bound multipliers stay below it; an objective with large weights can exceed it, which
       is why a frame is never made elastic before step 2 found it has to be.)
    4. When SQP did not converge in step 2, IPOPT on the plain NLP from the frame's start.
    5. Last, when nothing above converged, IPOPT on the elastic NLP from the frame's start.

    IPOPT on the plain NLP starts with the previous frame's multipliers too, where the frame's
    start came from the previous frame's solution of the plain NLP (IPOPT_WARM_START), then, if
    that fails, without them.

    A frame is reported without a solution only when all of them fail.  With the residual and
    reserve actuators (``actuators``) the plain NLP has feasible points at every frame (they can
    balance any equation of motion): a frame SQP does not solve goes straight to IPOPT on the
    plain NLP, and no frame is elastic (the actuators, not force beyond the isometric bounds,
    take what the muscles cannot supply; the feasibility NLP would trade its slack against
    their cost)."""

    def __init__(self, problem_or_formulation, tolerance=1e-8, free_angles: tuple[str, ...] = (),
                 actuators: bool = False, ground: tuple[str, ...] = ()):
        """``free_angles``: joint angles found too (beside the knee's found coordinates), e.g.
        ("phi_k",) for the seated posture of a chair task (kneeforce.ocp.boundary); their given
        values start the search.

        ``actuators``: residual actuators on the HAT (RESIDUAL_COLUMNS) and a reserve torque on
        each joint angle (ankle, hip, knee: ``reserve_<joint>_Nm``), each costing
        ACTUATOR_WEIGHT (value / 1 N or N m)^2, so that every frame of a measured motion has a
        solution and the wrench the motion and the model cannot share is reported, as
        OpenSim's static optimization does (its reserve and residual actuators).  ``ground``
        (with ``actuators``): the axes of a measured ground force applied to the feet,
        ("vertical",), ("horizontal", "vertical") or those and "moment", given per frame
        (:meth:`solve`'s ``ground``, in GROUND_AXES order): the ground force on the feet is then
        the measured one, the residual force is what the motion calls for beyond it, and the
        centre of pressure is bounded by the measured vertical force.  With "moment" (N m,
        counter-clockwise, about the MTP: the measured centre of pressure) the toe torque S is
        the measured moment too: the residual moment on the HAT takes what the kinematics
        cannot explain beside it, as the residual forces do, and the centre of pressure is not
        bounded within the foot (CopWithinFoot is dropped: S is data, not a choice; a measured
        centre of pressure beyond the model's heel or MTP is applied as measured).  Without it
        the ground force is found (whole-body Newton less the residual force, which acts on the
        HAT), and the residuals are what the ground cannot supply through a foot that stays flat
        with its centre of pressure between heel and MTP (under the feet's vertical force)."""
        limit_blas_threads()
        fm = (problem_or_formulation if isinstance(problem_or_formulation, Formulation)
              else Formulation(problem_or_formulation))
        self.formulation = fm
        self.tolerance = tolerance
        self.body = body = fm.body
        muscles = body.muscle_names
        self.n_muscles = nm = len(muscles)
        self.coordinates = coords = body.coordinates
        #: the coordinates found with the forces: the knee's found ones (the contact location), then free_angles
        self.found = coords.named("found")
        self.free_angles = tuple(free_angles)
        free = self.found + self.free_angles
        self.given = tuple(n for n in coords.names if n not in free)
        if ground and not actuators:
            raise ValueError("a measured ground force needs the residual actuators (actuators=True)")
        if tuple(a for a in GROUND_AXES if a in ground) != tuple(ground):
            raise ValueError(f"ground: axes among {GROUND_AXES}, in that order, got {ground}")
        self.actuators, self.ground = bool(actuators), tuple(ground)
        #: the joint angles that carry a reserve torque
        self.reserve_coordinates = tuple(reserves(coords, self.free_angles)) if actuators else ()
        #: the actuators' trajectory columns, in the order of the NLP's "residual" then "reserve" blocks
        self.actuator_columns = (RESIDUAL_COLUMNS + tuple(reserves(coords, self.free_angles).values())
                                 if actuators else ())
        scales = lambda names: [coords[n].scale for n in names]  # noqa: E731
        units = lambda names: ", ".join(sorted({coords[n].unit for n in names}))  # noqa: E731
        # the actuators first: with the contact location first CasADi's eigenvalue clipping fails
        # on most frames that need them (the module docstring)
        blocks = ([Block.of("residual", RESIDUAL_COLUMNS, "N, N m", ACTUATOR_SCALE),
                   Block.of("reserve", self.reserve_coordinates, "N m", ACTUATOR_SCALE)] if actuators else [])
        blocks += [Block.of("found", self.found, units(self.found), scales(self.found))]
        if self.free_angles:
            blocks.append(Block.of("angles", self.free_angles, units(self.free_angles), scales(self.free_angles)))
        blocks += [Block.of("f", muscles, "1", 1.0), Block.of("S", ("S",), "N m", S_SCALE),
                   Block.of("alpha", ("alpha",), "rad", 1.0)]
        self.w_layout = Layout(blocks)
        params = [Block.of("angles", self.given, "rad", 1.0), Block.of("zd", coords.names, "SI", 1.0),
                  Block.of("zdd", coords.names, "SI", 1.0)]
        if self.ground:
            params.append(Block.of("ground", self.ground, "N, N m", 1.0))
        # the plain NLP's objective factor, set per frame (solve_frame, OBJECTIVE_MAX_GRADIENT)
        params.append(Block.of("objective_scale", ("objective_scale",), "1", 1.0))
        self.p_layout = Layout(params)
        obj, eq, upper, lower, n_ineq = self._frame(fm)
        # common subexpressions merged before the solvers differentiate them (as the
        # collocation's node, kneeforce.ocp.formulation.Formulation.node)
        obj, eq, upper, lower = ca.cse([obj, eq, upper, lower])
        w, p = self._w, self._p
        s_up, s_lo = ca.SX.sym("s_up", nm), ca.SX.sym("s_lo", nm)
        # the elastic and feasibility NLPs: lower = (the muscles' lower bounds, then the path inequalities)
        ws, slack = ca.vertcat(w, s_up, s_lo), ca.sum1(s_up) + ca.sum1(s_lo)
        g_elastic = ca.vertcat(eq, upper - s_up, lower + ca.vertcat(s_lo, ca.SX(n_ineq, 1)))
        self._nlps = {"plain": {"x": w, "p": p, "f": self.p_layout.split(p)["objective_scale"] * obj,
                                "g": ca.vertcat(eq, upper, lower)},
                      "elastic": {"x": ws, "p": p, "f": obj + ELASTIC_PENALTY * slack, "g": g_elastic},
                      "feasibility": {"x": ws, "p": p, "f": slack + FEASIBILITY_OBJECTIVE_WEIGHT * obj,
                                      "g": g_elastic}}
        self._solvers: dict[tuple[str, str], ca.Function] = {}
        self._grad_f = ca.Function("static_optimization_objective_gradient", [w, p], [ca.gradient(obj, w)])
        self._grad_lagrangian = {}
        self._sqp_failures = 0          # consecutive failed attempts of the plain NLP's SQP (solve_frame)
        self._qp_used = False           # whether the plain NLP's SQP has solved since it was built (solve)
        self.nlpsol("sqp")                  # every frame starts with it; the others are built on first use
        n_eq = eq.numel()
        self.lbg = np.r_[np.zeros(n_eq), -np.inf * np.ones(nm), np.zeros(nm + n_ineq)]
        self.ubg = np.r_[np.zeros(n_eq), np.zeros(nm), np.inf * np.ones(nm + n_ineq)]
        scale = self.w_layout.scale
        lo = {"found": [coords[n].search_bounds[0] for n in self.found], "f": 0.0, "S": -S_STATIC_BOUND,
              "alpha": ALPHA_BOUNDS[0]}
        hi = {"found": [coords[n].search_bounds[1] for n in self.found], "f": FORCE_BOUND, "S": S_STATIC_BOUND,
              "alpha": ALPHA_BOUNDS[1]}
        if self.free_angles:
            lo["angles"] = [coords[n].bounds[0] for n in self.free_angles]
            hi["angles"] = [coords[n].bounds[1] for n in self.free_angles]
        if actuators:
            lo["residual"] = lo["reserve"] = -np.inf
            hi["residual"] = hi["reserve"] = np.inf
        self.lbw = self.w_layout.vector(lo) / scale
        self.ubw = self.w_layout.vector(hi) / scale

    def nlpsol(self, method: str = "sqp", kind: str = "plain") -> ca.Function:
        """The frame's solver: ``method`` "sqp", "ipopt" or "ipopt-warm" (IPOPT_WARM_START), on
        the "plain", "elastic" or "feasibility" NLP (the class docstring), built once (most runs
        need only the plain SQP)."""
        key = (method, kind)
        if key not in self._solvers:
            qpsol = "qpoases" if self.actuators and kind == "plain" else "qrqp"     # QP_SOLVERS
            build = {"sqp": lambda *a: _sqp(*a, qpsol=qpsol), "ipopt": _ipopt,
                     "ipopt-warm": lambda *a: _ipopt(*a, warm=True)}[method]
            self._solvers[key] = build(f"static_optimization_{kind}_{method.replace('-', '_')}", self._nlps[kind],
                                       self.tolerance)
        return self._solvers[key]

    def lagrangian_gradient(self, kind: str = "plain") -> ca.Function:
        """(x, p, lam_x, lam_g) -> the gradient of the ``kind`` NLP's Lagrangian, grad f + J' lam_g
        + lam_x (CasADi's sign convention), built once."""
        if kind not in self._grad_lagrangian:
            nlp = self._nlps[kind]
            lam_x, lam_g = ca.SX.sym("lam_x", nlp["x"].numel()), ca.SX.sym("lam_g", nlp["g"].numel())
            grad = ca.gradient(nlp["f"] + ca.dot(lam_g, nlp["g"]), nlp["x"]) + lam_x
            self._grad_lagrangian[kind] = ca.Function(f"static_optimization_{kind}_lagrangian_gradient",
                                                      [nlp["x"], nlp["p"], lam_x, lam_g], [grad])
        return self._grad_lagrangian[kind]

    def variable_bounds(self, kind: str = "plain") -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) of the "plain" NLP's scaled variables, or of the "elastic" and
        "feasibility" NLPs' (those, then the slacks above and below, 0..FORCE_BOUND F/F0)."""
        if kind == "plain":
            return self.lbw, self.ubw
        nm = self.n_muscles
        return np.r_[self.lbw, np.zeros(2 * nm)], np.r_[self.ubw, FORCE_BOUND * np.ones(2 * nm)]

    @property
    def solver(self) -> ca.Function:
        """The plain NLP's IPOPT solver (the reference method)."""
        return self.nlpsol("ipopt")

    def _z(self, angles, found, free_angles=None):
        """The coordinates z from the given ones, the found ones and the free angles (symbolic)."""
        named = dict(zip(self.given, ca.vertsplit(angles)))
        named.update(zip(self.found, ca.vertsplit(found)))
        if self.free_angles:
            named.update(zip(self.free_angles, ca.vertsplit(free_angles)))
        return ca.vertcat(*self.coordinates.of(named))

    def parameters(self, z, zd, zdd, ground=()) -> np.ndarray:
        """The NLP's parameter vector of one frame from its coordinates, velocities and
        accelerations (SI; the found coordinates' values in z are not used), with a measured
        ground force its components (N, N m, the order of ``self.ground``), and the plain NLP's
        objective factor 1 (:meth:`solve_frame` sets its own)."""
        z = np.asarray(z, float)
        return np.r_[[z[self.coordinates.index(n)] for n in self.given], zd, zdd, ground, 1.0]

    def objective_scale(self, w0, p) -> float:
        """The plain NLP's objective factor at the start ``w0``: IPOPT's gradient-based scaling
        rule, min(1, OBJECTIVE_MAX_GRADIENT / ||grad f(w0)||_inf), so that SQP's absolute dual
        tolerance means what IPOPT's does on its scaled problem."""
        g = float(np.max(np.abs(np.array(self._grad_f(w0, p))), initial=0.0))
        return min(1.0, OBJECTIVE_MAX_GRADIENT / g) if np.isfinite(g) and g > 0 else 1.0

    def _frame(self, fm: Formulation):
        body = self.body
        self._w = w = ca.SX.sym("w", self.w_layout.size)
        self._p = p = ca.SX.sym("p", self.p_layout.size)
        W = self.w_layout.split(w * ca.DM(self.w_layout.scale))
        P = self.p_layout.split(p)
        f, S, alpha = W["f"], W["S"], W["alpha"]
        F = mt.forces(body.muscles, f)
        z = self._z(P["angles"], W["found"], W.get("angles"))
        zd, zdd = P["zd"], P["zdd"]
        res = body.functions["residual"](z, zd, zdd, F, S, alpha)
        eq_ground, F_V, cost = [], None, ca.SX(0)
        if self.actuators:
            r, tau = W["residual"], W["reserve"]
            res = res - body.functions["hat_wrench"](z, r[:2], r[2])
            for j, n in enumerate(self.reserve_coordinates):
                res[self.coordinates.index(n)] -= tau[j]
            # a residual along a measured axis is set by whole-body Newton (the moment: the foot's
            # row, the whole body's moment about the MTP) beside the measured force or moment
            # (below), not chosen: its cost would only move the found contact location
            chosen = [r[i] for i, axis in enumerate(GROUND_AXES) if axis not in self.ground]
            cost = ACTUATOR_WEIGHT * (ca.sumsqr(ca.vertcat(*chosen)) + ca.sumsqr(tau))
            # the residual force acts on the HAT, so the feet's ground force is whole-body Newton's
            # less it (the foot is pinned at the MTP: the pin's reaction)
            F_H, F_V_model, _ = body.functions["grf"](z, zd, zdd, S)
            feet = {"horizontal": F_H - r[0], "vertical": F_V_model - r[1], "moment": S}
            if self.ground:
                # the feet's ground force is the measured one: the rest of whole-body Newton is the residual's
                measured = dict(zip(self.ground, ca.vertsplit(P["ground"])))
                eq_ground = [(feet[a] - measured[a]) / body.body_weight for a in self.ground]
            # the vertical force under the feet bounds the centre of pressure (CopWithinFoot): the
            # measured one, else whole-body Newton's less the residual.  (Whole-body Newton's
            # alone let no residual lift a frame whose measured accelerations give a negative
            # vertical force, m (a_y + g) < 0: subject 6's fast sit-to-stand of
            # tests/data/recordings sits down faster than it falls at 20 of its 662 frames, which
            # had no static solution; its residual force is now reported and flagged there)
            F_V = measured["vertical"] if "vertical" in self.ground else feet["vertical"]
        res = res / ca.DM(residual_scale(self.coordinates))
        pat = body.functions["patella_residual"](z, alpha) * PATELLA_RESIDUAL_FACTOR
        l_MT, _ = body.functions["mtu"](z, zd, alpha)
        upper, lower = muscle_force_bound(body, l_MT, F)
        # the path constraints' rows; the foot is flat in the frames' given coordinates
        check_path(fm.path_constraints, "static optimization")
        constraints = [c for c in fm.path_constraints
                       if not ("moment" in self.ground and isinstance(c, CopWithinFoot))]
        # the activations that hold the forces isometrically (eq 20 with dF/dt = 0)
        a = ca.vertcat(*[mt.isometric_activation_for_force(m, l_MT[i], F[i]) for i, m in enumerate(body.muscles)])
        q = fm.point_quantities(z, zd, zdd, f, a, S, alpha)
        if F_V is not None:
            q = replace(q, grf_vertical=lambda: F_V)
        ineq = path_inequality(constraints, q)
        # a frame's objective: the goals of one point's physics; those of a motion (a tracking
        # term's reference, the regularizations of free accelerations and excitations) are the
        # transcription's, not a frame's; plus the residual and reserve actuators' cost
        obj = weighted_sum(fm.point_goals(frozenset()), q) + cost
        return obj, ca.vertcat(res, pat, *eq_ground), upper, ca.vertcat(lower, ineq), ineq.numel()

    def guess(self, phi_k, found=None, free_angles=None):
        """The scaled start of one frame at knee flexion phi_k (rad): ``found`` the found
        coordinates' values (a number or one per found coordinate; None: on the knee's passive
        path), ``free_angles`` those of the free angles."""
        body = self.body
        if found is None:
            passive = body.knee.passive_coordinates(float(phi_k))
            found = [passive[n] for n in self.found]
        values = {"found": np.asarray(found, float), "f": 0.05, "S": 0.5 * body.heel_x * body.body_weight,
                  "alpha": body.knee.patella.initial_guess(float(phi_k))}
        if self.free_angles:
            values["angles"] = free_angles
        if self.actuators:
            values["residual"] = values["reserve"] = 0.0
        w = self.w_layout.vector(values)
        return w / self.w_layout.scale

    def solve_frame(self, w0, p, lam0=None):
        """One frame's attempts (the class docstring): returns (w, slack above, slack below,
        stats of the attempt that converged, its method, its multipliers (lam_x, lam_g) where
        it solved the plain NLP, else None), or Nones and the last stats.  ``lam0``: the plain
        NLP's multipliers at ``w0`` (the previous frame's), which start IPOPT on the plain NLP
        there (IPOPT_WARM_START) before it starts from the point alone."""
        n, nm = self.w_layout.size, self.n_muscles
        lam = None
        # the objective's factor for this frame (the multipliers of the plain NLP scale with it:
        # they are taken and given unscaled)
        p = np.array(p, float)
        p[self.p_layout["objective_scale"]] = scale = self.objective_scale(w0, p)
        lam0 = None if lam0 is None else (scale * lam0[0], scale * lam0[1])

        def attempt(method, kind, x0, multipliers=None):
            nonlocal lam
            solver = self.nlpsol(method, kind)
            self._qp_used |= (method, kind) == ("sqp", "plain")
            lbx, ubx = self.variable_bounds(kind)
            start = {} if multipliers is None else {"lam_x0": multipliers[0], "lam_g0": multipliers[1]}
            sol = solver(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg, **start)
            st = _stats(solver)
            x = np.array(sol["x"]).ravel()
            if method == "sqp":
                # SQP's own test is absolute and its status can be stale (SQP_STALL): its point
                # and multipliers are judged by IPOPT's scaled test instead, to the same tolerance
                lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
                g = np.array(sol["g"]).ravel()
                error, violation = np.inf, np.inf
                # a step that left the bounds far behind can overflow (show_eval_warnings, _sqp)
                if all(np.isfinite(v).all() for v in (x, g, lam_x, lam_g)):
                    grad = np.array(self.lagrangian_gradient(kind)(x, p, lam_x, lam_g)).ravel()
                    error = kkt_error(grad, x, g, lam_x, lam_g, lbx, ubx, self.lbg, self.ubg)
                    violation = _violation(x, g, lbx, ubx, self.lbg, self.ubg)
                stalled = st.get("return_status") == SQP_STALL
                converged = np.isfinite(error) and (error <= self.tolerance or (
                    stalled and error <= ACCEPTABLE_TOL and violation <= self.tolerance))
                st = {**st, "success": bool(converged), "kkt_error": error}
            if st.get("success") and kind == "plain":
                lam = (np.array(sol["lam_x"]).ravel() / scale, np.array(sol["lam_g"]).ravel() / scale)
            return (x if st.get("success") else None), st

        def ipopt_plain(x0):
            if lam0 is not None:
                x, st = attempt("ipopt-warm", "plain", x0, lam0)
                if x is not None:
                    return x, st
            return attempt("ipopt", "plain", x0)

        def result(x, st, method):
            # IPOPT meets each bound to within its relaxation (1e-8): a slack is >= 0
            slack = np.maximum(x[n:], 0.0) if x.size > n else np.zeros(2 * nm)
            return x[:n], slack[:nm], slack[nm:], st, method, lam

        x, st = attempt("sqp", "plain", w0)
        if self.actuators:      # qpOASES (QP_SOLVERS): one that fails twice in a row is built anew
            self._sqp_failures = 0 if x is not None else self._sqp_failures + 1
            if self._sqp_failures >= 2:
                del self._solvers[("sqp", "plain")]
                self._sqp_failures, self._qp_used = 0, False
        if x is not None:
            return result(x, st, "sqp")
        if self.actuators:      # feasible points at every frame: no feasibility test, IPOPT solves it
            x, st = ipopt_plain(w0)
            if x is not None:
                return result(x, st, "ipopt")
            return None, None, None, st, None, None
        xf, st = attempt("sqp", "feasibility", np.r_[w0, np.zeros(2 * nm)])
        if xf is not None and xf[n:].max() <= self.tolerance:
            x, st = ipopt_plain(xf[:n])      # it has feasible points: solve it
            if x is not None:
                return result(x, st, "ipopt")
        elif xf is not None:                                # the bounds cannot be met: elastic
            for method in ("sqp", "ipopt"):
                x, st = attempt(method, "elastic", xf)
                if x is not None:
                    return result(x, st, method)
        else:
            x, st = ipopt_plain(w0)
            if x is not None:
                return result(x, st, "ipopt")
        x, st = attempt("ipopt", "elastic", np.r_[w0, np.zeros(2 * nm)])
        if x is not None:
            return result(x, st, "ipopt")
        return None, None, None, st, None, None

    def solve(self, t, z, zd, zdd, x_k_guess=None, skip_failed=False, ground=None) -> StaticSolution:
        """z, zd, zdd: (K, n_z) coordinates, velocities, accelerations (SI) of each frame; the
        found coordinates' columns of z are ignored (they are found: the rolling-sliding knee's
        contact location x_k; ``x_k_guess`` (K,) or (K, n_found) starts the search there, else,
        and where it is NaN (a frame of a saved reading that had no solution), at the passive
        path; a knee with none ignores it); ``ground`` (K, len(self.ground)) the measured
        ground force (N, N m) of an optimizer built with one.  Raises OptimizationFailed, or with
        ``skip_failed`` leaves a frame that has no solution as NaN and lists it in
        ``stats["failed_frames"]``."""
        z = np.atleast_2d(np.asarray(z, float))
        vel = np.atleast_2d(np.asarray(zd, float))
        acc = np.atleast_2d(np.asarray(zdd, float))
        K, nm = z.shape[0], self.n_muscles
        if self.actuators and self._qp_used:
            # qpOASES starts each QP from its last one (QP_SOLVERS): a motion is solved from a new
            # one, so that its numbers do not depend on what this optimizer solved before
            del self._solvers[("sqp", "plain")]
            self._qp_used = False
        coords = self.coordinates
        if bool(self.ground) != (ground is not None):
            raise ValueError(f"ground: the optimizer applies {self.ground or 'no'} measured ground force")
        ground = np.zeros((K, 0)) if ground is None else np.asarray(ground, float).reshape(K, len(self.ground))
        i_phi = coords.index("phi_k")
        W = np.zeros((K, self.w_layout.size))
        excess, deficit = np.zeros((K, nm)), np.zeros((K, nm))
        iterations, w0, lam0, elastic_frames, failed_frames, ipopt_frames = 0, None, None, [], [], []
        ifree = [coords.index(n) for n in self.free_angles]
        found_guess = (None if x_k_guess is None or not self.found
                       else np.asarray(x_k_guess, float).reshape(K, len(self.found)))
        for k in range(K):
            if w0 is None or found_guess is not None:
                guess = None if found_guess is None or not np.isfinite(found_guess[k]).all() else found_guess[k]
                w0, lam0 = self.guess(z[k, i_phi], guess, z[k, ifree]), None
            w, up, lo, st, method, lam = self.solve_frame(w0, self.parameters(z[k], vel[k], acc[k], ground[k]), lam0)
            if w is None:
                message = (f"static optimization did not converge at frame {k} "
                           f"(t = {float(np.asarray(t)[k]):.3f} s): {st.get('return_status')}")
                if not skip_failed:
                    raise OptimizationFailed(message, {"return_status": st.get("return_status"), "frame": k})
                failed_frames.append(k)          # no result for this frame: NaN, reported
                W[k] = excess[k] = deficit[k] = np.nan
                continue
            if max(up.max(initial=0.0), lo.max(initial=0.0)) > self.tolerance:
                elastic_frames.append(k)
                excess[k], deficit[k] = up, lo
            if method == "ipopt":
                ipopt_frames.append(k)
            iterations += int(st.get("iter_count", 0))
            W[k] = w0 = w
            lam0 = lam          # the start's multipliers, where it is the previous frame's solution of the plain NLP
        stats = {"return_status": "Solve_Succeeded" if not failed_frames else "Some_Frames_Failed",
                 "success": not failed_frames, "iterations": iterations, "frames": K,
                 "elastic_frames": elastic_frames, "failed_frames": failed_frames, "ipopt_frames": ipopt_frames,
                 "max_bound_excess": float(np.nanmax(excess, initial=0.0)),
                 "max_bound_deficit": float(np.nanmax(deficit, initial=0.0))}
        parts = self.w_layout.split(W * self.w_layout.scale)
        zs = z.copy()
        for j, n in enumerate(self.found):
            zs[:, coords.index(n)] = parts["found"][:, j]
        for j, n in enumerate(self.free_angles):
            zs[:, coords.index(n)] = parts["angles"][:, j]
        F = mt.forces(self.body.muscles, parts["f"])
        actuators = (dict(zip(self.actuator_columns, np.c_[parts["residual"], parts["reserve"]].T))
                     if self.actuators else None)
        return StaticSolution(np.asarray(t, float), zs, vel, acc, F, parts["S"][:, 0], parts["alpha"][:, 0],
                              stats, excess, deficit, actuators)


def steady_activations(body, z, F_mt, alpha):
    """Activations that hold F_mt isometrically (eq 20 with dF/dt = 0), and the excitations
    that hold those activations (da/dt = 0)."""
    l_MT = np.array(body.functions["mtu"](z, np.zeros(len(z)), alpha)[0]).ravel()
    a = np.array([float(mt.isometric_activation_for_force(p, l_MT[i], F_mt[i])) for i, p in enumerate(body.muscles)])
    a = np.clip(a, body.activation.a_min, body.activation.a_max)
    u = np.array([float(mt.excitation_for_steady_activation(body.activation, ai)) for ai in a])
    return a, np.clip(u, 0.0, 1.0)
