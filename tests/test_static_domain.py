"""The static optimization's NLP is finite wherever a solver may evaluate it (issue 22: "no
CasADi warning reaches the terminal").

On the sit-to-stand recordings of tests/data/recordings CasADi printed ``nlp_fg failed: NaN
detected for output g``: a trial step of the per-frame SQP put the patella at an angle (or the
femur at a contact location) where the patellar ligament cannot reach the line of the patella's
face, and the half-chord sqrt(disc) of the patella's geometry (kneeforce.model.patella) was the
square root of a negative number.  The geometry is now continued there (patella._root), so the
NLP and its derivatives are finite over the variables' bounds.  (A step of SQP from a QP that
the QP solver could not solve can still leave the bounds, where the passive fibre force overflows; SQP's
evaluation warnings stay off for that, kneeforce.ocp.static._sqp, and IPOPT keeps to the bounds.)
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from motion_files import motion_window

from kneeforce.analysis.motion_loads import load_motion, reading_optimizer
from kneeforce.model import patella as patella_module
from kneeforce.model import planar as pl
from kneeforce.model.subject import Subject
from kneeforce.problem.study import problem_from_mapping

RECORDINGS = Path(__file__).parent / "data" / "recordings"
SUBJECT6 = RECORDINGS / "opencap_subject6_expert1"


@pytest.fixture(scope="module")
def subject6():
    """Subject 6's problem (its scaled model) and the fast sit-to-stand on it."""
    problem = problem_from_mapping({}, subject=Subject.from_osim(SUBJECT6 / "hand_scaled.osim"))
    return problem, load_motion(SUBJECT6 / "STSFast1.mot", body=problem.body)


def test_patella_geometry_is_finite_where_the_ligament_cannot_reach(subject6):
    """Over patella angles of -1.5..2.5 rad and contact locations of +-5 cm at seated flexion,
    the ligament cannot reach the patella's face in part of the range (disc < 0); there the
    geometry, the quadriceps tendon length and its derivatives stay finite, and where the
    ligament reaches it (disc >= DISCRIMINANT_MIN) the half-chord is sqrt(disc) exactly."""
    problem, _ = subject6
    pat = problem.body.knee.patella
    a, x, f = ca.SX.sym("a"), ca.SX.sym("x"), ca.SX.sym("f")
    g = pat.geometry(a, x, f)
    L = pat.tendon_length(a, x, f)
    inputs = ca.vertcat(a, x, f)
    # the projection of (face midpoint - tuberosity) on the patella's axis: u = proj - half-chord
    proj = pl.dot(pl.sub(pl.add(g["contact"], pl.scale(pat.p.thickness / 2, g["normal"])), g["tuberosity"]),
                  g["axis"])
    fn = ca.Function("g", [inputs], [g["discriminant"], g["u"], L, ca.jacobian(L, inputs),
                                     ca.hessian(L, inputs)[0], proj])
    A, X, F = np.meshgrid(np.linspace(-1.5, 2.5, 41), np.linspace(-0.05, 0.05, 21), [1.2, 1.6, 1.86, 2.1])
    pts = np.vstack([A.ravel(), X.ravel(), F.ravel()])
    disc, u, length, jac, hess, proj = (np.array(v).ravel() for v in fn.map(pts.shape[1])(pts))
    assert (disc < 0).any(), "the grid should reach poses the ligament cannot"
    for name, v in (("u", u), ("L_q", length), ("dL_q", jac), ("d2L_q", hess)):
        assert np.isfinite(v).all(), name
    ok = disc >= patella_module.DISCRIMINANT_MIN
    assert ok.sum() > len(ok) / 4
    assert np.array_equal(u[ok], proj[ok] - np.sqrt(disc[ok]))      # unchanged where it exists


def test_static_nlp_is_finite_over_its_bounds(subject6):
    """The functions a solver of the frame's NLP evaluates (objective, constraints, their
    gradient and Jacobian, the Hessian of the Lagrangian; IPOPT's own, those SQP uses are the
    same expressions) are finite at every point of the variable bounds (the actuators' unbounded
    values taken within +-10 units), at seated, rising and standing frames of the fast
    sit-to-stand, at rest and with the measured accelerations: no trial step can meet a NaN."""
    problem, motion = subject6
    so = reading_optimizer(problem)
    solver = so.solver
    names = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")
    fns = {n: solver.get_function(n) for n in names}
    lb, ub = (np.where(np.isfinite(b), b, np.sign(b) * 10.0) for b in (so.lbw, so.ubw))
    z, zd, zdd = motion.on(problem.body.coordinates)
    rng = np.random.default_rng(0)
    n = 2000
    n_g = so.lbg.size
    for k in (0, 30, 60, 120, 300):
        for rest in (True, False):
            p = so.parameters(z[k], 0 * zd[k] if rest else zd[k], 0 * zdd[k] if rest else zdd[k])
            X = (lb[:, None] + (ub - lb)[:, None] * rng.random((lb.size, n)))
            P = np.tile(p[:, None], n)
            for name, fn in fns.items():
                args = {"nlp_f": (X, P), "nlp_g": (X, P), "nlp_grad_f": (X, P), "nlp_jac_g": (X, P),
                        "nlp_hess_l": (X, P, np.ones((1, n)), rng.normal(size=(n_g, n)))}[name]
                out = fn.map(n)(*args)
                out = out if isinstance(out, (list, tuple)) else [out]
                for o in out:
                    assert np.isfinite(np.array(ca.DM(o))).all(), f"{name} at frame {k} (rest={rest})"


def test_analyze_of_a_sit_to_stand_prints_no_casadi_warning(tmp_path):
    """`kneeforce analyze` on the first 0.6 s of the fast sit-to-stand (seated at 107 deg of
    knee flexion, then rising; the frames whose trial steps met the NaN) with the subject's
    model: every frame solved, nothing on stderr but kneeforce's own line.  (On main this passes
    too, SQP's warnings being off; with them on, main printed four "NaN detected" lines here.)"""
    motion = motion_window(SUBJECT6 / "STSFast1.mot", 0.0, 0.6, tmp_path / "sts.mot")
    out = tmp_path / "analysis"
    r = subprocess.run([sys.executable, "-m", "kneeforce", "analyze", str(motion), "--subject",
                        str(SUBJECT6 / "hand_scaled.osim"), "--no-figures", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    assert not [line for line in lines if "casadi" in line.lower() or "warning" in line.lower()], r.stderr
    assert all(line.startswith("kneeforce analyze:") for line in lines), r.stderr
    assert "0 frame(s) without a solution" in r.stdout


def test_a_frame_whose_motion_pulls_on_the_ground_is_held_by_the_residual_force(subject6):
    """Subject 6 sits down faster than it falls at frames 430-436 of STSFast1 (the measured
    accelerations give a whole-body vertical force m (a_y + g) < 0, which a floor cannot pull).
    The residual force on the HAT takes it: every frame has a solution, the feet's vertical
    force (whole-body Newton less the residual, the foot's pin reaction) is not negative, and
    the centre of pressure lies between heel and MTP under it.  (With whole-body Newton alone
    bounding the centre of pressure these frames had no static solution.)"""
    problem, motion = subject6
    body = problem.body
    so = reading_optimizer(problem)
    frames = slice(426, 441)
    z, zd, zdd = (v[frames] for v in motion.on(body.coordinates))
    s = so.solve(motion.t[frames], z, zd, zdd)
    assert s.stats["success"] and s.stats["failed_frames"] == []
    F_V = np.array([float(body.functions["grf"](s.z[k], zd[k], zdd[k], s.S[k])[1]) for k in range(len(z))])
    assert (F_V < 0).sum() >= 5, "the window should hold the frames the ground cannot"
    feet = F_V - s.actuators["residual_force_y_N"]
    assert np.all(feet >= -1e-6 * body.body_weight)
    assert np.all(s.S <= 1e-6) and np.all(s.S >= body.heel_x * feet - 1e-6)
