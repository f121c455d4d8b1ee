"""The excitation-rate regularization of the collocation (objective.excitation_rate_regularization):
its quadratic form is the mesh estimate of the integral of sum_i (du_i/dt)^2 dt, it removes the
node-to-node alternation of the excitations that the trapezoidal activation defects leave
free with an excitation at every mesh point (solver.controls = "mesh-points", the transcription
before issue #23; the default's piecewise-constant excitations: tests/test_controls.py), and it
leaves the paper's stress integral essentially where it was."""
from __future__ import annotations

import numpy as np
import pytest

from kneeforce.ocp.collocation import Collocation
from kneeforce.problem.study import problem_from_mapping


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite-simpson"])
def test_quadratic_form_is_the_rate_integral(transcription):
    c = Collocation(problem_from_mapping({"solver": {"intervals": 6, "transcription": transcription}}))
    t = c.times()
    nv = c.nx + c.ny
    n_w = nv * len(t)
    Q = c.excitation_rate_matrix(n_w)
    rs = np.random.RandomState(2)
    w = rs.randn(n_w)
    W = w.reshape(len(t), nv)
    u = W[:, c.nx:][:, c.formulation.y_layout["u"]] * np.asarray(c.formulation.y_layout.scale)[c.formulation.y_layout["u"]]
    direct = float(np.sum(np.diff(u, axis=0) ** 2 / np.diff(t)[:, None]))
    assert 0.5 * w @ (Q @ w) == pytest.approx(direct, rel=1e-12)
    assert abs(Q - Q.T).max() == 0.0
    ones = np.zeros(n_w)                 # a constant excitation costs nothing
    ones.reshape(len(t), nv)[:, c.nx:][:, c.formulation.y_layout["u"]] = 0.4
    assert abs(ones @ (Q @ ones)) < 1e-12


def alternation(u):
    """RMS of the second difference of u over the mesh (the node-to-node mode)."""
    return float(np.sqrt(np.mean((u[2:] - 2 * u[1:-1] + u[:-2]) ** 2)))


@pytest.fixture(scope="module")
def pair():
    out = {}
    for eps in (0.0, 1e-6):
        pb = problem_from_mapping({"solver": {"intervals": 100, "controls": "mesh-points"},
                                   "objective": {"excitation_rate_regularization": eps}})
        out[eps] = Collocation(pb).solve()
    return out


def test_rate_term_removes_the_alternation_and_keeps_the_stress_integral(pair):
    off, on = pair[0.0], pair[1e-6]
    assert off.stats["success"] and on.stats["success"]
    assert alternation(on["u"]) < 0.7 * alternation(off["u"])
    s_off, s_on = (r.stats["objective_terms"]["muscle_stress_squared"] for r in (off, on))
    assert abs(s_on / s_off - 1) < 2e-3
    # the peak musculotendon forces (the loads' source) move by less than 1 %
    assert np.max(np.abs(on["f"].max(axis=0) - off["f"].max(axis=0))) < 1e-2 * np.max(off["f"])
    # (it also took IPOPT fewer iterations with 10/50 ms activation, 31 against 40; with the
    # lineage's 20/200 ms and these controls it takes more, 270 against 90: not asserted)
