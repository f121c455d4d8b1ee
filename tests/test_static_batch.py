"""Static optimization of many frames in one batched NLP (issue #12: 101 frames at the cost
of one IPOPT run): the same minimizers as frame by frame, exact derivatives, and a frame
without a solution set aside and reported, never invented."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from kneeforce.model.skeleton import Z_NAMES
from kneeforce.ocp.static import StaticOptimizer
from kneeforce.problem.definition import posture_z
from kneeforce.problem.study import problem_from_mapping


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping({})


@pytest.fixture(scope="module")
def frames(problem):
    """Six postures between the initial squat and standing, held at rest, with a rough
    x_k guess (the batch is used when every frame has one)."""
    z0, z1 = (np.asarray(posture_z(p, 0.0), float) for p in (problem.task.initial, problem.task.final))
    s = np.linspace(0.0, 1.0, 6)[:, None]
    z = z0 + s * (z1 - z0)
    return np.linspace(0.0, 1.0, 6), z, np.zeros_like(z), np.full(6, problem.body.knee.x_k_ref)


def one_by_one(problem, t, z, zd, zdd, xk, tolerance):
    so = StaticOptimizer(problem, tolerance=tolerance)
    return [so.solve([t[k]], z[k:k + 1], zd[k:k + 1], zdd[k:k + 1], x_k_guess=xk[k:k + 1], skip_failed=True)
            for k in range(len(t))]


def test_batched_frames_are_the_frame_by_frame_minimizers(problem, frames):
    t, z, zero, xk = frames
    batch = StaticOptimizer(problem).solve(t, z, zero, zero, x_k_guess=xk)
    assert batch.stats["batched"] == len(t) and batch.stats["success"]
    tight = one_by_one(problem, t, z, zero, zero, xk, 1e-12)
    assert all(s.stats["batched"] == 0 for s in tight)       # a single frame is solved on its own
    F = np.vstack([s.F_mt for s in tight])
    np.testing.assert_allclose(batch.F_mt, F, rtol=1e-5, atol=1e-3)    # N
    x_k = np.array([s.z[0, Z_NAMES.index("x_k")] for s in tight])
    np.testing.assert_allclose(batch.z[:, Z_NAMES.index("x_k")], x_k, atol=1e-8)   # m


def test_a_frame_without_solution_is_set_aside_and_reported(problem, frames):
    """A posture with the centre of mass behind the heel has no static solution: the batch
    does not converge, that frame is solved alone (and fails), the others stay batched."""
    t, z, zero, xk = frames
    bad = np.array([0.0, 0.0, 0.0, 0.0, math.radians(90.0)])   # sitting back on the heels
    zb = z.copy()
    zb[2] = bad
    s = StaticOptimizer(problem).solve(t, zb, zero, zero, x_k_guess=xk, skip_failed=True)
    assert s.stats["failed_frames"] == [2] and not s.stats["success"]
    assert s.stats["batched"] == len(t) - 1
    assert np.all(np.isnan(s.F_mt[2])) and np.all(np.isfinite(np.delete(s.F_mt, 2, axis=0)))
    good = StaticOptimizer(problem).solve(t, z, zero, zero, x_k_guess=xk)
    np.testing.assert_allclose(np.delete(s.F_mt, 2, axis=0), np.delete(good.F_mt, 2, axis=0), rtol=1e-5, atol=1e-3)
    with pytest.raises(Exception, match="did not converge at frame 2"):
        StaticOptimizer(problem).solve(t, zb, zero, zero, x_k_guess=xk)


def test_batched_derivatives_are_casadis_own(problem):
    """The block-diagonal Jacobian and Hessian of the batch equal CasADi's differentiation
    of its f and g."""
    so = StaticOptimizer(problem)
    K = 3
    so.batch_solver(K)
    nlp, fun = so.batch_parts[K]
    rs = np.random.RandomState(5)
    w = np.tile(so.guess(1.2, so.body.knee.x_k_ref), K) + 0.01 * rs.randn(K * so.w_layout.size)
    p = rs.rand(K * so.p_layout.size) * 0.3
    lam_f, lam_g = 0.8, rs.randn(nlp["g"].numel())
    x, pp = nlp["x"], nlp["p"]
    J = ca.Function("J", [x, pp], [ca.jacobian(nlp["g"], x)])(w, p)
    np.testing.assert_allclose(np.array(ca.densify(fun["jac_g"](w, p)[1])), np.array(ca.densify(J)),
                               rtol=1e-12, atol=1e-12)
    lam = ca.MX.sym("lam", nlp["g"].numel())
    H = ca.Function("H", [x, pp, lam], [ca.triu(ca.hessian(lam_f * nlp["f"] + ca.dot(lam, nlp["g"]), x)[0])])
    np.testing.assert_allclose(np.array(ca.densify(fun["hess_lag"](w, p, lam_f, lam_g))),
                               np.array(ca.densify(H(w, p, lam_g))), rtol=1e-10, atol=1e-10)
    G = ca.Function("G", [x, pp], [ca.gradient(nlp["f"], x)])(w, p)
    np.testing.assert_allclose(np.array(fun["grad_f"](w, p)[1]), np.array(G), rtol=1e-12, atol=1e-12)
