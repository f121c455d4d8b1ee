"""Static optimization's solvers (kneeforce.ocp.static): the fast SQP path and IPOPT find the
same optimum; the elastic mode relaxes both isometric bounds, so along an optimal-control
motion (itself a feasible point of the elastic NLP) every frame has a solution, and the frames
that need it are exactly those the plain NLP cannot solve."""
import casadi as ca
import numpy as np
import pytest

from kneeforce.model import musculotendon as mt
from kneeforce.ocp import static as static_module
from kneeforce.ocp.formulation import muscle_force_bound
from kneeforce.ocp.static import StaticOptimizer
from kneeforce.problem.study import problem_from_mapping
from kneeforce.results.trajectory import coordinates
from kneeforce.run.solve import solve

N = 100                 # the benchmark's mesh (benchmarks/bench_solve.py)
#: the model these solver tests were written on, before the quiet-standing fix (docs/standing.md):
#: Anderson & Pandy 1999's knee and hip extension stops and the upright final posture 0/0/0, whose
#: costly stance (tibialis anterior against gastrocnemius) gives the motion frames that need the
#: elastic mode and a standing frame on which SQP fails; the default model has neither
BEFORE_STANDING_FIX = {"model": {"body": {"joint_limits": {"knee": {"k3": 6.09, "k4": -33.94, "lower": -0.13},
                                                           "hip": {"k3": 1.51, "k4": -21.88, "lower": -0.6981}}}},
                       "task": {"final": {"ankle_dorsiflexion": 0.0, "knee_flexion": 0.0, "hip_flexion": 0.0}}}
#: the motion's model: also the activation and excitations before issue #23 (10/50 ms, an
#: excitation at every mesh point, rate regularization 1e-6); the default's slower rise leaves no
#: frame that needs the elastic mode
BEFORE_ISSUE_23 = {"model": {"body": {**BEFORE_STANDING_FIX["model"]["body"],
                                      "activation": {"tau_rise": 0.010, "tau_fall": 0.050}}},
                   "task": BEFORE_STANDING_FIX["task"], "objective": {"excitation_rate_regularization": 1e-6}}


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping({"solver": {"intervals": N, "controls": "mesh-points"}, **BEFORE_ISSUE_23})


@pytest.fixture(scope="module")
def motion(problem):
    tr = solve(problem, static_along=False).optimal
    coords = problem.body.coordinates
    return tr, coordinates(tr, coords), coordinates(tr, coords, "velocity"), coordinates(tr, coords, "acceleration")


@pytest.fixture(scope="module")
def optimizer(problem):
    return StaticOptimizer(problem)


@pytest.fixture(scope="module")
def along(optimizer, motion):
    tr, z, zd, zdd = motion
    return optimizer.solve(tr.time, z, zd, zdd, x_k_guess=tr["x_k_m"], skip_failed=True)


def _frame(optimizer, motion, k):
    tr, z, zd, zdd = motion
    w0 = optimizer.guess(z[k, optimizer.coordinates.index("phi_k")], tr["x_k_m"][k])
    return w0, optimizer.parameters(z[k], zd[k], zdd[k])


def _violation(optimizer, g):
    g = np.array(g).ravel()
    return max(np.max(optimizer.lbg - g), np.max(g - optimizer.ubg))


def test_sqp_and_ipopt_find_the_same_optimum(optimizer, motion, along):
    """Frame by frame from the same start, against IPOPT at tolerance 1e-10 with its bounds
    exact: the objective agrees to 1e-8 relative, the variables (scaled, order 1) to 1e-7,
    and both meet the constraints.  (IPOPT's default relaxes every bound by 1e-8, and its
    optimum then lies outside them by that much, 1e-7..3e-6 lower in objective.)"""
    plain = [k for k in range(len(motion[0].time)) if k not in along.stats["elastic_frames"]]
    assert len(plain) > 20
    sqp = optimizer.nlpsol("sqp")
    ipopt = ca.nlpsol("reference", "ipopt", optimizer._nlps["plain"], {
        "ipopt.tol": 1e-10, "ipopt.bound_relax_factor": 0.0, "ipopt.mu_strategy": "adaptive",
        "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})
    for k in plain[::7]:
        w0, p = _frame(optimizer, motion, k)
        args = dict(x0=w0, p=p, lbx=optimizer.lbw, ubx=optimizer.ubw, lbg=optimizer.lbg, ubg=optimizer.ubg)
        a, b = sqp(**args), ipopt(**args)
        assert sqp.stats()["success"] and ipopt.stats()["success"], k
        assert float(a["f"]) == pytest.approx(float(b["f"]), rel=1e-8), k
        np.testing.assert_allclose(np.array(a["x"]).ravel(), np.array(b["x"]).ravel(), atol=1e-7)
        assert _violation(optimizer, a["g"]) < optimizer.tolerance and _violation(optimizer, b["g"]) < 1e-9


def test_every_frame_along_the_optimal_control_motion_has_a_solution(along):
    st = along.stats
    assert st["success"] and st["failed_frames"] == [] and not np.isnan(along.F_mt).any()
    # the SQP path converges on its own here: IPOPT is a fallback, not the rule
    assert st["ipopt_frames"] == []


def test_elastic_frames_are_those_without_a_plain_solution(optimizer, motion, along):
    """Near standing the motion's shortening fibres give less than their isometric minimum
    (force-velocity); IPOPT confirms that the plain NLP has no solution at those frames, and
    the elastic solution lies below the minimum by exactly the reported deficit."""
    elastic = along.stats["elastic_frames"]
    assert elastic, "the default motion's last frames need the elastic mode (see the module docstring)"
    assert along.stats["max_bound_excess"] == 0.0 and along.stats["max_bound_deficit"] > 1e-6
    body = optimizer.body
    for k in elastic:
        w0, p = _frame(optimizer, motion, k)
        optimizer.solver(x0=w0, p=p, lbx=optimizer.lbw, ubx=optimizer.ubw, lbg=optimizer.lbg, ubg=optimizer.ubg)
        assert not optimizer.solver.stats()["success"], k
        z, zd, alpha = along.z[k], along.zd[k], along.alpha[k]
        l_MT = np.array(body.functions["mtu"](z, zd, alpha)[0]).ravel()
        upper, lower = (np.array(v).ravel() for v in muscle_force_bound(body, l_MT, along.F_mt[k]))
        assert np.max(upper) < 1e-8
        # lower = F/F0 - isometric minimum: -deficit where relaxed, >= 0 elsewhere
        np.testing.assert_allclose(np.minimum(lower, 0.0), -along.bound_deficit[k], atol=1e-8)
    plain = [k for k in range(len(motion[0].time)) if k not in elastic]
    assert np.all(along.bound_deficit[plain] == 0.0) and np.all(along.bound_excess == 0.0)


def test_the_optimal_control_solution_is_a_feasible_point_of_the_elastic_nlp(optimizer, motion):
    """The mechanism behind the previous test: with the motion's own forces the bounds'
    violation is only on the lower side, and small."""
    tr, z, zd, zdd = motion
    body = optimizer.body
    lowest = 0.0
    for k in range(len(tr.time)):
        F = np.array([tr[f"force_{m}_lumped_N"][k] for m in body.muscle_names])
        l_MT = np.array(body.functions["mtu"](z[k], zd[k], np.radians(tr["patella_alpha_deg"][k]))[0]).ravel()
        upper, lower = (np.array(v).ravel() for v in muscle_force_bound(body, l_MT, F))
        assert np.max(upper) < 1e-6, k
        lowest = min(lowest, np.min(lower))
    assert -0.01 < lowest < 0.0


def test_a_solver_without_statistics_counts_as_not_converged():
    class Broken:
        def stats(self):
            raise RuntimeError("Error in Function::stats\nbasic_string: construction from null is not valid")
    st = static_module._stats(Broken())
    assert st["success"] is False and "construction from null" in st["return_status"]


def test_a_frame_with_a_plain_solution_is_never_made_elastic():
    """Standing (0/0/0 on BEFORE_STANDING_FIX's model) with a heavily weighted ACL term: the
    elastic NLP's penalty is not exact there (relaxing the lower bounds by 0.007 F0 would lower
    the objective from 5.86 to 3.32), and SQP does not converge on the plain NLP from the
    standard start.  The feasibility step finds that the bounds can be met, so the frame is
    solved plain, by IPOPT, to IPOPT's own optimum."""
    from kneeforce.problem.definition import posture_z
    problem = problem_from_mapping({"objective": {"term": [
        {"kind": "muscle_stress_squared", "weight": 1.0},
        {"kind": "ligament_force_squared", "ligament": "ACL", "weight": 50.0}]}, **BEFORE_STANDING_FIX})
    so = StaticOptimizer(problem)
    z = np.asarray(posture_z(problem.body.coordinates, problem.task.final), float)[None, :]
    s = so.solve([0.0], z, 0 * z, 0 * z)
    assert s.stats["success"] and s.stats["elastic_frames"] == [] and s.stats["max_bound_deficit"] == 0.0
    assert s.stats["ipopt_frames"] == [0]
    w0, p = so.guess(z[0, so.coordinates.index("phi_k")]), so.parameters(z[0], 0 * z[0], 0 * z[0])
    bounds = dict(p=p, lbx=so.lbw, ubx=so.ubw, lbg=so.lbg, ubg=so.ubg)
    so.nlpsol("sqp")(x0=w0, **bounds)
    assert not so.nlpsol("sqp").stats()["success"], "the feasibility step is not exercised here any more"
    ref = so.solver(x0=w0, **bounds)
    assert so.solver.stats()["success"]
    F_ref = mt.forces(so.body.muscles, np.array(ref["x"]).ravel()[so.w_layout["f"]])
    np.testing.assert_allclose(s.F_mt[0], F_ref, rtol=1e-5, atol=1e-3)


def test_a_rest_posture_below_the_isometric_minimum_is_infeasible_and_names_the_muscles(problem):
    """At rest the fibres are isometric, so an elastic rest frame is a posture the model
    cannot hold.  A deficit (less force than passive plus minimal activation give) names its
    muscles as an excess does; slacks below the optimizer's tolerance are not listed."""
    from kneeforce.ocp.boundary import Infeasible, rest_state
    from kneeforce.ocp.formulation import Formulation

    fm = Formulation(problem)
    real = StaticOptimizer(fm)
    names = fm.body.muscle_names
    deficit = np.zeros((1, len(names)))
    deficit[0, names.index("VAS")], deficit[0, names.index("HAMS")] = 0.023, 1e-10

    class Elastic:
        tolerance = real.tolerance

        def solve(self, t, z, zd, zdd):
            s = real.solve(t, z, zd, zdd)
            s.stats["elastic_frames"] = [0]
            s.bound_excess, s.bound_deficit = np.zeros_like(deficit), deficit
            return s

    with pytest.raises(Infeasible) as e:
        rest_state(fm, problem.task.final, optimizer=Elastic(), phase="final standing posture")
    assert "VAS needs -0.023 F0" in str(e.value) and "HAMS" not in str(e.value)
    assert e.value.stats["below_minimum"] == {"VAS": 0.023} and e.value.stats["saturated"] == {}
    assert e.value.stats["infeasible"] is True


def test_a_qpoases_sqp_that_fails_twice_in_a_row_is_built_anew(monkeypatch):
    """With the actuators the SQP's QPs are qpOASES's, whose hot start cannot recover from a
    failed QP (kneeforce.ocp.static.QP_SOLVERS): after two failed attempts in a row the SQP is
    built anew, after one it is kept, and IPOPT still solves each frame.  SQP is stopped after
    one iteration here, so that its attempts fail."""
    from kneeforce.problem.definition import posture_z
    problem = problem_from_mapping({})
    monkeypatch.setattr(static_module, "SQP_MAX_ITER", 1)
    so = StaticOptimizer(problem, actuators=True)
    z = np.asarray(posture_z(problem.body.coordinates, problem.task.initial), float)
    w0, p = so.guess(z[so.coordinates.index("phi_k")]), so.parameters(z, 0 * z, 0 * z)
    built = so.nlpsol("sqp")
    first = so.solve_frame(w0, p)
    assert first[4] == "ipopt" and so.nlpsol("sqp") is built          # one failure: kept
    second = so.solve_frame(w0, p)
    assert second[4] == "ipopt" and so.nlpsol("sqp") is not built     # two in a row: new
    np.testing.assert_allclose(second[0], first[0], atol=1e-6)
