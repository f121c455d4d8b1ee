"""kneeforce analyze: reading OpenSim motion files (conventions, mapping, refusals), filtering
and spline derivatives, measured ground force, and the round trip on kneeforce's own motion.

One default problem at 50 intervals is solved once for the module (``kneeforce run``, about
15 s); its OpenSim motion.mot is then analyzed with ``--cutoff 0``.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from motion_files import gait_columns, refused, summary, write_motion

from kneeforce.analysis.motion_loads import load_motion
from kneeforce.cli.main import main
from kneeforce.io.storage import read_storage, storage_text
from kneeforce.motion.filter import FilterError, lowpass, smooth
from kneeforce.motion.grf import read_grf
from kneeforce.motion.read import MotionFileError
from kneeforce.results.folder import load, load_problem

DATA = Path(__file__).parent / "data" / "opensim"
GAIT2392 = DATA / "squat_to_stand_gait2392.mot"
RAJAGOPAL = DATA / "squat_to_stand_rajagopal.mot"


@pytest.fixture(scope="module")
def run50(tmp_path_factory):
    from kneeforce.output.opensim import write_opensim
    out = tmp_path_factory.mktemp("motion") / "run50"
    assert main(["run", "--intervals", "50", "--no-figures", "--out", str(out), "-q"]) == 0
    optimal, _, _ = load(out)
    write_opensim(out / "opensim", optimal, tibiofemoral=load_problem(out).body.knee.tf)
    return out


@pytest.fixture(scope="module")
def analyzed(run50, tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "own"
    assert main(["analyze", str(run50 / "opensim" / "motion.mot"), "--cutoff", "0", "--out", str(out), "-q"]) == 0
    return out










# -- the round trip -----------------------------------------------------------------------
def test_round_trip_reproduces_the_static_peak(run50, analyzed):
    ref = summary(run50)["peak_tibiofemoral_force_static_bw"]
    got = summary(analyzed)["peak_tibiofemoral_force_static_bw"]
    assert abs(got - ref) <= 0.05 * ref, (got, ref)


def test_analysis_folder(analyzed):
    s = summary(analyzed)
    assert s["coordinate_convention"] == "gait2392"        # kneeforce writes OpenSim's signs
    assert s["cutoff_hz"] == 0.0 and s["rate_hz"] == pytest.approx(200.0)   # motion.mot: 200 Hz
    for key in ("peak_acl_force_static_bw", "peak_pcl_force_static_bw", "ligament_share_of_contact_static",
                "static_failed_frames", "peak_vertical_grf_static_bw"):
        assert key in s, key
    for name in ("static_optimization.csv", "static_optimization.npz", "static_optimization.json", "config.json",
                 "filtered_motion.mot", ".kneeforce-manifest.json"):
        assert (analyzed / name).is_file(), name
    assert "analysis" in json.loads((analyzed / "config.json").read_text())
    for fig in ("fig3_ground_force", "fig4_contact_point", "fig5_vasti_moment_arm", "fig6_contact_force",
                "fig7_ligament_forces"):
        assert (analyzed / "figures" / f"{fig}.png").read_bytes()[:4] == b"\x89PNG", fig
    assert (analyzed / "animation.gif").is_file()


def test_filtered_motion_keeps_the_input_names_and_signs(run50, analyzed):
    _, src = read_storage(run50 / "opensim" / "motion.mot")
    header, out = read_storage(analyzed / "filtered_motion.mot")
    assert header["inDegrees"] == "yes"
    for label in ("ankle_angle", "knee_angle", "hip_flexion", "foot_angle", "x_k"):
        np.testing.assert_allclose(out[label], src[label], atol=1e-9)       # --cutoff 0, same rate
    assert out["knee_angle"].min() < -90


def test_opensim_written_gait2392_file(tmp_path):
    """A file written by OpenSim's Storage for gait2392 (tests/data/opensim/README.md; the
    motion of an earlier default run): convention and side detected, the model's knee flexion
    is minus OpenSim's knee_angle_r, the measured chain closes, and it analyzes to a
    physiological peak (the file is fixed data, so it is not compared with today's run)."""
    from kneeforce.io.storage import read_storage, storage_text
    m = load_motion(GAIT2392, cutoff=0)
    assert m.mapping.convention == "gait2392" and m.mapping.side == "r"
    _, cols = read_storage(GAIT2392)
    knee = np.interp(m.t, cols["time"], -np.radians(cols["knee_angle_r"]))
    np.testing.assert_allclose(m.z[:, 4], knee, atol=1e-6)
    out = tmp_path / "a"
    assert main(["analyze", str(GAIT2392), "--out", str(out), "--no-figures", "-q"]) == 0
    s = summary(out)
    assert 2.0 < s["peak_tibiofemoral_force_static_bw"] < 10.0
    assert s["chain_closure_max_deg"] < 1e-4


def test_gait2392_and_rajagopal_give_the_same_z(tmp_path):
    a, b = load_motion(GAIT2392, cutoff=6), load_motion(RAJAGOPAL, cutoff=6)
    assert (a.mapping.convention, b.mapping.convention) == ("gait2392", "rajagopal")
    # the same motion to 0.001 deg (OpenSim assembled Rajagopal's knee coupler to ~1e-5 rad)
    np.testing.assert_allclose(a.z, b.z, atol=2e-5)
    np.testing.assert_allclose(a.zdd, b.zdd, atol=1e-2)
    # the same file with the knee's sign flipped (synthetic)
    g = write_motion(tmp_path / "g.mot", gait_columns(knee_sign=-1.0))
    r = write_motion(tmp_path / "r.mot", gait_columns(knee_sign=1.0))
    mg, mr = load_motion(g, cutoff=0), load_motion(r, cutoff=0)
    assert (mg.mapping.convention, mr.mapping.convention) == ("gait2392", "rajagopal")
    np.testing.assert_allclose(mg.z, mr.z, atol=1e-12)
    assert np.degrees(mg.z[0, 4]) == pytest.approx(90.0)


def test_stofileadapter_header():
    """OpenSim 4's STOFileAdapter writes no name line: inDegrees=yes is the first line."""
    m = load_motion(DATA / "squat_stofileadapter.sto", cutoff=0)
    assert m.file.in_degrees and m.mapping.convention == "rajagopal"
    assert np.degrees(m.z[0, 4]) == pytest.approx(90.0)
    assert np.degrees(m.z[0, 2]) == pytest.approx(95.0)      # thigh 65 deg, trunk 30 deg forward


def test_convention_override_and_refusal(tmp_path, capsys):
    g = write_motion(tmp_path / "g.mot", gait_columns(knee_sign=-1.0))
    assert load_motion(g, convention="gait2392", cutoff=0).mapping.convention == "gait2392"
    # read with the wrong sign the knee is hyperextended 90 deg: outside the model's range
    refused(capsys, ["analyze", str(g), "--convention", "rajagopal", "--out", str(tmp_path / "o")],
             "knee_angle_r", "-5", "120")


def test_trunk_lean_mapping(tmp_path):
    """The HAT's COM turns with pelvis_tilt + w lumbar_extension (the trunk's share w of it,
    kneeforce.model.subject): a lumbar flexion of 10 deg (lumbar_extension = -10) adds w 10 deg
    of hip flexion in the model, with pelvis_tilt or without it."""
    from kneeforce.model.body import DEFAULT_LUMBAR_SHARE as w
    cols = gait_columns()
    base = load_motion(write_motion(tmp_path / "a.mot", cols), cutoff=0)
    np.testing.assert_allclose(np.degrees(base.z[:, 2]), cols["hip_flexion_r"], atol=1e-9)   # the chain closes
    cols["lumbar_extension"] = -10.0 * np.ones_like(cols["time"])
    lean = load_motion(write_motion(tmp_path / "b.mot", cols), cutoff=0)
    np.testing.assert_allclose(np.degrees(lean.z[:, 2] - base.z[:, 2]), 10.0 * w, atol=1e-9)
    assert lean.mapping.describe()["theta_h"] == f"hip_flexion_r - {w:.4g} lumbar_extension"
    # without pelvis_tilt the hip flexion is the file's (minus w lumbar extension)
    del cols["pelvis_tilt"]
    nop = load_motion(write_motion(tmp_path / "c.mot", cols), cutoff=0)
    np.testing.assert_allclose(np.degrees(nop.z[:, 2]), cols["hip_flexion_r"] + 10.0 * w, atol=1e-9)
    assert np.all(nop.z[:, 0] == 0)                         # the foot flat: nothing tells its angle


def test_the_foot_angle_comes_from_the_recording(tmp_path):
    """With pelvis_tilt, theta_f is the recorded chain's foot angle (pelvis_tilt + hip_flexion -
    knee flexion + ankle_angle): a heel rising 20 deg (the thigh and shank turned forward by it
    at the same joint angles) gives theta_f = -20 deg and keeps the joint angles and the HAT's
    orientation; held flat (optimal control's reference, Mapping.with_foot_flat) the shank and
    thigh stand as on a flat foot and the HAT still keeps its orientation."""
    from kneeforce.analysis.motion_tracking import load_tracked_motion
    from kneeforce.model.body import DEFAULT_LUMBAR_SHARE as w
    from kneeforce.problem.study import problem_from_mapping
    cols = gait_columns()
    cols["lumbar_extension"] = -10.0 * np.ones_like(cols["time"])
    rise = 20.0 * np.sin(np.pi * cols["time"] / cols["time"][-1])        # heel rise, deg
    cols["hip_flexion_r"] = cols["hip_flexion_r"] - rise                 # the thigh turned forward with the foot
    m = load_motion(write_motion(tmp_path / "rise.mot", cols), cutoff=0)
    theta_f, theta_a, theta_h, phi_k = (np.degrees(m.z[:, i]) for i in (0, 1, 2, 4))
    np.testing.assert_allclose(theta_f, -rise, atol=1e-9)
    np.testing.assert_allclose(theta_a, cols["ankle_angle_r"], atol=1e-9)
    np.testing.assert_allclose(phi_k, -cols["knee_angle_r"], atol=1e-9)
    hat = theta_f - theta_a + phi_k - theta_h                            # the HAT's orientation in the ground
    np.testing.assert_allclose(hat, cols["pelvis_tilt"] + w * cols["lumbar_extension"], atol=1e-9)
    assert m.chain_closure_rad == pytest.approx(0.0, abs=1e-12)
    flat = m.mapping.with_foot_flat()
    zf = flat.z({lab: np.radians(cols[lab]) for lab in flat.labels})
    assert np.all(zf[:, 0] == 0)
    np.testing.assert_allclose(np.degrees(-zf[:, 1] + zf[:, 4] - zf[:, 2]), hat, atol=1e-9)
    problem = problem_from_mapping({})
    tm = load_tracked_motion(tmp_path / "rise.mot", cutoff=0, intervals=10, coordinates=problem.body.coordinates,
                             body=problem.body)
    assert np.abs(tm.reference.z[:, 0]).max() == 0.0              # the optimal control's foot, flat


def test_a_subjects_ankle_offset_turns_the_shank(tmp_path):
    """A subject whose femur lies at another angle from the knee model's (kneeforce.model.subject:
    -1.2 deg for hand_scaled.osim) has its shank turned by it: theta_a = ankle_angle + offset, the
    velocities and accelerations unchanged, the HAT's orientation kept."""
    from kneeforce.model.body import DEFAULT_LUMBAR_SHARE
    from kneeforce.problem.study import problem_from_mapping
    hand = Path(__file__).parent / "data" / "recordings" / "opencap_subject6_expert1" / "hand_scaled.osim"
    body = problem_from_mapping({"model": {"body": {"subject": str(hand)}}}).body
    assert np.degrees(body.ankle_offset) == pytest.approx(-1.21, abs=0.01)
    f = write_motion(tmp_path / "g.mot", {**gait_columns(), "lumbar_extension": -10.0 * np.ones(60)})
    plain, turned = load_motion(f, cutoff=0), load_motion(f, cutoff=0, body=body)
    np.testing.assert_allclose(turned.z[:, 1] - plain.z[:, 1], body.ankle_offset, atol=1e-12)
    np.testing.assert_allclose(turned.zd, plain.zd, atol=1e-9)
    np.testing.assert_allclose(turned.zdd[:, [0, 1, 3, 4]], plain.zdd[:, [0, 1, 3, 4]], atol=1e-9)
    hat = lambda m: m.z[:, 0] - m.z[:, 1] + m.z[:, 4] - m.z[:, 2]      # noqa: E731
    np.testing.assert_allclose(hat(turned) - hat(plain), (body.lumbar_share - DEFAULT_LUMBAR_SHARE) * np.radians(-10.0),
                               atol=1e-12)         # the subject's own w, the offset itself leaves the HAT
    assert "1.212 deg" in turned.mapping.describe()["theta_a"]


def test_side_picks_the_leg(tmp_path):
    cols = {**gait_columns(flex_max=80, suffix="_r"),
            **{k: v for k, v in gait_columns(flex_max=60, suffix="_l").items() if k.endswith("_l")}}
    f = write_motion(tmp_path / "two.mot", cols)
    assert np.degrees(load_motion(f, cutoff=0).z[0, 4]) == pytest.approx(80.0)      # default: right
    assert np.degrees(load_motion(f, side="l", cutoff=0).z[0, 4]) == pytest.approx(60.0)


# -- refusals ---------------------------------------------------------------------------
def test_mixed_signs_refused(tmp_path, capsys):
    cols = gait_columns()
    cols["knee_angle_r"] = np.linspace(-40, 40, len(cols["time"]))
    f = write_motion(tmp_path / "mixed.mot", cols)
    refused(capsys, ["analyze", str(f), "--out", str(tmp_path / "o")], "both signs")
    refused(capsys, ["analyze", str(f), "--convention", "gait2392", "--out", str(tmp_path / "o")], "both signs")


# the motion file is read by one reader for both commands (kneeforce track's refusals also in test_track)
@pytest.mark.parametrize("command", ["analyze", "track"])
def test_missing_coordinate_named(tmp_path, capsys, command):
    for name, shown in (("hip_flexion_r", "hip_flexion_r"), ("knee_angle_r", "knee_angle"),
                        ("ankle_angle_r", "ankle_angle_r")):
        cols = gait_columns()
        del cols[name]
        f = write_motion(tmp_path / f"no_{name}.mot", cols)
        refused(capsys, [command, str(f), "--out", str(tmp_path / "o")], shown)


@pytest.mark.parametrize("command", ["analyze", "track"])
def test_non_monotonic_time_refused(tmp_path, capsys, command):
    cols = gait_columns()
    cols["time"] = cols["time"].copy()
    cols["time"][10] = cols["time"][8]
    f = write_motion(tmp_path / "time.mot", cols)
    refused(capsys, [command, str(f), "--out", str(tmp_path / "o")], "time must increase")


@pytest.mark.parametrize("command", ["analyze", "track"])
def test_motion_too_short_refused(tmp_path, capsys, command):
    """A motion whose times are scaled by 1e-6 (analyze ended in 'LinAlgError: Singular
    matrix', exit 1) is refused naming its duration and the minimum, with or without the
    filter; a motion shorter than two periods of the cut-off is refused naming both, and
    accepted at a cut-off twice as high."""
    cols = gait_columns()
    cols["time"] = cols["time"] * 1e-6
    micro = write_motion(tmp_path / "micro.mot", cols)
    for cutoff in ("6", "0"):
        refused(capsys, [command, str(micro), "--cutoff", cutoff, "--out", str(tmp_path / "o")],
                "micro.mot", "1.18e-06 s", "0.1 s")
    brief = write_motion(tmp_path / "brief.mot", gait_columns(n=41, rate=200.0))      # 0.2 s
    refused(capsys, [command, str(brief), "--out", str(tmp_path / "o")], "--cutoff", "0.2 s", "6 Hz", "0.333 s")
    assert load_motion(brief, cutoff=10.0).t[-1] == pytest.approx(0.2)
    with pytest.raises(FilterError, match="0.333 s"):
        smooth(np.arange(41) / 200.0, {"y": np.zeros(41)}, 6.0)


def test_nan_refused(tmp_path, capsys):
    cols = gait_columns()
    cols["ankle_angle_r"] = cols["ankle_angle_r"].copy()
    cols["ankle_angle_r"][7] = np.nan
    f = write_motion(tmp_path / "nan.mot", cols)
    refused(capsys, ["analyze", str(f), "--out", str(tmp_path / "o")], "ankle_angle_r", "NaN")


def test_knee_out_of_range_refused(tmp_path, capsys):
    f = write_motion(tmp_path / "deep.mot", gait_columns(flex_max=135.0))
    refused(capsys, ["analyze", str(f), "--out", str(tmp_path / "o")], "knee_angle_r", "135.0")


def test_not_a_storage_file_refused(tmp_path, capsys):
    f = tmp_path / "notes.mot"
    f.write_text("just some text\nwith no header\n")
    refused(capsys, ["analyze", str(f), "--out", str(tmp_path / "o")], "not an OpenSim Storage")
    g = tmp_path / "bad.mot"
    g.write_text("x\nendheader\ntime\tknee_angle_r\n0\tabc\n")
    refused(capsys, ["analyze", str(g), "--out", str(tmp_path / "o")], "bad.mot")


@pytest.mark.parametrize("command", ["analyze", "track"])
def test_bad_row_named(tmp_path, capsys, command):
    """A row with too few or too many values (numpy's 'inhomogeneous shape', no row) or a value
    that is not a number is refused naming the row and its line."""
    lines = storage_text("Coordinates", gait_columns(), True).splitlines()
    first = lines.index("endheader") + 2           # index of the first data row (labels above it)
    for k, edit, words in ((3, lambda v: v[:-1], ("row 4 (line", "4 values for the 5 column labels")),
                           (0, lambda v: v + ["1.0"], ("row 1 (line", "6 values for the 5")),
                           (9, lambda v: v[:2] + ["abc"] + v[3:], ("row 10 (line", "column 'hip_flexion_r': not a "
                                                                   "number: 'abc'"))):
        bad = list(lines)
        bad[first + k] = "\t".join(edit(bad[first + k].split("\t")))
        f = tmp_path / "row.mot"
        f.write_text("\n".join(bad) + "\n")
        refused(capsys, [command, str(f), "--out", str(tmp_path / "o")], "row.mot", f"line {first + k + 1})", *words)


def test_in_degrees_neither_yes_nor_no_refused(tmp_path, capsys):
    """inDegrees=maybe was read as radians."""
    cols = {k: (v if k == "time" else np.radians(v)) for k, v in gait_columns().items()}
    f = tmp_path / "maybe.mot"
    f.write_text(storage_text("Coordinates", cols, False).replace("inDegrees=no", "inDegrees=maybe"))
    with pytest.raises(MotionFileError, match="maybe.mot: header inDegrees must be yes or no, got 'maybe'"):
        load_motion(f, cutoff=0)
    refused(capsys, ["analyze", str(f), "--out", str(tmp_path / "o")], "inDegrees", "'maybe'")


def test_cutoff_at_or_above_nyquist_refused(tmp_path, capsys):
    f = write_motion(tmp_path / "m.mot", gait_columns(rate=50.0))
    refused(capsys, ["analyze", str(f), "--cutoff", "25", "--out", str(tmp_path / "o")], "--cutoff", "Nyquist", "25")
    with pytest.raises(FilterError, match="Nyquist"):
        smooth(np.arange(60) / 50.0, {"y": np.zeros(60)}, 30.0)


def test_in_degrees_honoured(tmp_path):
    cols = gait_columns()
    rad = {k: (v if k == "time" else np.radians(v)) for k, v in cols.items()}
    a = load_motion(write_motion(tmp_path / "deg.mot", cols, True), cutoff=0)
    b = load_motion(write_motion(tmp_path / "rad.mot", rad, False), cutoff=0)
    np.testing.assert_allclose(a.z, b.z, atol=1e-12)


# -- filtering and derivatives -----------------------------------------------------------
def test_filter_reduces_noise():
    rng = np.random.default_rng(3)
    t = np.arange(0, 3, 0.01)
    truth = np.sin(2 * np.pi * 0.8 * t) + 0.3 * np.sin(2 * np.pi * 2 * t)
    noisy = truth + 0.05 * rng.standard_normal(t.size)
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))   # noqa: E731
    # white noise keeps about sqrt(6 / 50) of its power below 6 Hz of a 50 Hz band
    assert rms(lowpass(noisy, 100.0, 6.0) - truth) < 0.45 * rms(noisy - truth)
    assert rms(lowpass(truth, 100.0, 6.0) - truth) < 1e-3         # the signal itself passes
    # and the derivatives of the noisy signal become usable
    d1 = 2 * np.pi * (0.8 * np.cos(2 * np.pi * 0.8 * t) + 0.6 * np.cos(2 * np.pi * 2 * t))
    raw = rms(smooth(t, {"y": noisy}, 0.0).d1["y"] - d1)
    filtered = rms(smooth(t, {"y": noisy}, 6.0).d1["y"] - d1)
    assert filtered < 0.15 * rms(d1) and filtered < 0.1 * raw


def test_filter_passes_a_constant_at_a_low_cutoff():
    """At a cut-off far below the sampling rate (1 and 0.5 Hz of a 10 kHz record) the
    pass band still passes: a constant comes out unchanged (the filter's transfer-function
    form gave 0.3 % and 5 % errors)."""
    for cutoff in (1.0, 0.5):
        np.testing.assert_allclose(lowpass(np.full(40000, 3.0), 10000.0, cutoff), 3.0, rtol=1e-7)


def test_spline_derivatives_of_a_sine():
    w = 2 * np.pi * 1.0
    t = np.arange(0, 2 + 1e-9, 0.01)
    s = smooth(t, {"y": np.sin(w * t)}, 0.0)
    np.testing.assert_allclose(s.values["y"], np.sin(w * t), atol=1e-12)
    np.testing.assert_allclose(s.d1["y"], w * np.cos(w * t), atol=1e-6 * w)
    np.testing.assert_allclose(s.d2["y"], -w * w * np.sin(w * t), atol=1e-4 * w * w)
    # resampled at another rate, and from uneven samples
    r = smooth(t, {"y": np.sin(w * t)}, 0.0, rate=37.0)
    assert r.t[1] - r.t[0] == pytest.approx(1 / 37.0)
    np.testing.assert_allclose(r.d1["y"], w * np.cos(w * r.t), atol=1e-5 * w)
    tu = np.sort(np.r_[0.0, np.random.default_rng(0).uniform(0, 2, 199), 2.0])
    u = smooth(tu, {"y": np.sin(w * tu)}, 0.0, rate=100.0)
    np.testing.assert_allclose(u.d1["y"][5:-5], w * np.cos(w * u.t[5:-5]), atol=2e-2 * w)


# -- measured ground force --------------------------------------------------------------
def _grf_file(path, t, cols):
    return write_motion(path, {"time": t, **cols}, False, "external loads")


def test_grf_combination(tmp_path):
    t = np.linspace(0, 1, 101)
    v = 300 + 100 * t
    both = _grf_file(tmp_path / "both.mot", t, {"ground_force_r_vx": 0 * t, "ground_force_r_vy": v,
                                                "ground_force_l_vx": 0 * t, "ground_force_l_vy": 2 * v})
    g = read_grf(both)
    np.testing.assert_allclose(g.vertical, 3 * v)
    assert "sum of 2 plates" in g.combination
    one = _grf_file(tmp_path / "one.mot", t, {"ground_force_r_vy": v, "ground_force_r_px": 0 * t})
    g = read_grf(one, side="r")
    np.testing.assert_allclose(g.vertical, 2 * v)
    assert "2 x the r foot" in g.combination and g.horizontal is None
    with pytest.raises(MotionFileError, match="--side l"):
        read_grf(one, side="l")
    numbered = _grf_file(tmp_path / "numbered.mot", t, {"ground_force_vy": v, "1_ground_force_vy": v})
    np.testing.assert_allclose(read_grf(numbered).vertical, 2 * v)
    single = _grf_file(tmp_path / "single.mot", t, {"ground_force_vy": v})
    np.testing.assert_allclose(read_grf(single).vertical, v)
    named = read_grf(both, columns="vy=ground_force_l_vy+ground_force_l_vy")
    np.testing.assert_allclose(named.vertical, 4 * v)
    with pytest.raises(MotionFileError, match="no column 'nope'"):
        read_grf(both, columns="vy=nope")


def test_questionable_grf_columns_refused(tmp_path, capsys):
    """An axis named twice (one plate was silently dropped), an empty column name (``vy=A+``)
    and the time column are refused, naming --grf-columns."""
    t = np.linspace(0, 1.2, 121)
    both = _grf_file(tmp_path / "both.mot", t, {"ground_force_r_vy": 300 + 0 * t, "ground_force_l_vy": 300 + 0 * t})
    for text, words in (("vy=ground_force_r_vy,vy=ground_force_l_vy", "vy is given twice"),
                        ("vy=ground_force_r_vy+", "must be vy=COLUMN"), ("vy=+ground_force_r_vy", "must be vy=COLUMN"),
                        ("vy=time", "vy=time names the time column")):
        with pytest.raises(MotionFileError, match=f"--grf-columns: {words}"):
            read_grf(both, columns=text)
    motion = write_motion(tmp_path / "m.mot", gait_columns())
    refused(capsys, ["analyze", str(motion), "--grf", str(both), "--grf-columns", "vy=ground_force_r_vy,vy=ground_force_l_vy",
                     "--out", str(tmp_path / "o")], "--grf-columns", "twice")


@pytest.mark.parametrize("command", ["analyze", "track"])
def test_impossible_ground_force_refused(tmp_path, capsys, command):
    """A vertical force below -50 N (a plate cannot pull: here the force on the plate, -343 N
    per foot) or above 20 body weights (1e12 N) is refused naming the column and the row; a
    drop-jump landing of 7 BW and a plate's noise of a few newtons below zero are accepted."""
    from kneeforce.model.body import Body
    bw = Body().person_weight
    t = np.linspace(0, 1.2, 121)
    motion = write_motion(tmp_path / "m.mot", gait_columns())
    for name, v, words in (("pull.mot", -343.0 + 0 * t, ("-343 N", "row 1", ">= -50 N")),
                           ("huge.mot", np.where(t > 0.5, 1e12, 343.0), ("1e+12 N", "row 52", "<= 20 BW"))):
        f = _grf_file(tmp_path / name, t, {"ground_force_r_vy": 343.0 + 0 * t, "ground_force_l_vy": v})
        refused(capsys, [command, str(motion), "--grf", str(f), "--out", str(tmp_path / "o")],
                name, "'ground_force_l_vy'", *words)
    landing = np.where((t > 0.4) & (t < 0.45), 3.5 * bw, 0.5 * bw) - 5.0 * (t > 0.9)     # 7 BW on both feet
    f = _grf_file(tmp_path / "landing.mot", t, {"ground_force_r_vy": landing, "ground_force_l_vy": landing})
    assert read_grf(f, body_weight=bw).vertical.max() == pytest.approx(7 * bw)


def test_impossible_ground_force_refused_by_the_api(tmp_path):
    """kneeforce.track bounds the measured ground force by the study's body weight, as the
    command does."""
    import kneeforce
    from kneeforce.motion.read import MotionFileError
    t = np.linspace(0, 1.2, 121)
    motion = write_motion(tmp_path / "m.mot", gait_columns())
    f = _grf_file(tmp_path / "huge.mot", t, {"ground_force_r_vy": 343.0 + 0 * t,
                                             "ground_force_l_vy": np.where(t > 0.5, 1e12, 343.0)})
    with pytest.raises(MotionFileError, match="<= 20 BW"):
        kneeforce.track(motion, grf=f, intervals=8)


def test_analyze_with_measured_grf(run50, tmp_path):
    """The run's own ground force, split over two plates at 200 Hz: the measured and the
    model force agree."""
    optimal, _, _ = load(run50)       # (the static one has NaN where a frame has no solution)
    t = np.arange(0, 1.0 + 1e-9, 0.005)
    v = np.interp(t, optimal.time, optimal["grf_vertical_N"])
    grf = _grf_file(tmp_path / "grf.mot", t, {"ground_force_r_vy": 0.5 * v, "ground_force_l_vy": 0.5 * v})
    out = tmp_path / "a"
    assert main(["analyze", str(run50 / "opensim" / "motion.mot"), "--cutoff", "0", "--grf", str(grf),
                 "--out", str(out), "--no-figures", "-q"]) == 0
    s = summary(out)
    # The default rise launches out of the squat within 0.05 s (docs/muscles.md): at the
    # record's first frames the spline derivatives cannot know that the body starts at rest
    # (the model force there is 0.8 BW for the measured 1.0), so the whole-record agreement
    # is looser than the interior's: the peak is the launch itself (t = 0.04 s), 2.6 % below
    # the measured one with the upright final posture, 3.0 % with the quiet-standing one
    # (docs/standing.md), whose rise launches a little more sharply.
    assert s["peak_vertical_grf_measured_bw"] == pytest.approx(s["peak_vertical_grf_static_bw"], rel=0.04)
    assert s["vertical_grf_rms_difference_static_bw"] < 0.05
    static = np.genfromtxt(out / "static_optimization.csv", delimiter=",", names=True)
    interior = (static["time_s"] > 0.05) & (static["time_s"] < 0.95)
    measured = np.interp(static["time_s"], optimal.time, optimal["grf_vertical_N"]) / s["body_weight_N"]
    assert np.sqrt(np.mean((static["grf_vertical_bw"] - measured)[interior] ** 2)) < 0.02
    assert "sum of 2 plates" in s["measured_grf_combination"]
    assert (out / "measured_ground_force.csv").read_text().startswith("time_s,grf_vertical_measured_N")


def test_grf_not_covering_the_motion_refused(run50, tmp_path, capsys):
    t = np.linspace(0, 0.5, 51)
    grf = _grf_file(tmp_path / "short.mot", t, {"ground_force_vy": 600 + 0 * t})
    refused(capsys, ["analyze", str(run50 / "opensim" / "motion.mot"), "--grf", str(grf), "--out",
                      str(tmp_path / "o")], "--grf", "covers")


# -- the MP4 ----------------------------------------------------------------------------
def _mp4_boxes(data: bytes) -> list[tuple[bytes, int]]:
    out, i = [], 0
    while i + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[i:i + 8])
        if size < 8:
            break
        out.append((kind, size))
        i += size
    return out


def test_animation_mp4(run50, tmp_path):
    from kneeforce.output.animation import ffmpeg_exe, write_animation
    if ffmpeg_exe() is None:
        pytest.skip("no ffmpeg: imageio-ffmpeg (a declared dependency) is not installed here")
    _, static, _ = load(run50)
    paths = write_animation(tmp_path / "anim", load_problem(run50).body, static, frames=9, mp4=True)
    mp4 = tmp_path / "anim.mp4"
    assert mp4 in paths
    data = mp4.read_bytes()
    boxes = _mp4_boxes(data)
    assert boxes[0][0] == b"ftyp" and {b"moov", b"mdat"} <= {k for k, _ in boxes}
    assert sum(s for _, s in boxes) == len(data)                      # top-level boxes cover the file
    moov = data[data.find(b"moov") - 4:]
    j = moov.find(b"stsz")
    assert struct.unpack(">III", moov[j + 4:j + 16])[2] == 9           # nine frames (samples)
    j = moov.find(b"avc1")                                             # H.264 sample entry: width, height
    w, h = struct.unpack(">HH", moov[j + 28:j + 32])
    assert 300 <= w <= 900 and 200 <= h <= 700 and w % 2 == 0 and h % 2 == 0
    assert not list(tmp_path.glob(".*")), "temporary files left behind"


# -- dynamic consistency: residual and reserve actuators (issue 22 item 3) ------------------
RECORDINGS = Path(__file__).parent / "data" / "recordings"


def test_every_frame_of_a_real_squat_has_a_static_solution():
    """The video-based squat (OpenCap, no ground-force file): frames 40-70 of it, 23 of which
    had no static solution on main (static optimization without residual and reserve
    actuators); with them every frame has one, and the actuators are reported."""
    import dataclasses

    from kneeforce.analysis.motion_loads import inverse_dynamics_reading
    from kneeforce.problem.study import problem_from_mapping
    problem = problem_from_mapping({})
    m = load_motion(RECORDINGS / "opencap_video_squats1" / "squats1_videoAndMocap.mot", body=problem.body)
    w = slice(40, 71)
    part = dataclasses.replace(m, t=m.t[w], z=m.z[w], zd=m.zd[w], zdd=m.zdd[w])
    traj = inverse_dynamics_reading(problem, part)
    assert traj.meta["stats"]["failed_frames"] == []
    assert np.isfinite(traj["tibiofemoral_force_per_knee_N"]).all()
    for col in ("residual_force_x_N", "residual_force_y_N", "residual_moment_Nm", "reserve_ankle_Nm",
                "reserve_knee_Nm", "reserve_hip_Nm"):
        assert np.isfinite(traj[col]).all(), col


def test_ipopt_after_sqp_starts_from_the_previous_frames_multipliers():
    """Frames 0-80 of the video-based squat, as StaticOptimizer.solve goes through them: where
    SQP stops without converging, IPOPT started from the previous frame's solution and its
    multipliers (IPOPT_WARM_START) converges to the optimum IPOPT finds from the point alone,
    within the constraints: the objective to 5e-6 relative (IPOPT relaxes each bound by 1e-8,
    its optima lie 1e-7..3e-6 below: tests/test_static_solvers.py), the scaled variables to
    2e-4 (SQP against IPOPT on this problem: 3e-5); and in fewer iterations over those frames."""
    import casadi as ca

    from kneeforce.analysis.motion_loads import reading_optimizer
    from kneeforce.ocp.static import _violation
    from kneeforce.problem.study import problem_from_mapping
    problem = problem_from_mapping({})
    m = load_motion(RECORDINGS / "opencap_video_squats1" / "squats1_videoAndMocap.mot", body=problem.body)
    so = reading_optimizer(problem)
    z, zd, zdd = m.on(problem.body.coordinates)
    cold = so.nlpsol("ipopt")
    nlp = so._nlps["plain"]
    fg = ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    w0, lam0, warm_iterations, cold_iterations = so.guess(z[0, so.coordinates.index("phi_k")]), None, 0, 0
    for k in range(81):             # SQP leaves frames 46, 47, 56 and 72 of them to IPOPT
        p = so.parameters(z[k], zd[k], zdd[k])
        w, _, _, st, method, lam = so.solve_frame(w0, p, lam0)
        assert w is not None and lam is not None, k
        if method == "ipopt" and lam0 is not None:
            ref = cold(x0=w0, p=p, lbx=so.lbw, ubx=so.ubw, lbg=so.lbg, ubg=so.ubg)
            assert cold.stats()["success"], k
            np.testing.assert_allclose(w, np.array(ref["x"]).ravel(), atol=2e-4, err_msg=str(k))
            f, g = (np.array(v).ravel() for v in fg(w, p))
            assert float(f[0]) == pytest.approx(float(ref["f"]), rel=5e-6), k
            assert _violation(w, g, so.lbw, so.ubw, so.lbg, so.ubg) <= so.tolerance, k
            warm_iterations += st["iter_count"]
            cold_iterations += cold.stats()["iter_count"]
        w0, lam0 = w, lam
    assert cold_iterations > 0, "no frame of the window went on to IPOPT"
    assert warm_iterations < cold_iterations


def test_residuals_vanish_on_kneeforce_own_motion(analyzed):
    """A run's own motion analyzed back is dynamically consistent with the model: the residual
    actuators and the reserves stay near zero (their cost leaves them the marginal muscle cost
    over 2 ACTUATOR_WEIGHT; measured: below 0.001 N and N m), within the thresholds, no frame
    flagged."""
    s = summary(analyzed)
    for key in ("static", "quasistatic"):
        for name in ("residual_force_x", "residual_force_y"):
            assert s[f"peak_{name}_{key}_N"] < 0.01, (name, key, s[f"peak_{name}_{key}_N"])
        assert s[f"peak_residual_moment_{key}_Nm"] < 0.01
        for joint in ("ankle", "knee", "hip"):
            assert s[f"peak_reserve_{joint}_{key}_Nm"] < 0.01, (joint, key)
        assert s[f"consistency_verdict_{key}"] == "within"
        assert s[f"consistency_flagged_frames_{key}"] == 0


def test_analysis_reports_the_actuators(analyzed):
    s = summary(analyzed)
    cols = ("residual_force_x_N", "residual_force_y_N", "residual_moment_Nm", "reserve_ankle_Nm",
            "reserve_knee_Nm", "reserve_hip_Nm")
    for stem in ("static_optimization", "quasistatic_optimization"):
        header = (analyzed / f"{stem}.csv").read_text().splitlines()[0].split(",")
        assert set(cols) <= set(header), stem
    for key in ("static", "quasistatic"):
        for c in cols:
            name, unit = c.rsplit("_", 1)
            assert f"peak_{name}_{key}_{unit}" in s and f"rms_{name}_{key}_{unit}" in s, (c, key)
        for joint in ("ankle", "knee", "hip"):
            assert s[f"peak_net_moment_{joint}_{key}_Nm"] > 0
            assert f"reserve_{joint}_fraction_{key}" in s
        assert s[f"consistency_verdict_{key}"] in ("within", "beyond")
        assert isinstance(s[f"consistency_flagged_frame_list_{key}"], list)
    th = s["residual_thresholds"]
    assert th["thresholds"]["peak_residual_force_N"] > 0 and th["source"]["url"].startswith("https://")
    assert (analyzed / "figures" / "fig8_residuals.png").read_bytes()[:4] == b"\x89PNG"
    # the folder, its new summary entries (objects and lists) included, reads back and re-renders
    (analyzed / "figures" / "fig8_residuals.png").unlink()
    assert main(["plot", str(analyzed), "-q"]) == 0
    assert (analyzed / "figures" / "fig8_residuals.png").is_file()


def test_a_perturbed_ground_force_flips_the_verdict(analyzed, run50, tmp_path):
    """The measured ground force applied to the feet: the model's own (the analysis's), within
    the thresholds; 100 N more for 0.2 s, beyond them, the residual's vertical force taking the
    100 N and exactly those frames flagged (never dropped); every frame solved either way."""
    static = np.genfromtxt(analyzed / "static_optimization.csv", delimiter=",", names=True)
    t, v = static["time_s"], static["grf_vertical_N"]
    h = static["grf_horizontal_N"]
    window = (t >= 0.4) & (t < 0.6)
    verdicts = {}
    for name, extra in (("own", 0.0), ("perturbed", 100.0)):
        grf = _grf_file(tmp_path / f"{name}.mot", t, {"ground_force_vy": v + extra * window, "ground_force_vx": h})
        out = tmp_path / name
        assert main(["analyze", str(run50 / "opensim" / "motion.mot"), "--cutoff", "0", "--grf", str(grf),
                     "--out", str(out), "--no-figures", "-q"]) == 0
        s = summary(out)
        assert s["measured_grf_applied_static"] is True and s["measured_grf_applied_quasistatic"] is False
        verdicts[name] = s["consistency_verdict_static"]
        res = np.genfromtxt(out / "static_optimization.csv", delimiter=",", names=True)
        assert np.isfinite(res["tibiofemoral_force_per_knee_N"]).all()
        if name == "perturbed":
            # (not exactly: the contact location found moves the femur, and the whole body's COM, a little)
            assert res["residual_force_y_N"][window] == pytest.approx(-100.0, abs=2.0)
            assert s["consistency_flagged_frame_list_static"] == [int(k) for k in np.flatnonzero(window)]
        else:
            assert s["peak_residual_force_y_static_N"] < 1.0
    assert verdicts == {"own": "within", "perturbed": "beyond"}


# -- the measured centre of pressure (issue #22 item 3) ----------------------------------------
#: where the recordings below put the model's MTP in the plates' frame (m)
MTP_LAB = (0.4, 0.0)


def _placed_recording(run50, path):
    """The run's motion.mot with pelvis_tilt, pelvis_tx and pelvis_ty that put the model's MTP
    at MTP_LAB: the pelvis origin is the model's hip (from its MTP, at the file's coordinates)
    less the hip from the pelvis origin (the default pelvis's, gait10dof18musc's, scaled as the
    HAT's points) turned by the pelvis tilt, which is the HAT's angle (the mapping's theta_h =
    theta_f - theta_a + phi_k - pelvis_tilt)."""
    import casadi as ca
    body = load_problem(run50).body
    _, cols = read_storage(run50 / "opensim" / "motion.mot")
    named = {"theta_f": np.radians(cols["foot_angle"]), "theta_a": np.radians(cols["ankle_angle"]),
             "theta_h": np.radians(cols["hip_flexion"]), "x_k": cols["x_k"], "phi_k": -np.radians(cols["knee_angle"])}
    sk = body.skeleton
    hip = np.array([np.array(sk.frames(sk.q_from_z(ca.DM(body.coordinates.of({n: v[k] for n, v in named.items()}))))
                             ["hat"][0], float).ravel() for k in range(len(cols["time"]))])
    tilt = named["theta_f"] - named["theta_a"] + named["phi_k"] - named["theta_h"]
    hx, hy = sk.scale["hat"] * np.asarray(body.params.body.frames.hip_in_pelvis)
    tx = MTP_LAB[0] + hip[:, 0] - (np.cos(tilt) * hx - np.sin(tilt) * hy)
    ty = MTP_LAB[1] + hip[:, 1] - (np.sin(tilt) * hx + np.cos(tilt) * hy)
    return write_motion(path, {**cols, "pelvis_tilt": np.degrees(tilt), "pelvis_tx": tx, "pelvis_ty": ty})


def _cop_grf(path, static, cop_from_mtp=None):
    """One plate under both feet with the static reading's ground force and, given
    ``cop_from_mtp`` (m, per frame), its centre of pressure that far ahead of MTP_LAB, on the floor."""
    t = static["time_s"]
    cols = {"ground_force_vx": static["grf_horizontal_N"], "ground_force_vy": static["grf_vertical_N"]}
    if cop_from_mtp is not None:
        cols.update({"ground_force_px": MTP_LAB[0] + cop_from_mtp, "ground_force_py": 0 * t, "ground_force_pz": 0 * t})
    return _grf_file(path, t, cols)


def _analyze(motion, grf, out, *extra):
    assert main(["analyze", str(motion), "--cutoff", "0", "--grf", str(grf), "--out", str(out), "--no-figures", "-q",
                 *extra]) == 0
    return summary(out), np.genfromtxt(out / "static_optimization.csv", delimiter=",", names=True)


def test_measured_cop_round_trip(analyzed, run50, tmp_path):
    """The run's motion placed in a lab (pelvis_tx, pelvis_ty, pelvis_tilt putting its MTP at
    MTP_LAB) and its own ground force with its own centre of pressure (the analysis's S / F_V
    ahead of the MTP): the measured moment about the MTP is applied, the toe torque is the
    analysis's (the MTP placed where it was put), the residual moment stays ~0 (measured 0.16
    N m at most: the contact location found anew moves the body's COM a little) and the measured
    centre of pressure is the model's.  Today's main ignores the plates' points."""
    base = np.genfromtxt(analyzed / "static_optimization.csv", delimiter=",", names=True)
    motion = _placed_recording(run50, tmp_path / "placed.mot")
    s, res = _analyze(motion, _cop_grf(tmp_path / "grf.mot", base, base["cop_x_m"]), tmp_path / "a")
    np.testing.assert_allclose(res["toe_torque_Nm"], base["toe_torque_Nm"], atol=1e-3)
    assert s["peak_residual_moment_static_Nm"] < 0.5
    np.testing.assert_allclose(res["cop_x_measured_m"], base["cop_x_m"], atol=1e-6)
    assert s["measured_cop_applied_static"] is True and s["measured_cop_applied_quasistatic"] is False
    assert s["measured_cop"].startswith("applied")
    assert s["cop_rms_difference_static_m"] < 1e-4 and s["measured_cop_outside_foot_frames"] == 0
    assert s["mtp_lab_x_min_m"] == pytest.approx(MTP_LAB[0], abs=1e-9)
    assert s["mtp_lab_y_max_m"] == pytest.approx(MTP_LAB[1], abs=1e-9)
    table = np.genfromtxt(tmp_path / "a" / "measured_ground_force.csv", delimiter=",", names=True)
    np.testing.assert_allclose(table["grf_moment_mtp_measured_Nm"], base["toe_torque_Nm"], atol=1e-6)
    # kneeforce static --along reproduces the reading, the measured moment applied
    along = tmp_path / "along"
    assert main(["static", "--along", str(tmp_path / "a"), "--out", str(along), "-q"]) == 0
    again = np.genfromtxt(along / "static_optimization.csv", delimiter=",", names=True)
    np.testing.assert_allclose(again["toe_torque_Nm"], res["toe_torque_Nm"], atol=1e-6)


def test_a_shifted_cop_moves_the_residual_moment(analyzed, run50, tmp_path):
    """The measured centre of pressure d = 10 cm further forward (+x) moves the ground's moment
    about the MTP by +F_V d (counter-clockwise seen from the right, x anterior, y up), which the
    kinematics do not call for: the residual moment on the HAT (counter-clockwise) takes -F_V d,
    exactly, where nothing is found beside the forces (the hinge knee: no contact location, so
    the body's posture is the recording's); the toe torque is the measured moment either way,
    even where the centre of pressure leaves the model's foot (CopWithinFoot does not bound a
    measured one: the model's lies 7.5-14 cm behind the MTP, so the shifted one passes it in
        part of the motion).  Today's main: the plates' points change nothing."""
    base = np.genfromtxt(analyzed / "static_optimization.csv", delimiter=",", names=True)
    motion = _placed_recording(run50, tmp_path / "placed.mot")
    study = tmp_path / "hinge.toml"
    study.write_text('[model.knee]\nkind = "hinge"\n')
    d, F_V = 0.1, base["grf_vertical_N"]
    runs = [_analyze(motion, _cop_grf(tmp_path / f"grf{k}.mot", base, base["cop_x_m"] + k * d), tmp_path / f"a{k}",
                     "--study", str(study)) for k in (0, 1)]
    (s0, r0), (s1, r1) = runs
    np.testing.assert_allclose(r1["residual_moment_Nm"] - r0["residual_moment_Nm"], -F_V * d, atol=1e-3)
    np.testing.assert_allclose(r1["toe_torque_Nm"] - r0["toe_torque_Nm"], F_V * d, atol=1e-3)
    np.testing.assert_allclose(r1["residual_force_y_N"], r0["residual_force_y_N"], atol=1e-6)
    assert s1["measured_cop_applied_static"] and s1["static_failed_frames"] == 0
    assert s1["measured_cop_outside_foot_frames"] > s0["measured_cop_outside_foot_frames"]


def test_measured_cop_not_placed_keeps_the_forces_only_reading(analyzed, run50, tmp_path):
    """A recording without pelvis translations (the run's motion.mot itself) whose plates give a
    centre of pressure far ahead of the foot, and a placed recording whose plates give forces
    only: neither applies a measured moment, and summary.json says why; the toe torque is the
    model's choice within the foot, as with the forces alone."""
    base = np.genfromtxt(analyzed / "static_optimization.csv", delimiter=",", names=True)
    forces_only = _cop_grf(tmp_path / "forces.mot", base)
    _, ref = _analyze(run50 / "opensim" / "motion.mot", forces_only, tmp_path / "ref")
    far = _cop_grf(tmp_path / "far.mot", base, 0.5 + 0 * base["time_s"])
    cases = {"pelvis_tx": (run50 / "opensim" / "motion.mot", far),
             "no centre of pressure": (_placed_recording(run50, tmp_path / "placed.mot"), forces_only)}
    for words, (motion, grf) in cases.items():
        s, res = _analyze(motion, grf, tmp_path / words.replace(" ", "_"))
        assert s["measured_grf_applied_static"] is True and s["measured_cop_applied_static"] is False
        assert s["measured_cop"].startswith("not applied") and words in s["measured_cop"]
        assert "cop_x_measured_m" not in res.dtype.names and "cop_rms_difference_static_m" not in s
        np.testing.assert_allclose(res["toe_torque_Nm"], ref["toe_torque_Nm"], atol=1e-3)
        heel_x = load_problem(run50).body.heel_x
        assert np.all(res["cop_x_m"] <= 1e-6) and np.all(res["cop_x_m"] >= heel_x - 1e-6)


def test_the_readings_in_parallel_are_the_readings_in_sequence(run50, analyzed):
    """kneeforce analyze computes its two readings on two processors (kneeforce.run.fork): the
    trajectories are those of analyze(parallel=False), to the last digit."""
    from kneeforce.analysis.motion_loads import analyze
    from kneeforce.results.trajectory import Trajectory
    problem = load_problem(run50)
    m = load_motion(run50 / "opensim" / "motion.mot", cutoff=0.0, body=problem.body)
    here = analyze(problem, m, parallel=False)
    for stem, traj in here.trajectories.items():
        saved = Trajectory.load(analyzed, stem)        # the command's, in parallel where it can fork
        for col in ("tibiofemoral_force_per_knee_N", "x_k_m", "force_VAS_lumped_N", "residual_moment_Nm"):
            assert np.array_equal(np.asarray(saved[col]), np.asarray(traj[col]), equal_nan=True), (stem, col)
