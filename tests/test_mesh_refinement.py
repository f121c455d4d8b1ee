"""Mesh refinement with error control (solver.mesh_refinement, kneeforce.ocp.mesh): collocation on
a given non-uniform mesh, the local error estimate against a known integrand, the refinement
through ``kneeforce run`` and its summary, and the refusals of bad settings."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest
from folder_checks import one_line

from kneeforce.cli.main import main
from kneeforce.model import musculotendon as mt
from kneeforce.ocp.collocation import Collocation
from kneeforce.ocp.mesh import interval_errors, split_mesh, state_derivatives
from kneeforce.ocp.result import OcpResult
from kneeforce.problem.study import problem_from_mapping
from kneeforce.run.solve import solve

MOTION = Path(__file__).parent / "data" / "opensim" / "squat_to_stand_gait2392.mot"


def graded(n: int, T: float = 1.0) -> np.ndarray:
    """n intervals, short at the start (the launch) and growing towards t_f."""
    return T * (np.linspace(0.0, 1.0, n + 1) ** 1.5)


@pytest.mark.parametrize("transcription", ["trapezoidal", "hermite-simpson"])
def test_a_non_uniform_mesh_solves_with_its_defects_met(transcription):
    """On a given non-uniform mesh the solution meets the transcription's defects interval by
    interval with that interval's own length, and the mesh points are the boundaries (with
    Hermite-Simpson's midpoints halfway)."""
    p = problem_from_mapping({"solver": {"intervals": 8, "transcription": transcription}})
    mesh = graded(8)
    col = Collocation(p, mesh=mesh)
    r = col.solve()
    assert r.stats["success"] and r.stats["intervals"] == 8 and r.stats["constraint_violation"] < 1e-6
    h = np.diff(mesh)
    x, F = r.x, state_derivatives(col, r)
    if transcription == "trapezoidal":
        assert np.array_equal(r.t, mesh)
        d = x[1:] - x[:-1] - 0.5 * h[:, None] * (F[1:] + F[:-1])
    else:
        assert np.array_equal(r.t[0::2], mesh) and np.allclose(r.t[1::2], mesh[:-1] + h / 2, rtol=0, atol=1e-15)
        d = x[2::2] - x[:-2:2] - h[:, None] / 6 * (F[:-2:2] + 4 * F[1::2] + F[2::2])
    # the collocated states: all but the activations, which the default piecewise-constant
    # excitations integrate exactly over each (half) interval with its own length
    xl = col.formulation.x_layout
    rows = np.setdiff1d(np.arange(xl.size), np.arange(xl.size)[xl["a"]])
    scale = np.asarray(xl.scale)[rows]
    assert np.max(np.abs(d[:, rows]) / scale) < 1e-6
    act = p.body.activation
    a, u, t = r["a"], r["u"], r.t
    assert max(np.max(np.abs(a[k + 1] - mt.activation_after(act, u[k], a[k], t[k + 1] - t[k])))
               for k in range(len(t) - 1)) < 1e-6
    # the uniform defects on this mesh are not met: the per-interval h is what holds them
    d_uniform = x[1:] - x[:-1] - 0.5 / 8 * (F[1:] + F[:-1]) if transcription == "trapezoidal" else \
        x[2::2] - x[:-2:2] - 1.0 / 8 / 6 * (F[:-2:2] + 4 * F[1::2] + F[2::2])
    assert np.max(np.abs(d_uniform[:, rows]) / scale) > 1e-2


def test_the_uniform_mesh_given_explicitly_is_the_default():
    p = problem_from_mapping({"solver": {"intervals": 10}})
    a = Collocation(p).solve()
    b = Collocation(p, mesh=np.linspace(0.0, p.task.duration, 11)).solve()
    assert a.stats["success"] and b.stats["iterations"] == a.stats["iterations"]
    assert np.max(np.abs(a.w - b.w)) < 1e-12 and abs(a.objective - b.objective) < 1e-12


def known_solution(col, t, omega):
    """A result on the points t whose state derivatives are omega cos(omega t) for every
    coordinate and 0 for the other states (velocities constant, u = a)."""
    fm = col.formulation
    X, Y = np.zeros((len(t), fm.x_layout.size)), np.zeros((len(t), fm.y_layout.size))
    X[:, fm.x_layout["zd"]] = omega * np.cos(omega * t)[:, None]
    X[:, fm.x_layout["a"]] = Y[:, fm.y_layout["u"]] = 0.3
    return OcpResult(t, X, Y, 0.0, {}, None, fm.x_layout, fm.y_layout)


@pytest.mark.parametrize("transcription, order", [("trapezoidal", 3), ("hermite-simpson", 5)])
def test_the_error_estimate_is_the_rules_local_error(transcription, order):
    """For z' = omega cos(omega t) the estimate is the rule's true error of the integral over
    each interval (relative to z's scale), and it falls by 2^order where an interval is halved."""
    p = problem_from_mapping({"solver": {"intervals": 20, "transcription": transcription}})
    mesh = np.linspace(0.0, 1.0, 21)
    omega = 2 * np.pi
    col = Collocation(p, mesh=mesh)
    t = col.times()
    e = interval_errors(col, known_solution(col, t, omega))
    a, b = mesh[:-1], mesh[1:]
    exact = np.sin(omega * b) - np.sin(omega * a)
    f = lambda s: omega * np.cos(omega * s)  # noqa: E731
    rule = (b - a) / 2 * (f(a) + f(b)) if order == 3 else (b - a) / 6 * (f(a) + 4 * f((a + b) / 2) + f(b))
    scale = np.min(np.asarray(col.formulation.x_layout.scale)[col.formulation.x_layout["z"]])
    true = np.abs(exact - rule) / scale
    big = true > 0.2 * true.max()
    assert np.all(np.abs(e[big] - true[big]) < 0.25 * true[big]), (e[big], true[big])
    # interval 7 halved: both halves' errors about 2^-order of the whole's
    fine = np.r_[mesh[:8], (mesh[7] + mesh[8]) / 2, mesh[8:]]
    col2 = Collocation(p, mesh=fine)
    e2 = interval_errors(col2, known_solution(col2, col2.times(), omega))
    ratio = e2[7:9] / e[7]
    assert np.all((ratio > 0.5 ** order / 2) & (ratio < 0.5 ** order * 2)), ratio
    assert np.allclose(np.delete(e2, [7, 8])[:6], e[:6], rtol=0.3)       # far from the split: as before


def test_split_mesh_splits_where_the_error_is_and_keeps_max_intervals():
    mesh = np.linspace(0.0, 1.0, 11)
    err = np.full(10, 1e-3)
    err[0], err[5] = 0.5, 0.2               # 50 and 20 x the tolerance: 4 (at most) and 3 parts
    new = split_mesh(mesh, err, 1e-2, 40, 3)
    assert new[0] == 0.0 and new[-1] == 1.0 and np.all(np.diff(new) > 0)
    assert len(new) - 1 == 10 + 3 + 2
    assert np.allclose(np.diff(new)[:4], 0.025) and np.allclose(np.diff(new)[8:11], 0.1 / 3)
    # no room for all of it: the largest error first
    new = split_mesh(mesh, err, 1e-2, 12, 3)
    assert len(new) - 1 == 12 and np.allclose(np.diff(new)[:3], 0.1 / 3)
    assert split_mesh(mesh, err, 1e-2, 10, 3) is None and split_mesh(mesh, err, 0.6, 40, 3) is None


def peak_tf(intervals: int) -> float:
    sol = solve(problem_from_mapping({"solver": {"intervals": intervals}}), static_along=False)
    return sol.summary["peak_tibiofemoral_force_bw"]


def test_run_refines_to_the_tolerance_and_reports_it(tmp_path):
    """From 10 intervals: every interval's estimated error ends below the tolerance (or the
    mesh at max_intervals), the mesh is finer where the launch is, summary.json says so, and
    the peak contact force is nearer a fine uniform mesh's (160 intervals) than that of the
    uniform mesh of max_intervals (40) is."""
    study = tmp_path / "refine.toml"
    study.write_text("[solver]\nintervals = 10\nmesh_refinement = { tolerance = 0.1, max_intervals = 40 }\n")
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--no-figures", "-q"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["converged"] and s["intervals"] == 10
    assert 10 < s["mesh_intervals"] <= 40 and s["mesh_refinements"] >= 1
    assert s["mesh_max_error"] <= 0.1 or s["mesh_intervals"] == 40
    with open(out / "optimal_control.csv") as fh:
        t = np.array([float(row["time_s"]) for row in csv.DictReader(fh)])
    h = np.diff(t)
    assert len(t) == s["mesh_intervals"] + 1 and h[0] < 0.5 * h.max()       # refined at the launch
    fine = peak_tf(160)
    assert abs(s["peak_tibiofemoral_force_bw"] - fine) < 0.5 * abs(peak_tf(40) - fine)


def test_tracking_refuses_refinement(tmp_path, capsys):
    """The measured motion is the reference at the uniform mesh's points: kneeforce track
    refuses solver.mesh_refinement in one line, before solving."""
    study = tmp_path / "refine.toml"
    study.write_text("[solver]\nmesh_refinement = { tolerance = 0.1 }\n")
    out = tmp_path / "out"
    assert main(["track", str(MOTION), str(study), "--intervals", "20", "--out", str(out), "-q"]) == 2
    assert one_line(capsys).startswith("kneeforce track: error: solver.mesh_refinement: not with a tracked motion")
    assert not out.exists()


@pytest.mark.parametrize("setting, shown", [
    ("mesh_refinement = { tolerance = 0 }", "solver.mesh_refinement.tolerance: must be > 0 and < 1, got 0"),
    ("mesh_refinement = { tolerance = 0.01, max_intervals = 8 }",
     "solver.mesh_refinement.max_intervals: must be >= intervals = 10"),
    ("mesh_refinement = { max_intervals = 50 }", "solver.mesh_refinement.tolerance: missing"),
    ('method = "shooting"\nmesh_refinement = { tolerance = 0.01 }', "solver.mesh_refinement: refines the collocation"),
])
def test_bad_settings_are_refused_in_one_line(setting, shown, tmp_path, capsys):
    study = tmp_path / "bad.toml"
    study.write_text(f"[solver]\nintervals = 10\n{setting}\n")
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "-q"]) == 2
    line = one_line(capsys)
    assert line.startswith(shown) or shown in line, line
    assert not out.exists()
