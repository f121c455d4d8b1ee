"""Collocation's piecewise-constant excitations (solver.controls, issue #23): one excitation per
mesh interval, held over it, the activations integrated exactly over it by eq 21.  Checked:
the exact step against numerical integration of eq 21, the solution's activations against a
forward simulation of its own excitations, and the mesh convergence of the excitations
(50 against 100 intervals) without node-to-node alternation."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from kneeforce.config.parameters import ParameterError
from kneeforce.model import musculotendon as mt
from kneeforce.ocp.collocation import Collocation
from kneeforce.problem.study import problem_from_mapping

ACT = mt.ActivationParameters(0.020, 0.200, 0.01)


@pytest.mark.parametrize("u, a0", [(0.0, 0.7), (1.0, 0.05), (0.4, 0.3), (0.9, 0.95), (0.3, 0.3)])
def test_exact_step_is_the_solution_of_eq_21(u, a0):
    ref = solve_ivp(lambda t, a: [float(mt.activation_derivative(ACT, u, a[0]))], (0.0, 0.03), [a0],
                    rtol=1e-12, atol=1e-14, dense_output=True)
    for dt in (0.001, 0.01, 0.03):
        assert mt.activation_after(ACT, u, a0, dt) == pytest.approx(float(ref.sol(dt)[0]), abs=1e-10)
    # its rate at dt = 0 is eq 21's, and a long hold ends at the steady activation
    h = 1e-7
    rate = (mt.activation_after(ACT, u, a0, h) - a0) / h
    assert rate == pytest.approx(float(mt.activation_derivative(ACT, u, a0)), rel=1e-5, abs=1e-5)
    assert mt.activation_after(ACT, u, a0, 50.0) == pytest.approx(float(mt.steady_state_activation(ACT, u)), abs=1e-12)


@pytest.fixture(scope="module")
def meshes():
    return {N: Collocation(problem_from_mapping({"solver": {"intervals": N}})).solve() for N in (50, 100)}


def test_activations_are_eq_21_driven_by_the_held_excitations(meshes):
    """A forward simulation of eq 21 with the solution's excitations, each held over its
    interval, gives back the solution's activations at every mesh point."""
    res = meshes[50]
    assert res.stats["success"] and res.stats["controls"] == "piecewise-constant"
    act = problem_from_mapping({}).body.activation
    t, u, a = res.t, res["u"], res["a"]
    for j in range(u.shape[1]):
        a_sim = [a[0, j]]
        for k in range(len(t) - 1):
            s = solve_ivp(lambda _t, x: [float(mt.activation_derivative(act, u[k, j], x[0]))],
                          (t[k], t[k + 1]), [a_sim[-1]], rtol=1e-11, atol=1e-13)
            a_sim.append(s.y[0, -1])
        assert np.max(np.abs(np.array(a_sim) - a[:, j])) < 1e-6


def reversal_runs(u, thr=1e-3):
    """Per muscle, the [start, end) interval ranges where the excitation reverses direction on
    more than two consecutive intervals (changes below ``thr`` are no direction)."""
    du = np.diff(u, axis=0)
    d = np.where(np.abs(du) < thr, 0.0, np.sign(du))
    flips = d[1:] * d[:-1] < 0                 # a reversal between interval k and k + 1
    out = []
    for j in range(u.shape[1]):
        runs, k = [], 0
        while k < len(flips):
            if flips[k, j]:
                e = k
                while e < len(flips) and flips[e, j]:
                    e += 1
                if e - k > 2:
                    runs.append((k, e + 2))
                k = e
            else:
                k += 1
        out.append(runs)
    return out


def test_excitations_converge_with_the_mesh_and_do_not_alternate(meshes):
    """Issue #23 item 2: the excitations at 50 and 100 intervals, compared on the 50-interval
    grid (the 100-interval excitations averaged over each 50-interval interval), differ by at
    most 0.05 RMS per muscle; no excitation reverses direction on more than two consecutive
    intervals except where the 100-interval solution does too."""
    u50, u100 = meshes[50]["u"][:-1], meshes[100]["u"][:-1]        # one per interval
    t50, t100 = meshes[50].t, meshes[100].t
    u100_on_50 = 0.5 * (u100[0::2] + u100[1::2])
    rms = np.sqrt(np.mean((u50 - u100_on_50) ** 2, axis=0))
    assert np.all(rms <= 0.05), rms
    fine = reversal_runs(u100)
    for j, runs in enumerate(reversal_runs(u50)):
        for a, b in runs:
            lo, hi = t50[a], t50[b]
            assert any(t100[c] < hi and t100[d] > lo for c, d in fine[j]), (j, lo, hi)


def test_mesh_points_controls_keep_the_collocated_activations():
    """solver.controls = "mesh-points" is the transcription before issue #23: the activations'
    trapezoidal defects hold at every interval, which the piecewise form replaces."""
    res = Collocation(problem_from_mapping({"solver": {"intervals": 12, "controls": "mesh-points"}})).solve()
    assert res.stats["success"] and res.stats["controls"] == "mesh-points"
    act = problem_from_mapping({}).body.activation
    adot = np.array([[float(mt.activation_derivative(act, res["u"][k, j], res["a"][k, j]))
                      for j in range(res["u"].shape[1])] for k in range(len(res.t))])
    h = np.diff(res.t)[:, None]
    assert np.max(np.abs(np.diff(res["a"], axis=0) - h / 2 * (adot[1:] + adot[:-1]))) < 1e-6


def test_unknown_controls_are_refused_naming_the_field():
    with pytest.raises(ParameterError, match=r"solver\.controls.*piecewise-constant.*mesh-points"):
        problem_from_mapping({"solver": {"controls": "nodes"}})


def test_hermite_simpson_holds_each_excitation_over_a_half_interval():
    res = Collocation(problem_from_mapping({"solver": {"intervals": 8, "transcription": "hermite-simpson"}})).solve()
    assert res.stats["success"]
    act = problem_from_mapping({}).body.activation
    t, u, a = res.t, res["u"], res["a"]
    for p in range(len(t) - 1):                 # node to midpoint, midpoint to node: exact
        assert np.max(np.abs(a[p + 1] - mt.activation_after(act, u[p], a[p], t[p + 1] - t[p]))) < 1e-6


def test_a_mesh_too_coarse_for_held_excitations_is_named_in_the_refusal(tmp_path, capsys):
    """At 4 intervals each excitation is held for 0.25 s, longer than the 0.2 s relaxation: IPOPT
    finds the default infeasible, and the failure's message (then IPOPT's diagnostics) names the
    mesh beside the muscles."""
    from kneeforce.cli.main import main
    code = main(["run", "--intervals", "4", "--out", str(tmp_path / "out"), "--no-figures", "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and "Infeasible_Problem_Detected" in err[0]
    assert "held for 0.25 s" in err[0] and "solver.intervals" in err[0]
    assert not (tmp_path / "out").exists()
