"""The subject (issue 22 item 1) and the OpenSim model reader it shares with import-model
(issue 24 item 3): reading the staged .osim files, refusing bad ones, the body of a scaled
model (hand_scaled.osim, subject 6 of OpenCap) against an independent computation, the
person of --height/--mass, the study key, and the loads of a real recording with a subject.

The analyses run on 0.5 s of subject 6's squats1 resampled at 20 Hz (11 frames)."""
from __future__ import annotations

import json
import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from motion_files import motion_window, refused, summary

from kneeforce.cli.main import main
from kneeforce.config.parameters import load_model
from kneeforce.config.schema import ParameterError, differing_keys
from kneeforce.io.osim import Function, OsimFileError, read_osim
from kneeforce.model.subject import Subject, reference_person, standing_lengths, subject_model
from kneeforce.problem.study import problem_from_mapping, problem_from_study

DATA = Path(__file__).parent / "data" / "recordings"
HAND = DATA / "opencap_subject6_expert1" / "hand_scaled.osim"
SQUATS = DATA / "opencap_subject6_expert1" / "squats1.mot"
SUBJECT01 = DATA / "opensim_gait10dof_subject01_walk" / "subject01.osim"
MODELS = DATA / "models"
G = 9.80665


# -- the reader -----------------------------------------------------------------------------
@pytest.mark.parametrize("path, mass, joints, muscles", [
    (HAND, 59.0, {"ground_pelvis", "hip_r", "walker_knee_r", "patellofemoral_r", "ankle_r", "subtalar_r", "mtp_r",
                  "back", "acromial_l", "radius_hand_l"}, 80),
    (SUBJECT01, 72.6, {"ground_pelvis", "hip_r", "knee_r", "ankle_r", "subtalar_r", "mtp_r", "back", "knee_l"}, 18),
    (MODELS / "gait10dof18musc.osim", 75.1646, {"hip_r", "knee_r", "ankle_r", "subtalar_r", "mtp_r", "back"}, 18),
    (MODELS / "Rajagopal2016.osim", 75.337, {"hip_r", "walker_knee_r", "patellofemoral_r", "ankle_r", "back"}, 80),
    (MODELS / "LaiUhlrich2022.osim", 75.337, {"hip_l", "walker_knee_l", "patellofemoral_l", "mtp_l", "back"}, 80),
])
def test_reads_every_staged_model(path, mass, joints, muscles):
    m = read_osim(path)
    assert m.version == 40000 and m.gravity == (0.0, -9.80665, 0.0) and m.credits
    assert sum(b.mass for b in m.bodies.values()) == pytest.approx(mass, abs=1e-9)
    assert joints <= set(m.joints) and len(m.muscles) == muscles
    for j in m.joints.values():             # every joint joins two bodies of the model (or the ground)
        assert j.child_body in m.bodies and (j.parent_body in m.bodies or j.parent_body == "ground")
    assert {c.name for c in m.joint_of("knee_angle_r").coordinates} >= {"knee_angle_r"}
    for mu in m.muscles.values():
        assert mu.max_isometric_force > 0 and mu.optimal_fiber_length > 0 and len(mu.path) >= 2
        assert all(p.body in m.bodies for p in mu.path)


def test_muscles_paths_wraps_and_markers():
    g = read_osim(SUBJECT01)
    ham = g.muscles["hamstrings_r"]
    assert (ham.type, ham.max_isometric_force, ham.max_contraction_velocity) == ("Millard2012EquilibriumMuscle",
                                                                                 2700.0, 10.0)
    assert ham.optimal_fiber_length == pytest.approx(0.123631055838816) and ham.pennation_angle_at_optimal == 0
    assert [p.body for p in ham.path] == ["pelvis", "tibia_r", "tibia_r"]
    assert ham.path[0].location == pytest.approx((-0.129056, -0.105091, 0.0711468))
    moving = [p for mu in g.muscles.values() for p in mu.path if p.kind != "PathPoint"]
    assert {p.kind for p in moving} == {"ConditionalPathPoint", "MovingPathPoint"} and len(moving) == 12
    assert all("read as" in p.note for p in moving)
    assert g.markers["Top.Head"].body == "torso"
    r = read_osim(MODELS / "Rajagopal2016.osim")
    gmax = r.muscles["glmax1_r"]
    assert gmax.wraps and all(w in r.wrap_objects for w in gmax.wraps)
    cyl = r.wrap_objects[gmax.wraps[0]]
    assert cyl.type == "WrapCylinder" and cyl.body == "pelvis" and cyl.radius > 0 and cyl.length > 0
    assert r.markers["RASI"].body == "pelvis"
    assert [c.dependent for c in r.couplers] == ["knee_angle_r_beta", "knee_angle_l_beta"]
    # Rajagopal's muscles do not write max_contraction_velocity: OpenSim's default, with a note
    assert gmax.max_contraction_velocity == 10.0 and any("max_contraction_velocity" in n for n in gmax.notes)


def test_simm_spline_is_exact_on_a_cubic_and_linear_beyond():
    """OpenSim's SimmSpline (Forsythe-Malcolm-Moler): its end conditions match the third
    derivative of the cubics through the end knots, so knots of a cubic give the cubic back
    (a natural spline would not); beyond the knots it continues along the end slopes."""
    cubic = lambda t: 0.3 - 1.2 * t + 0.7 * t ** 2 - 0.45 * t ** 3      # noqa: E731
    x = (-1.0, -0.6, -0.1, 0.3, 0.9, 1.4)
    f = Function("SimmSpline", x=x, y=tuple(cubic(v) for v in x))
    for t in np.linspace(-1.0, 1.4, 37):
        assert f(t) == pytest.approx(cubic(t), abs=1e-12)
    slope = -1.2 + 1.4 * 1.4 - 1.35 * 1.4 ** 2
    assert f(2.0) == pytest.approx(cubic(1.4) + 0.6 * slope, abs=1e-12)
    natural = Function("NaturalCubicSpline", x=x, y=f.y)
    assert abs(natural(-0.8) - cubic(-0.8)) > 1e-4
    # the Delp knee's centre at full extension, in its femur frame: (-0.0045, -0.3958) m (data/default_knee.toml)
    knee = read_osim(MODELS / "gait10dof18musc.osim").joints["knee_r"]
    tx, ty = (next(a for a in knee.transform if a.name == n).function(0.0) for n in ("translation1", "translation2"))
    assert (tx, ty) == pytest.approx((-0.0045, -0.3958), abs=5e-5)


def test_posing_turns_a_pin_joint_about_its_axis():
    m = read_osim(MODELS / "gait10dof18musc.osim")
    ankle = m.joints["ankle_r"]
    centre = lambda T: m.point_in_ground(T, ankle.parent_body, ankle.parent.translation)   # noqa: E731
    T0, T1 = m.body_transforms(), m.body_transforms({"ankle_angle_r": 0.5})
    toe0, toe1 = T0["toes_r"][1] - centre(T0), T1["toes_r"][1] - centre(T1)
    assert np.linalg.norm(toe1) == pytest.approx(np.linalg.norm(toe0), abs=1e-12)
    turned = math.atan2(toe1[1], toe1[0]) - math.atan2(toe0[1], toe0[0])
    assert turned == pytest.approx(0.5, abs=1e-12) and toe1[2] == pytest.approx(toe0[2], abs=1e-12)


def _model_text(version="40000", body="<mass>1</mass><mass_center>0 0 0</mass_center><inertia>1 1 1 0 0 0</inertia>",
                parent="/ground"):
    return (f'<?xml version="1.0"?><OpenSimDocument Version="{version}"><Model name="m"><BodySet><objects>'
            f'<Body name="b">{body}</Body></objects></BodySet><JointSet><objects><PinJoint name="j">'
            f'<socket_parent_frame>{parent}</socket_parent_frame><socket_child_frame>/bodyset/b</socket_child_frame>'
            f'</PinJoint></objects></JointSet></Model></OpenSimDocument>')


@pytest.mark.parametrize("text, words", [
    ("this is not xml <", ["not XML", "line 1"]),
    ('<?xml version="1.0"?><svg width="3"/>', ["not an OpenSim model document", "<svg>"]),
    (None, ["an OpenSim document but not a model", "<InverseDynamicsTool>"]),
    (_model_text("30000"), ["OpenSim 3.x model", "Version 30000", "OpenSim 4"]),
    (_model_text("90000"), ["Version 90000", "not one this reader knows"]),
    (_model_text(body="<mass>heavy</mass>"), ["body 'b'", "<mass> is not a list of numbers"]),
    (_model_text(body="<mass>-2</mass><inertia>1 1 1</inertia>"), ["body 'b'", "mass must be >= 0"]),
    (_model_text(parent="/bodyset/nowhere"), ["joint 'j'", "'/bodyset/nowhere'"]),
])
def test_bad_files_refused_in_one_line(tmp_path, text, words):
    f = tmp_path / "bad.osim"
    if text is None:                          # an OpenSim setup file, not a model
        shutil.copy(DATA / "opensim_gait10dof_subject01_walk" / "walk_Setup_ID.xml", f)
    else:
        f.write_text(text)
    with pytest.raises(OsimFileError) as e:
        read_osim(f)
    msg = str(e.value)
    assert msg.startswith("bad.osim: ") and "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_missing_file_and_folder_refused(tmp_path):
    with pytest.raises(OsimFileError, match="no such file"):
        read_osim(tmp_path / "none.osim")
    with pytest.raises(OsimFileError, match="not a file"):
        read_osim(tmp_path)


# -- the subject of a scaled model ------------------------------------------------------------
@pytest.fixture(scope="module")
def hand():
    return problem_from_mapping({"model": {"body": {"subject": str(HAND)}}})


def _standing(body):
    """Ground x-y of hip, knee centre, ankle, MTP and the body's COM in the OpenSim model's zero
    pose, as the motion mapping maps it (the ankle and hip turned by the subject's ankle offset)."""
    sk = body.skeleton
    z = {"theta_f": 0.0, "theta_a": body.ankle_offset, "theta_h": -body.ankle_offset, "x_k": body.knee.x_k_ref,
         "phi_k": 0.0}
    q = sk.q_from_z(ca.DM(body.coordinates.of(z)))
    f = sk.frames(q)
    pts = {"hip": sk.to_ground(f["thigh"], sk.hip), "knee": sk.to_ground(f["shank"], sk.knee_centre),
           "ankle": f["foot"][0], "mtp": (0.0, 0.0), "com": sk.body_com(q)}
    return {k: np.array([float(v[0]), float(v[1])]) for k, v in pts.items()}


def _independent_osim(path):
    """Joint centres (mean of the legs), the whole-body COM and the HAT's mass, COM and Izz of
    a Rajagopal-family model in its zero pose, straight from the XML: at zero every joint's two
    offset frames share their orientation and the trunk's and arms' joints do not translate, so
    a body's origin is its parent's plus the parent offset less the child offset."""
    m = ET.parse(path).getroot().find("Model")
    vec = lambda el, tag: np.array([float(v) for v in el.findtext(tag).split()])      # noqa: E731
    origin, joint_at = {"ground": np.zeros(3)}, {}
    joints = list(m.find("JointSet/objects"))
    while len(origin) <= len(joints):
        for j in joints:
            fr = {f.get("name"): f for f in j.find("frames")}
            pf, cf = fr[j.findtext("socket_parent_frame")], fr[j.findtext("socket_child_frame")]
            parent, child = (f.findtext("socket_parent").split("/")[-1] for f in (pf, cf))
            assert np.allclose(vec(pf, "orientation"), vec(cf, "orientation"))
            if parent in origin:
                joint_at[j.get("name")] = origin[parent] + vec(pf, "translation")
                origin[child] = joint_at[j.get("name")] - vec(cf, "translation")
    bodies = {b.get("name"): (float(b.findtext("mass")), origin[b.get("name")] + vec(b, "mass_center"),
                              vec(b, "inertia")[2]) for b in m.find("BodySet/objects")}
    hat = [b for b in bodies if b in ("pelvis", "torso") or b.split("_")[0] in ("humerus", "ulna", "radius", "hand")]
    M = sum(bodies[b][0] for b in hat)
    com = sum(bodies[b][0] * bodies[b][1] for b in hat) / M
    izz = sum(bodies[b][2] + bodies[b][0] * np.sum((bodies[b][1][:2] - com[:2]) ** 2) for b in hat)
    total = sum(v[0] for v in bodies.values())
    body_com = sum(v[0] * v[1] for v in bodies.values()) / total
    mean = lambda name: (joint_at[f"{name}_r"][:2] + joint_at[f"{name}_l"][:2]) / 2      # noqa: E731
    # the knee: the tibia's origin (kneeforce's knee centre stands for it; the walker knee's
    # frame lies 9 mm behind it)
    pts = {"hip": mean("hip"), "knee": (origin["tibia_r"][:2] + origin["tibia_l"][:2]) / 2, "ankle": mean("ankle"),
           "mtp": mean("mtp"), "com": body_com[:2]}
    return pts, M, com[:2] - pts["hip"], izz


def test_subject_of_a_hand_scaled_model(hand):
    b = hand.model.body
    assert b.subject.model == "hand_scaled.osim" and b.subject.mass == 59.0
    assert 1.55 < b.subject.height < 1.75          # shoulders 1.34 m above the heel / 0.818
    assert hand.body.person_weight == pytest.approx(59.0 * G, rel=1e-12)
    pts, hat_mass, hat_com, hat_izz = _independent_osim(HAND)
    got = _standing(hand.body)
    rel = lambda p, a, b: p[a] - p[b]          # noqa: E731
    for a, c in (("hip", "knee"), ("knee", "ankle"), ("ankle", "mtp")):      # segment lengths: the joint frames'
        assert np.linalg.norm(rel(got, a, c)) == pytest.approx(np.linalg.norm(rel(pts, a, c)), abs=1e-4), (a, c)
    # every point from the ankle where the subject has it: the foot's and shank's directions are
    # the subject's, the shank turned by the ankle offset so that the femur's is too (0.03 mm;
    # the COM 0.2 mm, the segments' COMs placed on lines between the legs' means)
    for a in ("hip", "knee", "mtp", "com"):
        assert np.linalg.norm(rel(got, a, "ankle") - rel(pts, a, "ankle")) < 0.0005, a
    hat = b.segments.hat
    assert hat.mass == pytest.approx(hat_mass, rel=1e-12) and hat.inertia == pytest.approx(hat_izz, rel=1e-9)
    assert (hat.com_offset, hat.com_fraction * hat.length) == pytest.approx(tuple(hat_com), abs=1e-9)
    assert hat_com[0] < -0.04                  # the trunk's COM stands 5 cm behind the hips at zero


def test_subject_muscles_scaled_as_opensim_scales_them(hand):
    """F0 x mass / 70 kg; l_M_opt and l_T_slack by the standing l_MT ratio, so every fibre
    keeps the normalized length it had standing (OpenSim's Muscle::extendPostScale)."""
    default = load_model()
    got = hand.model.body.muscles
    l0, l1 = standing_lengths(default), standing_lengths(hand.model)
    for i, (name, mu) in enumerate(default.body.muscles.items()):
        s = got[name]
        assert s.F0 == pytest.approx(mu.F0 * 59.0 / reference_person()[1], rel=1e-12)
        assert s.l_M_opt / mu.l_M_opt == pytest.approx(l1[i] / l0[i], rel=1e-12)
        assert s.l_T_slack / mu.l_T_slack == pytest.approx(l1[i] / l0[i], rel=1e-12)
        assert (l1[i] - s.l_T_slack) / s.l_M_opt == pytest.approx((l0[i] - mu.l_T_slack) / mu.l_M_opt, rel=1e-9)
        assert 0.8 < l1[i] / l0[i] < 0.97, name    # a 1.64 m person's musculotendons, against 1.85 m
    assert hand.model.body.frames.height_scale == pytest.approx(1.02778 * hand.model.body.subject.height / 1.85)


def test_subject_of_a_gait2392_model_without_arms():
    """subject01 (gait10dof18musc scaled, 72.6 kg): no shoulder joints, so the height is the
    hips' above the heel / 0.530; its Top.Head marker stands within 2 % of it."""
    s = Subject.from_osim(SUBJECT01)
    m = read_osim(SUBJECT01)
    T = m.body_transforms()
    top = m.point_in_ground(T, "torso", m.markers["Top.Head"].location)[1] - T["calcn_r"][1][1]
    assert s.mass == 72.6 and "no arms" in s.height_from
    assert s.height == pytest.approx(top, rel=0.02)
    model = subject_model(load_model(), s)
    assert sum(getattr(model.body.segments, n).mass for n in ("foot", "shank", "thigh", "hat")) == pytest.approx(72.6)
    assert model.body.segments.shank.length == pytest.approx(0.425065, abs=1e-6)   # knee to ankle, 0.43 x 0.98852


def test_height_and_mass_scale_winters_body():
    default = load_model()
    p = subject_model(default, Subject.from_height_mass(1.6, 50.0))
    kh, km = 1.6 / 1.85, 50.0 / 70.0
    for n in ("foot", "shank", "thigh", "hat"):
        a, b = getattr(default.body.segments, n), getattr(p.body.segments, n)
        assert (b.mass, b.length, b.inertia, b.com_fraction) == pytest.approx(
            (a.mass * km, a.length * kh, a.inertia * km * kh ** 2, a.com_fraction), rel=1e-12)
    assert p.body.muscles["VAS"].F0 == pytest.approx(default.body.muscles["VAS"].F0 * km, rel=1e-12)
    assert p.body.subject.model is None and (p.body.subject.height, p.body.subject.mass) == (1.6, 50.0)
    # the reference person itself is the default body, every number exactly
    same = problem_from_mapping({"model": {"body": {"subject": {"height": 1.85, "mass": 70}}}})
    assert differing_keys(problem_from_mapping({}).hashed_config(), same.hashed_config()) == ["model.body.subject"]


def test_hash_of_a_model_without_subject_unchanged():
    """No subject and COMs on their lines are left out of the hash: the configuration hashes of
    earlier results folders stay valid (static --along checks them)."""
    default = problem_from_mapping({})
    assert "subject" not in default.hashed_config()["model"]["body"]
    assert all("com_offset" not in s for s in default.hashed_config()["model"]["body"]["segments"].values())
    moved = problem_from_mapping({"model": {"body": {"segments": {"hat": {"com_offset": 0.01}}}}})
    assert moved.config_hash() != default.config_hash()
    assert moved.body.skeleton.com["hat"] == pytest.approx((0.01, default.body.skeleton.com["hat"][1]))


# -- the study key ------------------------------------------------------------------------------
def test_study_subject_relative_to_the_study_file(tmp_path):
    folder = tmp_path / "person"
    folder.mkdir()
    shutil.copy(HAND, folder / "me.osim")
    study = folder / "study.toml"
    study.write_text('[model.body]\nsubject = "me.osim"\n')
    p = problem_from_study(study)
    assert p.model.body.subject.model == "me.osim" and p.body.person_weight == pytest.approx(59.0 * G)
    (folder / "me.osim").unlink()
    with pytest.raises(ParameterError, match=r"^model\.body\.subject: .*person/me\.osim: no such file"):
        problem_from_study(study)
    (folder / "me.osim").write_text("<Model")
    with pytest.raises(ParameterError, match=r"^model\.body\.subject: me\.osim: not XML"):
        problem_from_study(study)


@pytest.mark.parametrize("body, words", [
    ({"subject": {"height": 1.7, "mass": 65, "model": "x"}}, ["model.body.subject.model: unknown key", "height, mass"]),
    ({"subject": {"height": 0.5, "mass": 65}}, ["model.body.subject.height: must be >= 1 m and <= 2.3 m"]),
    ({"subject": {"mass": 65}}, ["model.body.subject.height: missing"]),
    ({"subject": 3}, ["model.body.subject: must be an OpenSim model file"]),
    ({"subject": str(HAND), "segments": {"thigh": {"length": 0.4}}},
     ["model.body.segments.thigh.length: model.body.subject sets it"]),
])
def test_bad_study_subjects_refused(body, words):
    with pytest.raises(ParameterError) as e:
        problem_from_mapping({"model": {"body": body}})
    for w in words:
        assert w in str(e.value), str(e.value)


# -- the loads of a real recording --------------------------------------------------------------
@pytest.fixture(scope="module")
def window(tmp_path_factory):
    """0.5 s of subject 6's squats1 (from standing into the squat), as written."""
    return motion_window(SQUATS, 2.3, 2.8, tmp_path_factory.mktemp("window") / "squats1_window.mot")


@pytest.fixture(scope="module")
def analyses(window):
    out = {}
    for name, extra in (("default", []), ("subject", ["--subject", str(HAND)])):
        out[name] = window.parent / name
        assert main(["analyze", str(window), "--rate", "20", "--no-figures", "--out", str(out[name]), "-q",
                     *extra]) == 0
    return out


def test_a_subject_changes_the_loads(analyses):
    d, s = summary(analyses["default"]), summary(analyses["subject"])
    assert (d["subject_mass_kg"], d["subject_height_m"], d["subject_model"]) == (70.0, 1.85, None)
    assert (s["subject_mass_kg"], s["subject_model"]) == (59.0, "hand_scaled.osim")
    assert s["subject_height_m"] == pytest.approx(Subject.from_osim(HAND).height)
    assert s["body_weight_N"] == pytest.approx(59.0 * G) and d["body_weight_N"] == pytest.approx(70.0 * G)
    assert s["quasistatic_failed_frames"] == 0 and s["frames"] == d["frames"] == 11
    # a lighter, shorter person with the trunk's COM behind the hips: less contact force
    assert s["peak_tibiofemoral_force_quasistatic_N"] < 0.8 * d["peak_tibiofemoral_force_quasistatic_N"]
    cfg = json.loads((analyses["subject"] / "config.json").read_text())
    assert cfg["analysis"]["subject"] == str(HAND) and cfg["model"]["body"]["subject"]["model"] == "hand_scaled.osim"


def test_contact_force_scales_with_mass(window):
    """Half the mass at the same height: every force of gravity and every F0 halves, so the
    contact force in newtons about halves (the ligaments keep their stiffness) and in body
    weights stays.  The passive joint moments, which carry part of the standing frames' joint
    moments (docs/standing.md), are not scaled by the subject; they are halved here by hand."""
    from kneeforce.analysis.motion_loads import load_motion, quasistatic_reading
    motion = load_motion(window, rate=20)
    limits = problem_from_mapping({}).model.body.joint_limits
    peak = {}
    for m in (70.0, 35.0):
        passive = {j: {k: getattr(getattr(limits, j), k) * m / 70.0 for k in ("k1", "k3")}
                   for j in ("ankle", "knee", "hip")}
        p = problem_from_mapping({"model": {"body": {"subject": {"height": 1.85, "mass": m},
                                                     "joint_limits": passive}}})
        traj = quasistatic_reading(p, motion)
        peak[m] = (np.nanmax(traj["tibiofemoral_force_per_knee_N"]), np.nanmax(traj["tibiofemoral_force_per_knee_bw"]))
    assert peak[35.0][0] / peak[70.0][0] == pytest.approx(0.5, abs=0.03)
    assert peak[35.0][1] == pytest.approx(peak[70.0][1], rel=0.06)


@pytest.mark.parametrize("command", ["analyze", "track"])
@pytest.mark.parametrize("args, words", [
    (["--height", "2.5", "--mass", "70"], ["--height: must be >= 1 and <= 2.3, got 2.5"]),
    (["--height", "1.7", "--mass", "300"], ["--mass: must be >= 20 and <= 250, got 300"]),
])
def test_subject_ranges_refused(tmp_path, capsys, window, command, args, words):
    """The ranges of kneeforce.config.parameters.Person, refused by the option parser (exit 2)."""
    out = tmp_path / "o"
    code = main([command, str(window), *args, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and all(w in err[-1] for w in words), err
    assert not out.exists()


@pytest.mark.parametrize("command", ["analyze", "track"])
@pytest.mark.parametrize("args, words", [
    (["--height", "1.7"], ["--height: needs --mass"]),
    (["--subject", str(HAND), "--mass", "60"], ["--mass: not with --subject"]),
    (["--subject", "none.osim"], ["--subject: none.osim: no such file"]),
    (["--subject", str(SQUATS)], ["--subject: squats1.mot: not XML"]),
])
def test_subject_options_refused(tmp_path, capsys, window, command, args, words):
    refused(capsys, [command, str(window), *args, "--out", str(tmp_path / "o")], *words)


def test_summary_of_a_run_names_the_default_person():
    from kneeforce.results.summary import subject_summary
    assert subject_summary(problem_from_mapping({})) == {"subject_mass_kg": pytest.approx(70.0),
                                                         "subject_height_m": 1.85, "subject_model": None}


def test_track_api_takes_the_person(window):
    import kneeforce
    sol = kneeforce.track(window, cutoff=6, intervals=10, static_along=False, height=1.6, mass=50)
    s = sol.summary
    assert s["converged"] and (s["subject_mass_kg"], s["subject_height_m"], s["subject_model"]) == (50.0, 1.6, None)
    assert s["body_weight_N"] == pytest.approx(50.0 * G)
    with pytest.raises(kneeforce.ArgumentError, match="^mass: not with subject"):
        kneeforce.track(window, subject=HAND, mass=60)
    with pytest.raises(kneeforce.ArgumentError, match="^height: needs mass"):
        kneeforce.track(window, height=1.7)
    with pytest.raises(OsimFileError, match="squats1_window.mot: not XML"):
        kneeforce.track(window, subject=window)
