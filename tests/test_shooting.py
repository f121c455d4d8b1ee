"""The paper's single-shooting method (kneeforce.shooting): forward dynamics and a tiny solve."""
import numpy as np
import pytest

from kneeforce.config.schema import ParameterError
from kneeforce.model import musculotendon as mt
from kneeforce.ocp.formulation import Formulation, residual_scale
from kneeforce.ocp.shooting import TERMINAL_TOLERANCE, solve_shooting
from kneeforce.ocp.shooting.dynamics import patella_newton_check
from kneeforce.ocp.shooting.integration import Simulator, radau_steps
from kneeforce.ocp.shooting.nlp import SensitivityNLP
from kneeforce.ocp.tasks import task_for
from kneeforce.problem.study import problem_from_mapping
from kneeforce.results.trajectory import derive


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping({})


@pytest.fixture(scope="module")
def sim(problem):
    # 21 nodes on t_f = 1 s: one segment is 0.05 s
    return Simulator(problem, nodes=21, samples_per_segment=5)


def test_patella_newton_converges(problem):
    knee = problem.body.knee
    err, res = patella_newton_check(knee.patella, knee.x_k_ref + np.array([-0.02, 0.0, 0.02]),
                                    np.linspace(0.0, 2.1, 43))
    assert err < 1e-10 and res < 1e-12


def _layouts(sim):
    return sim.formulation.x_layout, sim.formulation.y_layout


def test_initial_static_squat_stays_at_rest(sim):
    """The static-optimization squat with its steady excitations is an equilibrium of the
    forward dynamics: zero accelerations, and 0.05 s of simulation keep it at rest."""
    x0 = sim.x0
    XL, YL = _layouts(sim)
    assert np.all(x0[XL["zd"]] == 0)
    xdot, _, y, F_V = sim.rhs(x0, sim.u_static)
    y = np.array(y).ravel()
    assert np.max(np.abs(y[YL["zdd"]])) < 1e-8                       # rad/s^2, m/s^2
    assert abs(float(F_V) / sim.body.body_weight - 1.0) < 1e-9         # eq 32 holds at rest
    assert np.max(np.abs(np.array(xdot).ravel()[XL["a"]])) < 1e-10    # activations steady
    X, Q = sim.segment(x0, sim.u_static, sim.u_static)
    assert sim.h == pytest.approx(0.05)
    assert np.max(np.abs(X[:, :5] - x0[:5])) < 1e-8
    assert np.max(np.abs(X[:, XL["zd"]])) < 1e-6
    assert np.max(np.abs(X[:, XL["f"]] - x0[XL["f"]])) < 1e-4
    # the cost is the integral of sum (F/F0)^2
    assert Q[-1] == pytest.approx(0.05 * np.sum(x0[XL["f"]] ** 2), rel=1e-5)


def test_rhs_matches_body_residual(problem, sim):
    """Forward dynamics -> inverse dynamics round trip at random states: the body's implicit
    residual, the patellar equilibrium and eq 20's implicit form all vanish; the foot is flat."""
    body = problem.body
    fn = body.functions
    XL, YL = _layouts(sim)
    rng = np.random.default_rng(3)
    x0 = sim.x0
    for _ in range(12):
        x = x0.copy()
        x[1] += rng.uniform(-0.4, 0.2)
        x[2] += rng.uniform(-1.5, 0.3)
        x[4] = rng.uniform(0.05, 2.0)
        x[3] += rng.uniform(-0.003, 0.003)
        x[5] = 0.0
        x[6:10] = rng.normal(0, 1.0, 4) * np.r_[1, 1, 0.01, 1]
        x[XL["a"]] = rng.uniform(0.2, 1.0, 8)
        # tendon forces near the isometric force of the random activation (a valid fibre state)
        al = body.solve_alpha(x[:5])
        l_MT = np.array(fn["mtu"](x[:5], x[5:10], al)[0]).ravel()
        x[XL["f"]] = [max(mt.max_isometric_tendon_force(p, l_MT[i], x[XL["a"]][i]), 0.01 * p.F0) / p.F0
                      * rng.uniform(0.8, 1.2) for i, p in enumerate(body.muscles)]
        u = rng.uniform(0, 1, 8)
        xdot, _, y, _ = sim.rhs(x, u)
        xdot, y = np.array(xdot).ravel(), np.array(y).ravel()
        z, zd, f, a = x[XL["z"]], x[XL["zd"]], x[XL["f"]], x[XL["a"]]
        zdd, df, S, alpha = y[YL["zdd"]], y[YL["df"]], y[YL["S"]][0], y[YL["alpha"]][0]
        F0 = np.array([m.F0 for m in body.muscles])
        assert zdd[0] == 0.0
        np.testing.assert_allclose(xdot[XL["zd"]], zdd)
        res = np.array(fn["residual"](z, zd, zdd, f * F0, S, alpha)).ravel() / residual_scale(body.coordinates)
        assert np.max(np.abs(res)) < 1e-9
        fwd = np.array(fn["forward"](z, zd, f * F0, S, alpha)).ravel()
        np.testing.assert_allclose(fwd, zdd, atol=1e-8 * max(1.0, np.max(np.abs(zdd))))
        assert abs(float(fn["patella_residual"](z, alpha))) < 1e-12
        l_MT, v_MT = (np.array(v).ravel() for v in fn["mtu"](z, zd, alpha))
        for i, p in enumerate(body.muscles):
            r = float(mt.implicit_residual(p, l_MT[i], v_MT[i], f[i] * p.F0, df[i] * p.F0, a[i]))
            # exact while the tendon lengthens; the explicit law's toe softens a shortening one
            F_toe = 0.5 * p.k_T * mt.TENDON_TOE_STRAIN * p.l_T_slack
            tol = 1e-9 + (0 if df[i] >= 0 else 2 * (F_toe / (f[i] * p.F0)) ** 2 * abs(df[i] * p.F0) / (p.k_T * p.l_M_opt))
            assert abs(r) < tol
        adot = [float(mt.activation_derivative(body.activation, u[i], a[i])) for i in range(8)]
        np.testing.assert_allclose(xdot[XL["a"]], adot, rtol=1e-12, atol=1e-12)


def test_foot_stays_flat(sim):
    """0.1 s with excitations far from the static ones: theta_f and theta_f' stay zero while
    the body moves."""
    x = sim.x0
    u_b = np.clip(sim.u_static + np.array([0.2, 0.3, 0.0, 0.2, 0.0, 0.2, 0.3, 0.2]), 0, 1)
    X1, _ = sim.segment(x, sim.u_static, u_b)
    X2, _ = sim.segment(X1[-1], u_b, u_b)
    X = np.vstack([X1, X2])
    assert np.max(np.abs(X[:, 0])) < 1e-12 and np.max(np.abs(X[:, 5])) < 1e-12
    assert np.max(np.abs(X[:, [1, 2, 4]] - sim.x0[[1, 2, 4]])) > 1e-3   # it did move


def test_shooting_gradient_setting():
    assert problem_from_mapping({}).solver.shooting_gradient == "sensitivity"
    pr = problem_from_mapping({"solver": {"shooting_gradient": "forward-difference"}})
    assert pr.solver.shooting_gradient == "forward-difference"
    with pytest.raises(ParameterError, match="shooting_gradient"):
        problem_from_mapping({"solver": {"shooting_gradient": "adjoint"}})


@pytest.fixture(scope="module")
def sim3(problem):
    return Simulator(problem, nodes=3)


@pytest.mark.parametrize("lifted", [False, True])
def test_sensitivity_jacobian_matches_central_differences(sim3, lifted):
    """The exact Jacobian of (J, constraints) through the Radau integration equals a
    central finite difference of the same NLP at a random point (1e-5 relative)."""
    nlp = SensitivityNLP(sim3, radau_steps(sim3.h, 0.05), lifted=lifted)
    rng = np.random.default_rng(7)
    U = np.clip(np.tile(sim3.u_static, (3, 1)) + rng.uniform(-0.01, 0.01, (3, 8)), 0.0, 1.0)
    w = nlp.lift(U)
    if lifted:   # node states off the trajectory: the defects are not zero
        w[nlp.n_u:] += rng.normal(0, 1e-3, nlp.n_s)
    e, jac = nlp.jacobian(w)
    jac = np.array(jac)
    assert np.all(np.isfinite(e)) and jac.shape == (nlp.n_out, nlp.nv)
    np.testing.assert_allclose(nlp.values(w), e)
    cols = rng.choice(nlp.n_u, 6, replace=False).tolist()
    if lifted:
        cols += (nlp.n_u + rng.choice(nlp.n_s, 6, replace=False)).tolist()
    # the truncation error is O(h^2) (1e-5 at h = 3e-5): the dynamics are very nonlinear; the
    # path rows (the contact force through the accelerations) more so: 2.4e-4 of the column at
    # 1e-6 for the first stage's contact force, 3.5e-7 at 1e-7, so they take the smaller step
    k = nlp.n_out - nlp.n_path
    assert nlp.n_path == 3 * 3 * radau_steps(sim3.h, 0.05) * 2      # 3 rows x 3 stages x steps x 2 segments
    for rows, h in ((slice(0, k), 1e-6), (slice(k, None), 1e-7)):
        for j in cols:
            d = np.zeros(nlp.nv)
            d[j] = h
            fd = (nlp.values(w + d) - nlp.values(w - d))[rows] / (2 * h)
            scale = max(np.max(np.abs(jac[:, j])), 1e-8)
            assert np.max(np.abs(fd - jac[rows, j])) <= 1e-5 * scale, (j, rows)


def test_failed_integration_gives_nan_and_is_counted(sim3):
    """A point whose integration fails (CasADi raises: a Radau step's Newton iteration did
    not converge) returns NaN values and derivatives, which IPOPT's line search rejects,
    instead of raising, and is counted."""
    nlp = SensitivityNLP(sim3, radau_steps(sim3.h, 0.1))
    U = np.tile(sim3.u_static, (3, 1)).ravel()
    assert np.all(np.isfinite(nlp.values(U))) and nlp.n_failed == 0

    def broken(w):
        raise RuntimeError("Error in Function::call for 'radau_step'\nrootfinder process failed")

    nlp.values_fn = nlp.jacobian_fn = broken
    e = nlp.values(U + 1e-3)
    assert np.all(np.isnan(e)) and nlp.n_failed == 1 and nlp.failures == ["rootfinder process failed"]
    e, jac = nlp.jacobian(U + 1e-3)
    assert np.all(np.isnan(e)) and np.all(np.isnan(np.array(jac.nonzeros()))) and nlp.n_failed == 2
    assert sim3.fail_count >= 2


def test_masked_rootfinder_breakdown_is_a_failure_and_node_states_are_bounded(sim3):
    """A node state outside the model's range (vasti activation -0.004 with some tendon
    force: a*f_L is floored, the inverse force-velocity curve overflows, dF/dt is NaN) makes
    the stage Jacobian NaN; CasADi's Newton rootfinder then reports success with its guess
    unchanged, so the raw values are finite while the derivatives are NaN (IPOPT:
    Invalid_Number_Detected).  The stage-residual check makes values and derivatives both
    NaN (a failed, counted evaluation), and the lifted NLP's bounds exclude such states."""
    nlp = SensitivityNLP(sim3, radau_steps(sim3.h, 0.1), lifted=True)
    w = nlp.lift(np.tile(sim3.u_static, (3, 1)))
    lb, ub = nlp.bounds()
    assert np.all((w >= lb) & (w <= ub)) and np.all(lb[:nlp.n_u] == 0) and np.all(ub[:nlp.n_u] == 1)
    assert np.all(np.isfinite(nlp.values(w))) and nlp.n_failed == 0
    XL = sim3.formulation.x_layout
    i_a, i_f = XL.index("a", "VAS"), XL.index("f", "VAS")
    w[nlp.n_u + i_a] = -0.004 / nlp.x_scale[i_a]
    w[nlp.n_u + i_f] = 0.05 / nlp.x_scale[i_f]
    assert not (lb[nlp.n_u + i_a] <= w[nlp.n_u + i_a])
    raw, R = nlp.values_fn(w)
    assert np.all(np.isfinite(np.array(raw))) and np.isnan(float(R))     # the masked breakdown
    assert np.all(np.isnan(nlp.values(w))) and nlp.n_failed == 1
    e, jac = nlp.jacobian(w)
    assert np.all(np.isnan(e)) and np.all(np.isnan(np.array(jac.nonzeros()))) and nlp.n_failed == 2
    assert "rootfinder breakdown" in nlp.failures[0]


@pytest.mark.parametrize("gradient", ["forward-difference", "sensitivity"])
def test_tiny_shooting_solve(problem, gradient):
    pr = problem.with_solver(method="shooting", shooting_nodes=3, max_iterations=2, shooting_gradient=gradient)
    res = solve_shooting(pr)
    K = len(res.t)
    assert K >= 101 and res.t[0] == 0.0 and res.t[-1] == pytest.approx(problem.task.duration)
    assert res.x.shape == (K, res.x_layout.size) and res.y.shape == (K, res.y_layout.size)
    assert res.w.shape == (3, 8) and np.all((res.w >= 0) & (res.w <= 1))
    st = res.stats
    for key in ("return_status", "success", "iterations", "constraint_violation", "wall_time_s",
                "intervals", "transcription"):
        assert key in st
    assert st["transcription"] == "shooting" and st["intervals"] == 2
    assert st["shooting_gradient"] == gradient and st["shooting_nodes"] == 3
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.y))
    # the excitations in y are the interpolated nodes; the foot is flat
    np.testing.assert_allclose(res["u"][0], res.w[0])
    np.testing.assert_allclose(res["u"][-1], res.w[-1])
    assert np.max(np.abs(res.x[:, 0])) < 1e-12
    fm = Formulation(problem)
    np.testing.assert_allclose(res.x[0], fm.x_layout.join(task_for(problem).initial_rest(fm).state(fm)))
    F0 = np.array([m.F0 for m in problem.body.muscles])
    # the flag is truthful: success only with converged SLSQP and terminal constraints held
    names = ("theta_a", "theta_h", "phi_k", "theta_a_dot", "theta_h_dot", "phi_k_dot", "F_V/BW-1")
    assert tuple(st["terminal_constraints"]) == names      # the task's final angles, their speeds, eq 32
    tc = np.array([st["terminal_constraints"][k] for k in names])
    # the violation is the largest of the terminal constraints' and the path constraints' (at
    # every stage point: an unconverged solve may violate either more)
    assert st["constraint_violation"] == pytest.approx(max(np.max(np.abs(tc)), -st["min_path_constraint"]))
    assert st["success"] == (st["nlp_success"] and st["constraint_violation"] <= TERMINAL_TOLERANCE)
    assert st["iterations"] <= 2
    if st["iterations"] >= 2 and st["constraint_violation"] > TERMINAL_TOLERANCE:
        assert st["success"] is False
    assert res.objective == pytest.approx(st["objective"])
    # every derived force can be computed from the result
    traj = derive(problem.body, res.t, res["z"], res["zd"], res["zdd"], res["f"] * F0, res["S"][:, 0],
                  res["alpha"][:, 0], activation=res["a"], excitation=res["u"])
    assert traj["grf_vertical_bw"][0] == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.isfinite(traj["tibiofemoral_force_per_knee_N"]))


@pytest.mark.long
def test_sensitivity_shooting_converges_and_agrees_with_collocation(problem):
    """The default problem (11 excitation nodes) by shooting with exact sensitivities
    converges: IPOPT success, terminal constraints within TERMINAL_TOLERANCE on the returned
    trajectory, the path constraints held at every sample (the centre of pressure within the
    foot, a compressive contact), and the objective agrees with collocation under the same
    control parameterization (solver.excitation_nodes = 11, 50 trapezoidal intervals): at most
    2 % above it, at most 4 % below.  Measured with the Rajagopal 2016 / Uhlrich 2022 muscles:
    shooting 0.157846 (94 IPOPT iterations), collocation 0.16278, shooting 3.0 % lower.  Without
    its path constraints (before they were imposed) the shooting gave 0.157778 in 93 iterations
    with the centre of pressure up to 7.0 mm behind the heel over t = 0.94-1 s; holding it at
    the heel costs 0.04 %, so the gap is not the centre of pressure.  It is not a
    discretization error of either: collocation gives 0.16262 at 100 intervals and 0.16268 by
    Hermite-Simpson at 50, and the Radau segments' cost agrees with CVODES's to 2e-6.  It is the
    end conditions: collocation fixes x_k' = 0 and every acceleration at t_f, the shooting has
    the paper's eqs 31-32 (plus zero terminal angular velocities) and ends with hip and knee
    accelerations of 1.5 and 0.3 rad/s^2.  So shooting may lie below collocation; much above it
    would be a worse local minimum.  (Collocation is not convex either: warm-started from the
    shooting trajectory it converged to 0.1731, without the centre-of-pressure constraint to
    0.1642.)  summary.json reports the shooting mesh."""
    from kneeforce.ocp.collocation import Collocation
    from kneeforce.run.solve import solve

    # a long test (pyproject: not in the default run): since the sensitivity NLP holds the path
    # constraints at every Radau stage point (180 rows), one IPOPT iteration costs about twice
    # what it did without them (measured side by side: 3.6 s against 1.7 s on 2 cores), and on the
    # quiet-standing end posture IPOPT's L-BFGS needs more than 100 iterations: 6-10 minutes
    sol = solve(problem.with_solver(method="shooting"), static_along=False)   # raises if not converged
    st = sol.stats
    assert st["success"] and st["nlp_success"] and st["shooting_gradient"] == "sensitivity"
    assert st["constraint_violation"] <= TERMINAL_TOLERANCE
    assert st["nlp_constraint_violation"] <= TERMINAL_TOLERANCE
    raw = sol.raw
    tc = np.array(list(st["terminal_constraints"].values()))
    assert np.max(np.abs(tc)) <= st["constraint_violation"]
    # the path constraints at every sample: a compressive contact, the centre of pressure within the foot
    assert st["path_constraints"] == ["foot_flat", "compressive_contact", "cop_within_foot"]
    assert st["min_path_constraint"] >= -TERMINAL_TOLERANCE
    body = problem.body
    cop = raw["S"][:, 0] / sol.optimal["grf_vertical_N"]
    assert np.all(cop >= body.heel_x - 1e-6) and np.all(cop <= 1e-9)
    assert np.min(sol.optimal["tibiofemoral_force_per_knee_N"]) >= -1e-3
    assert raw.t[-1] == pytest.approx(problem.task.duration) and np.all(np.diff(raw.t) > 0)
    summary = sol.summary
    assert summary["converged"] is True and summary["method"] == "shooting"
    assert summary["transcription"] == "shooting"
    assert summary["shooting_nodes"] == 11 and summary["intervals"] == 10
    assert summary["shooting_gradient"] == "sensitivity"

    col = Collocation(problem.with_solver(excitation_nodes=11)).solve()
    assert col.stats["success"]
    J_col = sum(col.stats["objective_terms"].values())
    J_sh = st["objective"]
    assert -0.04 <= J_sh / J_col - 1.0 <= 0.02, (J_sh, J_col)
