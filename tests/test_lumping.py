"""Two-leg lumping is consistent: every element of the lumped knee stands for both knees.

The default model lumps two legs (segment masses, muscle strengths, ligament stiffnesses,
joint-limit moments).  The same person modelled as ONE leg carrying half the body (half of
every mass, inertia and muscle strength, one knee's ligaments and joint limits, legs = 1)
must give identical per-knee (per-leg) forces and identical motions."""
import numpy as np
import pytest

from kneeforce.config.parameters import model_data
from kneeforce.problem.study import problem_from_mapping
from kneeforce.run.readings import static_at_task_postures
from kneeforce.run.solve import solve


def one_leg_study(extra=None):
    """The study mapping of the one-leg formulation: half of every lumped mass and strength."""
    data = model_data()
    body = data["body"]
    segments = {s: {k: {"value": v["value"] / 2} for k, v in seg.items() if k in ("mass", "inertia")}
                for s, seg in body["segments"].items()}
    muscles = {m: {"F0": {"value": mu["F0"]["value"] / 2}} for m, mu in body["muscles"].items()}
    study = {"model": {"body": {"legs": 1, "segments": segments, "muscles": muscles}}}
    if extra:
        study.update(extra)
    return study


PER_KNEE = ["tibiofemoral_force_per_knee_N", "tibiofemoral_ligament_per_knee_N", "tibiofemoral_muscle_per_knee_N",
            "ACL_force_per_knee_N", "PCL_force_per_knee_N", "MCL_force_per_knee_N", "LCL_force_per_knee_N",
            "patellofemoral_force_per_knee_N", "force_VAS_per_leg_N", "force_GAS_per_leg_N",
            "tibiofemoral_force_per_knee_bw", "x_k_m", "contact_r_m"]


def test_one_leg_and_lumped_two_legs_give_the_same_static_solution():
    two = problem_from_mapping({})
    one = problem_from_mapping(one_leg_study())
    assert one.body.body_weight == pytest.approx(two.body.body_weight / 2, rel=1e-12)
    a, b = static_at_task_postures(two), static_at_task_postures(one)
    for c in PER_KNEE:
        # identical up to a factor of two in every force: equal to the NLP tolerance (1e-8)
        np.testing.assert_allclose(b[c], a[c], rtol=1e-5, atol=1e-3, err_msg=c)
    # and the lumped values differ by the factor of two
    np.testing.assert_allclose(b["tibiofemoral_force_lumped_N"] * 2, a["tibiofemoral_force_lumped_N"], rtol=1e-6)


def test_one_leg_and_lumped_two_legs_give_the_same_optimal_control():
    # 14 intervals: at 10 the two NLPs, scaled differently (their forces and moments by a factor
    # of two), end in different local optima of the piecewise-constant excitations (objective
    # 0.1749 against 0.1805); at 14 they agree to 1e-4 N
    solver = {"solver": {"intervals": 14, "tolerance": 1e-9}}
    a = solve(problem_from_mapping(solver), static_along=False)
    b = solve(problem_from_mapping(one_leg_study(solver)), static_along=False)
    for c in PER_KNEE + ["knee_flexion_deg", "hip_flexion_deg", "grf_vertical_bw", "activation_VAS"]:
        # identical problems up to a factor of two in every force: equal to the solver tolerance
        np.testing.assert_allclose(b.optimal[c], a.optimal[c], rtol=1e-3, atol=0.05, err_msg=c)
    assert b.summary["peak_tibiofemoral_force_bw"] == pytest.approx(a.summary["peak_tibiofemoral_force_bw"], rel=1e-5)


def test_doubling_one_knee_ligament_stiffness_is_not_the_lumped_model():
    """The old defect: one knee's ligaments in a two-leg body.  Halving the lumped knee's
    ligament stiffness (back to one knee's) moves the per-knee loads: the test above can fail."""
    two = static_at_task_postures(problem_from_mapping({}))
    half = static_at_task_postures(problem_from_mapping({"model": {"ligaments": {
        L: {"stiffness_scale": 0.5} for L in ("ACL", "PCL", "MCL", "LCL")}}}))
    assert not np.allclose(half["PCL_force_per_knee_N"], two["PCL_force_per_knee_N"], rtol=1e-3)
