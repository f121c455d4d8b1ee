"""Predictive optimal control and static optimization: constraints, boundary conditions,
force decomposition, reproducibility, failure reporting (paper section 4)."""
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from kneeforce.model import musculotendon as mt
from kneeforce.ocp.collocation import Collocation
from kneeforce.ocp.static import StaticOptimizer
from kneeforce.problem.definition import posture_z
from kneeforce.problem.study import problem_from_mapping
from kneeforce.run.solve import SolveFailed, solve

N = 14


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping({"solver": {"intervals": N}})


@pytest.fixture(scope="module")
def solution(problem):
    return solve(problem)


def _node_arrays(problem, raw):
    body = problem.body
    F0 = np.array([m.F0 for m in body.muscles])
    return raw["z"], raw["zd"], raw["zdd"], raw["f"] * F0, raw["S"][:, 0], raw["alpha"][:, 0]


def test_converges_and_meets_boundary_conditions(problem, solution):
    assert solution.summary["converged"] and solution.stats["constraint_violation"] < 1e-5
    z, zd, zdd, F, S, alpha = _node_arrays(problem, solution.raw)
    task = problem.task
    # t = 0: the static squat at rest
    np.testing.assert_allclose(z[0, [1, 2, 4]], [task.initial.ankle_dorsiflexion, task.initial.hip_flexion,
                                                 task.initial.knee_flexion], atol=1e-12)
    assert np.max(np.abs(zd[0])) < 1e-12 and np.max(np.abs(zdd[0])) < 1e-6
    # t = t_f: standing, at rest, vertical ground force = body weight (eq 32)
    np.testing.assert_allclose(z[-1, [1, 2, 4]], [task.final.ankle_dorsiflexion, task.final.hip_flexion,
                                                  task.final.knee_flexion], atol=1e-12)
    assert np.max(np.abs(zd[-1])) < 1e-12 and np.max(np.abs(zdd[-1])) < 1e-12
    assert solution.optimal["grf_vertical_bw"][-1] == pytest.approx(1.0, abs=1e-9)
    # the foot stays flat
    assert np.max(np.abs(z[:, 0])) < 1e-12


def test_equations_of_motion_and_muscle_dynamics_hold_at_every_node(problem, solution):
    body = problem.body
    z, zd, zdd, F, S, alpha = _node_arrays(problem, solution.raw)
    a = solution.raw["a"]
    df = solution.raw["df"]
    for k in range(len(solution.raw.t)):
        res = np.array(body.functions["residual"](z[k], zd[k], zdd[k], F[k], S[k], alpha[k])).ravel()
        assert np.max(np.abs(res)) < 1e-3          # N m / N, against forces of 1e3-1e4
        assert abs(float(body.functions["patella_residual"](z[k], alpha[k]))) < 1e-7
        l_MT, v_MT = (np.array(v).ravel() for v in body.functions["mtu"](z[k], zd[k], alpha[k]))
        for i, p in enumerate(body.muscles):
            r = float(mt.implicit_residual(p, l_MT[i], v_MT[i], F[k, i], df[k, i] * p.F0, a[k, i]))
            assert abs(r) < 1e-6


def test_contact_force_split_is_exact_and_compressive(solution):
    for traj in (solution.optimal, solution.static):
        parts = (traj["tibiofemoral_gravity_inertia_lumped_N"] + traj["tibiofemoral_ligament_lumped_N"]
                 + traj["tibiofemoral_muscle_lumped_N"])
        np.testing.assert_allclose(parts, traj["tibiofemoral_force_lumped_N"], rtol=0, atol=1e-8)
        assert np.all(traj["tibiofemoral_force_lumped_N"] > 0)
        np.testing.assert_allclose(traj["tibiofemoral_force_per_knee_N"] * 2, traj["tibiofemoral_force_lumped_N"])


def test_static_optimization_matches_an_independent_qp(problem, solution):
    """At the squat the equations of motion are linear in (F, S) once x_k and alpha are
    fixed: SciPy's SLSQP on that QP must find the same muscle forces."""
    body = problem.body
    st = solution.static
    so = StaticOptimizer(problem)
    task = problem.task
    s = so.solve([0.0], [posture_z(body.coordinates, task.initial)], np.zeros((1, 5)), np.zeros((1, 5)))
    z, alpha = s.z[0], s.alpha[0]
    F0 = np.array([m.F0 for m in body.muscles])
    res = lambda F, S: np.array(body.functions["residual"](z, np.zeros(5), np.zeros(5), F, S, alpha)).ravel()  # noqa: E731
    base = res(np.zeros(8), 0.0)
    A = np.column_stack([res(np.eye(8)[i], 0.0) - base for i in range(8)] + [res(np.zeros(8), 1.0) - base])
    l_MT = np.array(body.functions["mtu"](z, np.zeros(5), alpha)[0]).ravel()
    a_max = float(mt.steady_state_activation(body.activation, 1.0))   # what u = 1 sustains
    ub = [mt.max_isometric_tendon_force(p, l_MT[i], a_max) for i, p in enumerate(body.muscles)]
    lb = [mt.max_isometric_tendon_force(p, l_MT[i], body.activation.a_min) for i, p in enumerate(body.muscles)]
    cop_lo = body.heel_x * body.body_weight   # static: F_V = body weight
    out = minimize(lambda v: np.sum((v[:8] / F0) ** 2), np.r_[s.F_mt[0], s.S[0]], method="SLSQP",
                   jac=lambda v: np.r_[2 * v[:8] / F0 ** 2, 0.0],
                   constraints=[{"type": "eq", "fun": lambda v: A @ v + base, "jac": lambda v: A}],
                   bounds=list(zip(lb, ub)) + [(cop_lo, 0.0)], options={"ftol": 1e-14, "maxiter": 500})
    assert out.success
    np.testing.assert_allclose(out.x[:8], s.F_mt[0], rtol=1e-4, atol=1.0)
    # and the static trajectory of the solution starts from this squat
    assert st["tibiofemoral_force_lumped_N"][0] == pytest.approx(solution.optimal["tibiofemoral_force_lumped_N"][0],
                                                                rel=1e-6)


def test_same_problem_same_numbers(problem, solution):
    again = solve(problem, static_along=False)
    assert again.stats["objective"] == solution.stats["objective"]
    np.testing.assert_array_equal(again.raw.x, solution.raw.x)


def test_hermite_simpson_agrees_with_trapezoidal(problem, solution):
    hs = solve(problem.with_solver(transcription="hermite-simpson", intervals=10), static_along=False)
    assert hs.summary["converged"]
    assert hs.stats["objective"] == pytest.approx(solution.stats["objective"], rel=0.05)
    assert hs.summary["peak_tibiofemoral_force_bw"] == pytest.approx(solution.summary["peak_tibiofemoral_force_bw"],
                                                                     rel=0.05)


def test_warm_start_from_a_previous_solution(problem, solution):
    cold = Collocation(problem.with_solver(intervals=N + 6)).solve()
    warm = solve(problem.with_solver(intervals=N + 6), guess=solution.raw, static_along=False)
    assert warm.summary["converged"] and cold.stats["success"]
    # the same optimum from either start; interpolated primal values (no multipliers) are
    # not always a faster start than the minimum-jerk guess, but never a much slower one
    assert warm.stats["objective"] == pytest.approx(cold.stats["objective"], rel=1e-4)
    assert warm.stats["iterations"] <= cold.stats["iterations"] + 5


def test_a_failed_solve_is_reported_not_returned(problem):
    with pytest.raises(SolveFailed) as e:
        solve(problem.with_solver(max_iterations=3), static_along=False)
    assert e.value.stats["success"] is False and e.value.stats["iterations"] == 3
    assert "did not converge" in str(e.value)


def test_peak_contact_force_at_the_deep_squat(solution):
    """Paper section 5: the peak tibiofemoral force occurs near the initial deep squat."""
    t_peak = solution.summary["peak_tibiofemoral_force_time_s"]
    assert t_peak < 0.35 * solution.optimal.time[-1]
    assert solution.summary["peak_tibiofemoral_force_bw"] > 2.0
    assert math.isfinite(solution.summary["ligament_share_of_contact"])


def test_static_frames_without_solution_are_reported_not_invented(problem):
    """A posture whose centre of mass lies behind the heel has no static solution: the
    optimizer raises, or (along a motion) leaves the frame NaN and lists it."""
    so = StaticOptimizer(problem)
    good = posture_z(problem.body.coordinates, problem.task.initial)
    bad = [0.0, 0.0, 0.0, 0.0, math.radians(90.0)]      # sitting back on the heels
    with pytest.raises(Exception) as e:
        so.solve([0.0], [bad], np.zeros((1, 5)), np.zeros((1, 5)))
    assert "did not converge" in str(e.value)
    s = so.solve([0.0, 0.1], [good, bad], np.zeros((2, 5)), np.zeros((2, 5)), skip_failed=True)
    assert s.stats["failed_frames"] == [1] and not s.stats["success"]
    assert np.all(np.isfinite(s.F_mt[0])) and np.all(np.isnan(s.F_mt[1]))


def test_no_excitation_jump_at_the_end_and_a_steady_final_state(problem, solution):
    """t_f is a static equilibrium of the whole system (eq 32 and steady muscles): zero force
    rates and da/dt = 0, so no excitation jumps over the last interval (issue #9 item 6)."""
    raw = solution.raw
    u, a, df = raw["u"], raw["a"], raw["df"]
    assert np.max(np.abs(df[-1])) < 1e-9
    act = problem.body.activation
    adot = [float(mt.activation_derivative(act, u[-1, i], a[-1, i])) for i in range(u.shape[1])]
    assert np.max(np.abs(adot)) < 1e-6
    du = np.abs(np.diff(u, axis=0))
    assert np.all(du[-1] <= du[:-1].max(axis=0) + 1e-9)
    # the reported peak is not a boundary artefact: it is in the squat, not at t_f
    assert solution.summary["peak_tibiofemoral_force_time_s"] < 0.5 * problem.task.duration


def test_excitation_nodes_parameterize_the_controls(problem, solution):
    """solver.excitation_nodes = K: u is linear between K equally spaced nodes (the paper's
    parameterization) and, being less free, cannot reach a lower optimum."""
    K = 8
    sol = solve(problem.with_solver(excitation_nodes=K), static_along=False)
    assert sol.summary["converged"]
    raw = sol.raw
    tn = np.linspace(0.0, problem.task.duration, K)
    nodes = np.array([[np.interp(t, raw.t, raw["u"][:, i]) for i in range(raw["u"].shape[1])] for t in tn])
    for i in range(nodes.shape[1]):
        np.testing.assert_allclose(raw["u"][:, i], np.interp(raw.t, tn, nodes[:, i]), atol=1e-7)
    assert sol.stats["objective"] >= solution.stats["objective"] - 1e-7
    with pytest.raises(Exception, match="excitation_nodes: must be"):
        problem_from_mapping({"solver": {"intervals": 10, "excitation_nodes": 12}})


def test_both_static_readings(problem, solution):
    """Issue #9 item 7: the inverse-dynamics reading uses the motion's velocities and
    accelerations; the quasi-static one holds each posture at rest.  They coincide where the
    body is at rest (t = 0) and differ where it accelerates."""
    st, qs = solution.static, solution.quasistatic
    assert qs is not None and qs.meta["kind"] == "quasistatic_optimization"
    for c in ("knee_flexion_velocity_deg_s", "hip_flexion_acceleration_deg_s2", "x_k_velocity_m_s"):
        assert np.all(qs[c] == 0.0)
    np.testing.assert_allclose(qs["knee_flexion_deg"], solution.optimal["knee_flexion_deg"])
    assert qs["tibiofemoral_force_per_knee_N"][0] == pytest.approx(st["tibiofemoral_force_per_knee_N"][0], rel=1e-5)
    assert not np.allclose(qs["tibiofemoral_force_per_knee_N"], st["tibiofemoral_force_per_knee_N"], rtol=1e-2)
    m = solution.summary
    assert m["peak_tibiofemoral_force_quasistatic_bw"] == pytest.approx(
        float(np.nanmax(qs["tibiofemoral_force_per_knee_bw"])))
    assert "peak_tibiofemoral_force_static_bw" in m
    # in static equilibrium the ground force is body weight at every frame
    np.testing.assert_allclose(qs["grf_vertical_bw"], 1.0, atol=1e-9)


def test_an_infeasible_task_is_reported_as_infeasible_with_the_saturated_muscle():
    """Issue #14 item 8: vasti at a quarter strength cannot hold the squat: the solve is refused
    before any optimal control as infeasible, naming the muscle and the phase."""
    from kneeforce.sweep.case import feasibility
    weak = problem_from_mapping({"model": {"muscles": {"VAS": {"strength_scale": 0.25}}}, "solver": {"intervals": 8}})
    with pytest.raises(SolveFailed) as e:
        solve(weak, static_along=False)
    assert str(e.value).startswith("infeasible:") and "VAS" in str(e.value) and "initial squat" in str(e.value)
    assert e.value.stats["infeasible"] is True and "VAS" in e.value.stats["saturated"]
    ok, reason = feasibility(weak)
    assert not ok and "VAS" in reason
    assert feasibility(problem_from_mapping({"solver": {"intervals": 8}})) == (True, "")
