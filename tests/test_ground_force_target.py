"""Squat-to-stand with a measured ground force to match (``[task.ground_force_target]``, issue #23):
the packaged targets read back in their documented units, the rise solves on a small mesh and
follows the target closer than the default rise does, its end conditions are the default's
(the squat at rest at t = 0, standing at rest at t_f), ``kneeforce run`` solves it, and a bad
target is refused in one line (exit 2, nothing written)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from kneeforce.cli.main import main
from kneeforce.ocp.tasks import task_for
from kneeforce.problem.definition import posture_z
from kneeforce.problem.study import problem_from_mapping, problem_from_study
from kneeforce.problem.target import packaged_targets, read_target
from kneeforce.run.solve import solve

INTERVALS = 14
TARGET = "squat_rise_subject6"


def study(**target):
    return {"solver": {"intervals": INTERVALS}, "task": {"ground_force_target": {"file": TARGET, **target}}}


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping(study())


@pytest.fixture(scope="module")
def solution(problem):
    return solve(problem)


@pytest.fixture(scope="module")
def default_solution():
    return solve(problem_from_mapping({"solver": {"intervals": INTERVALS}}))


def rms_to_target(sol, body_weight):
    t = sol.optimal.time
    g = np.asarray(sol.optimal["grf_vertical_N"]) / body_weight
    return float(np.sqrt(np.mean((g - read_target(TARGET).on(t, t[-1], 1.0)) ** 2)))


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ----------------------------------------------------------------------------- the data files
@pytest.mark.parametrize("name, rise_s, bottom_knee", [("squat_rise_subject6", 0.98, 104.6),
                                                       ("squat_rise_subject2", 0.61, 82.4)])
def test_packaged_targets_read_back_in_body_weights_over_one_second(name, rise_s, bottom_knee):
    assert name in packaged_targets()
    d = read_target(name)
    assert d.time[0] == 0.0 and d.time[-1] == pytest.approx(1.0) and len(d.time) == 101   # time-normalized
    g = d.grf_vertical_bw
    # a rise from rest at the bottom to rest standing: the mean force is body weight (impulse), and
    # it is a force of the order of body weight (a person, not newtons)
    assert np.mean(g) == pytest.approx(1.0, abs=0.02)
    assert 1.1 < g.max() < 1.7 and 0.5 < g.min() < 0.9
    assert g[0] == g.max() or np.argmax(g) <= 5             # the peak at the bottom's turnaround
    h = d.header
    assert "CC BY 4.0" in h["licence"] and "squats1" in h["source"]
    assert f"{rise_s:.2f} s" in h["window"] and f"{bottom_knee:.1f} deg" in h["window"]
    assert "body weights" in h["columns"] and "time-normalized" in h["processing"]


# ----------------------------------------------------------------------------- the solved rise
def test_the_target_selects_its_task_and_tracks_the_ground_force_only(problem):
    task = task_for(problem)
    assert task.name == "squat-to-stand with a ground-force target"
    (term,) = task.goals()
    assert term.kind == "tracking" and term.coordinates == () and term.grf and term.weight == 100.0


def test_the_rise_follows_the_target_closer_than_the_default(problem, solution, default_solution):
    bw = problem.body.body_weight
    target, default = rms_to_target(solution, bw), rms_to_target(default_solution, bw)
    assert target < 0.5 * default, (target, default)
    assert solution.summary["tracking_rms_error_grf_vertical_bw"] == pytest.approx(target, rel=1e-9)
    # the default launches; the rise with the target stays near the measured peak (1.27 BW)
    assert default_solution.summary["peak_vertical_grf_bw"] > 1.5
    assert solution.summary["peak_vertical_grf_bw"] < 1.4
    assert solution.summary["objective_term_tracking"] > 0
    assert solution.summary["ground_force_target_file"].endswith(f"{TARGET}.sto")


def test_its_end_conditions_are_the_squat_and_standing_at_rest(problem, solution):
    raw, coords = solution.raw, problem.body.coordinates
    z0 = np.asarray(posture_z(coords, problem.task.initial))
    zf = np.asarray(posture_z(coords, problem.task.final))
    given = [coords.index(n) for n in coords.given]
    assert np.allclose(raw["z"][0, given], z0[given], atol=1e-6)
    assert np.allclose(raw["z"][-1, given], zf[given], atol=1e-6)
    assert np.allclose(raw["zd"][0], 0, atol=1e-6) and np.allclose(raw["zd"][-1], 0, atol=1e-6)
    assert np.allclose(raw["zdd"][-1], 0, atol=1e-5)
    g = np.asarray(solution.optimal["grf_vertical_N"]) / problem.body.body_weight
    assert g[0] == pytest.approx(1.0, abs=1e-3) and g[-1] == pytest.approx(1.0, abs=1e-3)   # eq 32 at both ends


def test_kneeforce_run_solves_a_study_with_a_target_beside_it(tmp_path):
    (tmp_path / "rise_grf.sto").write_text(read_target(TARGET).path.read_text())
    s = tmp_path / "rise.toml"
    s.write_text('[task]\nground_force_target = { file = "rise_grf.sto", weight = 50 }\n[solver]\nintervals = 10\n')
    p = problem_from_study(s)
    assert p.task.ground_force_target.file == str(tmp_path / "rise_grf.sto")
    out = tmp_path / "out"
    assert main(["run", str(s), "--out", str(out), "--no-figures", "-q"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ground_force_target_weight"] == 50
    assert 0 < summary["tracking_rms_error_grf_vertical_bw"] < 0.15
    # the target's values are part of the configuration's hash, not where its file is
    other = problem_from_mapping(study(weight=50.0)).with_solver(intervals=10)
    assert other.config_hash() == p.config_hash()
    assert problem_from_mapping(study(weight=51.0)).with_solver(intervals=10).config_hash() != p.config_hash()


# ----------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("target, shown", [
    ('{ file = "missing.sto" }', "task.ground_force_target.file: "),
    ('{ file = "no_such_target" }', "task.ground_force_target.file: "),
    ('{ file = "bad.sto" }', "no column 'grf_vertical_bw'"),
    ('{ file = "squat_rise_subject6", weight = 0 }', "task.ground_force_target.weight: must be > 0"),
    ('{ file = "squat_rise_subject6", weight = -3 }', "task.ground_force_target.weight: must be > 0"),
    ('{ weight = 5 }', "task.ground_force_target.file: missing"),
    ('{ file = "squat_rise_subject6", gain = 5 }', "task.ground_force_target.gain"),
])
def test_a_bad_target_is_refused_in_one_line(tmp_path, capsys, target, shown):
    text = read_target(TARGET).path.read_text()
    (tmp_path / "bad.sto").write_text(text.replace("\tgrf_vertical_bw\n", "\tgrf_vertical_N\n"))
    s = tmp_path / "s.toml"
    s.write_text(f"[task]\nground_force_target = {target}\n")
    out = tmp_path / "out"
    assert main(["run", str(s), "--out", str(out), "-q"]) == 2
    line = one_line(capsys)
    assert shown in line, line
    assert not out.exists()


def test_a_target_with_a_chair_is_refused(tmp_path, capsys):
    s = tmp_path / "s.toml"
    s.write_text('[task.chair]\nheight = 0.47\n[task.ground_force_target]\nfile = "squat_rise_subject6"\n')
    assert main(["run", str(s), "--out", str(tmp_path / "out"), "-q"]) == 2
    assert "task.ground_force_target: not with [task.chair]" in one_line(capsys)
