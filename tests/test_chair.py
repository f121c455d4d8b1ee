"""Rising from a chair (scenario chair-rise): the seat law, the seated start, the solved rise and
its physics (equilibrium at both ends, the seat never pulls and lets go at seat-off), the
outputs (seat_force_N, seat_off_time_s) and the refusal of a bad task.chair.height."""
from __future__ import annotations

import csv
import hashlib
import json

import numpy as np
import pytest

from kneeforce.cli.main import main
from kneeforce.config.schema import to_plain
from kneeforce.model.body import Body
from kneeforce.model.seat import softplus
from kneeforce.ocp.formulation import Formulation
from kneeforce.ocp.tasks import task_for
from kneeforce.problem.study import problem_from_mapping, read_study, scenario_names
from kneeforce.results.outputs import declared_outputs, output_of_column
from kneeforce.results.summary import seat_off_time
from kneeforce.run.readings import static_at_task_postures
from kneeforce.run.solve import solve

INTERVALS = 16


def chair_study(**task):
    data = read_study("chair-rise")
    data.setdefault("solver", {})["intervals"] = INTERVALS
    data["task"] = {**data["task"], **task}
    return data


@pytest.fixture(scope="module")
def problem():
    return problem_from_mapping(chair_study())


@pytest.fixture(scope="module")
def solution(problem):
    return solve(problem)


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ----------------------------------------------------------------------------- the seat law
def test_seat_force_law_is_smooth_unilateral_and_never_pulls(problem):
    seat = problem.body.seat
    p = np.r_[-1.0, -0.1, np.linspace(-0.02, 0.05, 701), 0.5, 1.0]
    F = np.array([float(seat.force(v)) for v in p])
    assert np.all(np.isfinite(F)) and np.all(F >= 0)
    assert np.all(np.diff(F) >= 0)                                   # monotonic in the penetration
    assert F[p <= -0.01].max() < 0.01                                # off the seat: nothing
    deep = p > 15 * seat.smoothing                                   # in contact: the linear spring
    assert np.allclose(F[deep], seat.stiffness * p[deep], rtol=1e-6)
    assert float(softplus(800.0)) == 800.0 and float(softplus(-800.0)) == 0.0   # no overflow
    # the damping never makes it pull: thighs leaving the seat fast, or arriving fast
    for rate in (-50.0, -1.0, -1 / seat.damping, 0.0, 1.0, 50.0):
        Fr = np.array([float(seat.force(v, rate)) for v in p])
        assert np.all(np.isfinite(Fr)) and np.all(Fr >= 0), rate
    # about the seated equilibrium the damping is the sourced fit's: 2 zeta omega m_s
    p0 = 0.00994
    c = float(seat.force(p0, 1e-6) - seat.force(p0, -1e-6)) / 2e-6
    omega = seat.stiffness / seat.sprung_mass
    assert c == pytest.approx(2 * 0.475 * np.sqrt(omega) * seat.sprung_mass, rel=2e-3)


def test_seat_stiffness_is_the_sourced_natural_frequency(problem):
    body, chair = problem.body, problem.task.chair
    sk = body.skeleton
    m = sk.mass["thigh"] + sk.mass["hat"]
    assert body.seat.stiffness == pytest.approx((2 * np.pi * chair.natural_frequency) ** 2 * m, rel=1e-12)
    # static deflection under the thighs and HAT: g / omega^2, about 1 cm at 5 Hz
    assert m * body.params.body.gravity / body.seat.stiffness == pytest.approx(0.00994, abs=1e-4)


def test_the_paper_body_has_no_seat_columns():
    names = [c for o in declared_outputs(Body()) for c in o.column_names()]
    assert "seat_force_N" not in names


# ----------------------------------------------------------------------------- the seated start
def test_seated_start_is_a_static_equilibrium_on_the_seat(problem):
    fm = Formulation(problem)
    r = task_for(problem).initial_rest(fm)
    body = problem.body
    zero = np.zeros(len(r.z))
    F_seat = float(body.functions["seat"](r.z, zero)[0])
    F_V = float(body.functions["grf"](r.z, zero, zero, r.S)[1])
    assert F_seat + F_V == pytest.approx(body.body_weight, rel=1e-9)
    assert 0.3 * body.body_weight < F_seat < body.body_weight    # the seat carries part of the weight
    assert F_V > 0.05 * body.body_weight                         # the feet carry the rest
    # the thighs press into the seat by millimetres: the seated knee flexion was found
    pen = body.seat.height - float(body.functions["seat"](r.z, zero)[1])
    assert 0.0 < pen < 0.02
    assert abs(np.degrees(r.z[4]) - 100.0) > 0.1                 # not the given start of the search


def test_static_at_the_task_postures_sits_on_the_seat(problem):
    """kneeforce static STUDY: the initial posture of a chair task is the seated one."""
    traj = static_at_task_postures(problem)
    bw = problem.body.person_weight
    assert traj["seat_force_N"][0] > 0.3 * bw and traj["seat_force_N"][1] < 1e-6
    assert np.allclose(traj["grf_vertical_N"] + traj["seat_force_N"], bw, rtol=1e-6)


# ----------------------------------------------------------------------------- the solved rise
def test_chair_rise_converges(solution):
    s = solution.summary
    assert s["converged"] and s["constraint_violation"] < 1e-5


def test_equilibrium_at_both_ends(solution):
    oc, s = solution.optimal, solution.summary
    bw = s["body_weight_N"]
    assert oc["grf_vertical_N"][0] + oc["seat_force_N"][0] == pytest.approx(bw, rel=1e-6)
    assert 0.05 * bw < oc["seat_force_N"][0] < bw
    assert oc["grf_vertical_N"][-1] == pytest.approx(bw, rel=1e-6)
    assert oc["seat_force_N"][-1] < 1e-6
    assert s["final_vertical_grf_bw"] == pytest.approx(1.0, abs=1e-6)
    assert s["initial_seat_force_bw"] + s["initial_vertical_grf_bw"] == pytest.approx(1.0, abs=1e-6)


def test_seat_never_pulls_and_lets_go_at_seat_off(solution, problem):
    oc, s = solution.optimal, solution.summary
    t, F = oc.time, oc["seat_force_N"]
    threshold = problem.task.chair.seat_off_threshold
    t_off = s["seat_off_time_s"]
    assert np.all(F >= 0)
    assert 0.0 < t_off < problem.task.duration
    assert np.all(F[t > t_off] < threshold)                    # zero after seat-off
    assert F[t > t_off + 0.2].max(initial=0.0) < 1e-3
    assert np.any(F[t <= t_off] >= threshold)
    assert t_off == pytest.approx(seat_off_time(t, F, threshold), abs=1e-12)   # from the column
    # the thighs have risen off the seat after seat-off
    assert np.all(oc["seat_penetration_m"][t > t_off] < 0)


def test_seat_off_time_by_hand():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    assert seat_off_time(t, [500.0, 3.0, 0.0, 0.0], 1.0) == pytest.approx(0.1 + 0.1 * 2 / 3)
    assert seat_off_time(t, [500.0, 400.0, 300.0, 200.0], 1.0) is None
    assert seat_off_time(t, [0.0, 0.0, 0.0, 0.0], 1.0) == 0.0


def test_tibiofemoral_force_split_includes_the_seat(solution):
    oc = solution.optimal
    parts = sum(oc[f"tibiofemoral_{p}_lumped_N"] for p in ("gravity_inertia", "ligament", "muscle", "seat"))
    assert np.allclose(parts, oc["tibiofemoral_force_lumped_N"], rtol=1e-9, atol=1e-6)
    assert oc["tibiofemoral_seat_lumped_N"][0] < 0                # the seat unloads the knee while seated


def test_static_optimization_along_the_rise_sees_the_seat(solution):
    """Static optimization finds x_k anew, so the seat force (a function of the posture) is the
    optimal control's to within the knee's small translation; the start is at rest."""
    st, oc = solution.static, solution.optimal
    assert "seat_force_N" in st.columns
    assert st["seat_force_N"][0] == pytest.approx(oc["seat_force_N"][0], rel=1e-3)
    bw = solution.summary["body_weight_N"]
    assert st["grf_vertical_N"][0] + st["seat_force_N"][0] == pytest.approx(bw, rel=1e-6)


def test_seat_force_is_written_to_the_trajectory_csv(solution, problem, tmp_path):
    solution.optimal.save(tmp_path, "optimal_control")
    with open(tmp_path / "optimal_control.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    i = rows[0].index("seat_force_N")
    col = np.array([float(r[i]) for r in rows[1:]])
    assert np.allclose(col, solution.optimal["seat_force_N"])
    assert output_of_column(declared_outputs(problem.body))["seat_force_N"].name == "seat_force"


# ----------------------------------------------------------------------------- study files and the CLI
def test_chair_rise_is_a_packaged_scenario(capsys):
    assert "chair-rise" in scenario_names()
    assert main(["scenarios"]) == 0
    assert "chair-rise" in capsys.readouterr().out


@pytest.mark.parametrize("height, shown", [("2.0", "<= 0.65 m"), ("-1", ">= 0.3 m"), ('"high"', "number"),
                                           ("0.31", "for this model")])
def test_bad_chair_height_is_refused_in_one_line(height, shown, tmp_path, capsys):
    study = tmp_path / "chair.toml"
    study.write_text(f'[task.chair]\nheight = {height}\n[task.initial]\nankle_dorsiflexion = {{ value = 20, unit = "deg" }}\n')
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "-q"]) == 2
    line = one_line(capsys)
    assert "task.chair.height" in line and shown in line, line
    assert not out.exists()


def test_chair_parameters_are_validated():
    with pytest.raises(ValueError, match="task.chair.natural_frequency"):
        problem_from_mapping({"task": {"chair": {"height": 0.45, "natural_frequency": -1}}})
    with pytest.raises(ValueError, match="task.chair.colour: unknown key"):
        problem_from_mapping({"task": {"chair": {"height": 0.45, "colour": 1}}})


def test_no_chair_keeps_the_configuration_hash():
    """A task without a chair hashes as before chairs existed (no "chair" key; nor an unset
    ground-force target or mesh refinement, nor the default tracking weight, nor the paper's knee kind and the pin it does not use, nor an
    unset subject and segment COM offsets, which config_hash leaves out the same way)."""
    a = problem_from_mapping({})
    assert a.task.chair is None and a.body.seat is None
    settings, model = to_plain(a.settings), to_plain(a.model)
    del settings["task"]["chair"], settings["task"]["ground_force_target"]
    del settings["solver"]["mesh_refinement"]
    del settings["objective"]["tracking_weight"]
    del model["knee"]["kind"], model["knee"]["hinge"], model["body"]["subject"]
    for seg in model["body"]["segments"].values():
        del seg["com_offset"]
    blob = json.dumps({"model": model, "settings": settings}, sort_keys=True, default=float).encode()
    assert a.config_hash() == hashlib.sha256(blob).hexdigest()
    assert problem_from_mapping(chair_study()).config_hash() != a.config_hash()
